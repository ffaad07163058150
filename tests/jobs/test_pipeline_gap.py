"""What the catalogue costs: catalogue and true meshes' errors per kind, and their gap."""

import numpy as np

from plausible.jobs.evaluate import model_gap as pipeline_gap


def _eval(pos: float, n: int = 2) -> dict:
    s = {"n": n, "position_cm_mean": pos, "rotation_deg_mean": 2 * pos, "add_s_mm_mean": 10 * pos, "mssd_mm_mean": pos}
    return {"dataset": "meshes", "by_role": {"mug": s, "can": s}, "all": s}


def test_the_gap_table_subtracts_the_true_errors():
    text = pipeline_gap.gap_table(_eval(5.0), _eval(3.0), _eval(1.25))
    rows = [r for r in text.splitlines() if r.startswith("| mug") or r.startswith("| ALL")]
    assert len(rows) == 2 and all("5.0 / 3.0 / 1.2 / +1.8" in r and "10.0 / 6.0 / 2.5 / +3.5" in r for r in rows)
    assert "MSSD mm" in text


def test_registration_recovers_a_frame_turned_and_moved_and_maps_the_estimates():
    import trimesh

    from plausible.pipeline.geometry.transforms import make_transform, rpy_to_matrix
    from plausible.pipeline.types import ObjectModel

    mesh = trimesh.creation.box((0.1, 0.06, 0.03))
    mesh = trimesh.util.concatenate([mesh, trimesh.creation.box((0.02, 0.02, 0.03)).apply_translation([0.04, 0, 0.03])])
    T_cat_true = make_transform(rpy_to_matrix(np.array([np.pi / 2, 0.0, np.pi])), np.array([0.003, -0.002, 0.001]))
    v_cat = mesh.vertices @ T_cat_true[:3, :3].T + T_cat_true[:3, 3]

    def model(v):
        return ObjectModel(1, v, np.asarray(mesh.faces), np.ptp(v, axis=0), 0.12, False, 0.1, 0.5, 0.0)

    T, rms_mm = pipeline_gap.align_model(model(v_cat), model(np.asarray(mesh.vertices)))
    assert np.allclose(T, T_cat_true, atol=5e-3) and rms_mm < 3.0  # the samples of two surfaces differ
    T_cam_true = make_transform(rpy_to_matrix(np.array([0.3, 0.2, -1.0])), np.array([0.05, 0.0, 0.8]))
    T_cam_cat = T_cam_true @ np.linalg.inv(T_cat_true)  # what an estimate in the catalogue's frame says
    row = {
        "scene_id": 1,
        "im_id": 0,
        "obj_id": 1,
        "score": 1.0,
        "time": 2.0,
        "R": T_cam_cat[:3, :3],
        "t_m": T_cam_cat[:3, 3],
    }
    (out,) = pipeline_gap.aligned_rows([row, {**row, "obj_id": 9}], {1: T})
    assert np.allclose(np.reshape(out["R_m2c"], (3, 3)), T_cam_true[:3, :3], atol=0.03)
    assert np.allclose(np.array(out["t_m2c_mm"]) / 1000, T_cam_true[:3, 3], atol=0.003)
