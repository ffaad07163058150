"""The catalogue as a model source: meshes into their model frames, symmetries, physics, read back."""

import json

import numpy as np
import pytest
import trimesh

from plausible import cli
from plausible.datasets import bop_io, catalogue_io, models_io
from plausible.pipeline.geometry.transforms import make_transform, rpy_to_matrix
from plausible.schemas import catalogue as S

BOX_M = (0.09, 0.06, 0.04)
CYL_M = (0.03, 0.10)  # radius, height
DENSITY = 500.0


def _row(aid: str, obj_id, mesh, planes) -> dict:
    return {
        S.ANNOTATION_ID: aid,
        S.SCENE_ID: 1,
        S.IM_ID: 0,
        S.OBJ_ID: obj_id,
        S.STATUS: S.STATUS_OK,
        S.N_GEOMETRIC: 1,
        S.N_SYMMETRY: len(planes),
        S.N_SEGMENT: 100,
        S.N_POINTS: 100,
        S.POINTS_PATH: catalogue_io.points_relpath(aid),
        S.MESH_PATH: catalogue_io.mesh_relpath(aid),
        S.MESH_METHOD: "shell",
        S.WATERTIGHT: True,
        S.VOLUME_MM3: float(mesh.volume * 1e9),
        S.CENTROID_MM: list(mesh.center_mass * 1000),
        S.MASS_KG: float(mesh.volume * DENSITY),
        S.DENSITY: DENSITY,
        S.SYMMETRY_PLANES: planes,
        S.WALL_TIME_S: 0.1,
        S.CONFIG_DIGEST: "test",
        S.SEED: 0,
    }


def _posed(mesh, T_cam_obj, plane_normals_obj):
    mesh = mesh.copy()
    mesh.apply_transform(T_cam_obj)
    c_mm = T_cam_obj[:3, 3] * 1000
    planes = []
    for n in plane_normals_obj:
        n_cam = T_cam_obj[:3, :3] @ np.asarray(n, float)
        planes.append({"normal": n_cam.tolist(), "offset_mm": float(-n_cam @ c_mm), "straight": False})
    return mesh, planes


@pytest.fixture(scope="module")
def catalogue_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("cat")
    cdir = catalogue_io.catalogue_dir(out)
    T_box = make_transform(rpy_to_matrix(np.array([0.4, -0.3, 1.1])), np.array([0.05, -0.02, 0.62]))
    T_cyl = make_transform(rpy_to_matrix(np.array([-0.7, 0.2, 0.5])), np.array([-0.08, 0.03, 0.70]))
    box, box_planes = _posed(trimesh.creation.box(BOX_M), T_box, np.eye(3))
    small, small_planes = _posed(trimesh.creation.box((0.05, 0.04, 0.03)), T_box, np.eye(3))
    big, big_planes = _posed(trimesh.creation.box((0.2, 0.1, 0.1)), T_box, np.eye(3))
    cyl, cyl_planes = _posed(trimesh.creation.cylinder(CYL_M[0], CYL_M[1], sections=96), T_cyl, [[0, 0, 1], [1, 0, 0]])
    rows = []
    for aid, obj_id, mesh, planes in [
        ("a_box", 1, box, box_planes),
        ("b_small", 1, small, small_planes),
        ("c_big", 1, big, big_planes),
        ("d_cyl", 2, cyl, cyl_planes),
    ]:
        catalogue_io.save_mesh(cdir / catalogue_io.mesh_relpath(aid), mesh.vertices, mesh.faces)
        rows.append(_row(aid, obj_id, mesh, planes))
    rows.append(
        {
            S.ANNOTATION_ID: "e_failed",
            S.SCENE_ID: 1,
            S.IM_ID: 0,
            S.OBJ_ID: 3,
            S.STATUS: S.STATUS_FAILED,
            S.FAILURE: "empty_segment",
            S.REASON: "nothing",
            S.N_GEOMETRIC: 1,
            S.N_SYMMETRY: 0,
            S.WALL_TIME_S: 0.1,
            S.CONFIG_DIGEST: "test",
            S.SEED: 0,
        }
    )
    catalogue_io.save_catalogue(catalogue_io.catalogue_path(out), rows)
    return out, {"a_box": box, "d_cyl": cyl}


def _maps_onto_itself(v: np.ndarray, T: np.ndarray, tol_m: float) -> bool:
    from scipy.spatial import cKDTree

    d, _ = cKDTree(v).query(v @ T[:3, :3].T + T[:3, 3])
    return bool(d.max() < tol_m)


def test_catalogue_meshes_round_trip_as_models(catalogue_out, tmp_path):
    out, originals = catalogue_out
    models_dir = tmp_path / "models"
    assert cli.main(["catalogue-to-models", str(out), str(models_dir), "-q"]) == 0
    assert sorted(p.name for p in models_dir.glob("obj_*.ply")) == ["obj_000001.ply", "obj_000002.ply"]
    raw = trimesh.load(models_dir / "obj_000001.ply", force="mesh", process=False)  # mm on disk, bbox-centred
    assert np.allclose(raw.bounds.sum(axis=0), 0, atol=0.5) and raw.extents.max() > 80
    models = models_io.load_models(models_dir)
    box, cyl = models[1], models[2]
    assert box.is_box and np.allclose(sorted(box.size), sorted(BOX_M), atol=5e-4)  # the median, not the small one
    assert box.mass_kg == pytest.approx(np.prod(BOX_M) * DENSITY, rel=1e-3) and box.friction == 0.5
    assert box.diameter == pytest.approx(np.linalg.norm(BOX_M), rel=1e-3)
    assert len(box.symmetries) == 3 and all(_maps_onto_itself(box.vertices, T, 1e-4) for T in box.symmetries)
    sources = json.loads((models_dir / models_io.SOURCES_FILE).read_text())
    for obj_id, aid in ((1, "a_box"), (2, "d_cyl")):  # T_cam_model takes the model back onto the catalogue mesh
        assert sources[str(obj_id)]["annotation_id"] == aid
        T = np.array(sources[str(obj_id)]["T_cam_model"]).reshape(4, 4)
        v_cam_mm = models[obj_id].vertices * 1000 @ T[:3, :3].T + T[:3, 3]
        assert np.allclose(v_cam_mm, originals[aid].vertices * 1000, atol=0.01)
    info = bop_io.load_models_info(models_dir / models_io.INFO_FILE)
    ((axis, offset),) = models_io.continuous_symmetries(info[2])
    k = int(np.argmax(np.abs(axis)))
    assert abs(axis[k]) == pytest.approx(1.0) and cyl.size[k] == pytest.approx(CYL_M[1], abs=5e-4)  # the can's axis
    assert np.allclose(offset, 0) and "symmetries_continuous" not in info[1]
    assert cyl.symmetries and all(_maps_onto_itself(cyl.vertices, T, 2e-3) for T in cyl.symmetries)  # end over end


def test_a_mapping_file_decides_which_annotations_and_as_what(catalogue_out, tmp_path):
    out, _ = catalogue_out
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"d_cyl": 7, "e_failed": 8}))
    assert cli.main(["catalogue-to-models", str(out), str(tmp_path / "m"), "--mapping", str(mapping), "-q"]) == 0
    assert sorted(models_io.load_models(tmp_path / "m")) == [7]
    assert cli.main(["catalogue-to-models", str(tmp_path / "nothing"), str(tmp_path / "m2"), "-q"]) == 2
