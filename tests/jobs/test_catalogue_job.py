"""The catalogue job end to end: generated dataset, 2-worker Ray, real Parquet, PLY and .rrd files,
failure rows for bad annotations, reruns that skip what is done, evaluation against ground truth."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from plausible.datasets import bop_io, catalogue_io, strokes_io
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.catalogue import job as build_catalogue
from plausible.jobs.catalogue.worker import CatalogueWorker
from plausible.jobs.evaluate import catalogue as eval_catalogue
from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate
from plausible.pipeline.catalogue.config import CatalogueConfig
from plausible.schemas import catalogue as S

REPO = Path(__file__).resolve().parents[2]
BAD = {
    "bad_nogeo": "no_geometric_stroke",
    "bad_offimage": "strokes_off_image",
    "bad_nodepth": "no_depth_under_strokes",
    "bad_degenerate": "degenerate_hull",
    "bad_kind": "bad_annotation",
    "bad_short": "strokes_too_short",
}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """4 generated annotations (primitives and the duck, 320x240) plus bad ones in the first file."""
    root = generate(
        tmp_path_factory.mktemp("data") / "strokes_small",
        StrokeGeneratorConfig(
            annotations=4,
            kinds=("box", "cylinder", "sphere", "duck"),
            objects_per_scene=(2, 2),
            width=320,
            height=240,
            min_pixels=150,
            seed=3,
        ),
        progress=False,
    )
    path = strokes_io.list_stroke_files(root)[0]
    sf = strokes_io.load_strokes(path)
    on_object = sf.annotations[0].strokes[1].points_uv[0]  # a scribble point: on the object
    raw = json.loads(path.read_text())
    S_ = lambda kind, pts: {"kind": kind, "points": np.asarray(pts, float).tolist()}  # noqa: E731
    raw["annotations"] += [
        {"annotation_id": "bad_nogeo", "strokes": [S_("symmetry", [on_object, on_object + 20])]},
        {"annotation_id": "bad_offimage", "strokes": [S_("geometric", [[400, 300], [420, 310], [430, 330]])]},
        {"annotation_id": "bad_nodepth", "strokes": [S_("geometric", [[8, 8], [20, 8], [20, 20], [8, 20]])]},
        {
            "annotation_id": "bad_degenerate",
            "obj_id": sf.annotations[0].obj_id,
            "strokes": [S_("geometric", [on_object] * 10)],
        },
        {"annotation_id": "bad_kind", "strokes": [S_("outline", [[1, 2], [3, 4]])]},
        {"annotation_id": "bad_short", "strokes": [S_("geometric", [on_object, on_object + 5])]},
    ]
    path.write_text(json.dumps(raw))
    cams = bop_io.load_scene_camera(root / "test" / f"{sf.scene_id:06d}" / "scene_camera.json")
    dpath = root / "test" / f"{sf.scene_id:06d}" / "depth" / f"{sf.im_id:06d}.png"
    depth = bop_io.load_depth(dpath, cams[sf.im_id].depth_scale)
    depth[0:30, 0:30] = 0.0  # no readings under bad_nodepth
    bop_io.save_depth(dpath, depth, cams[sf.im_id].depth_scale)
    return root


@pytest.fixture(scope="module")
def first_run(dataset, tmp_path_factory, ray_local):
    out = tmp_path_factory.mktemp("out")
    summary = build_catalogue.run(str(dataset), str(out), workers=2, progress=False)
    return out, summary


def test_every_annotation_has_a_row_and_bad_ones_fail_with_their_reason(first_run):
    out, summary = first_run
    rows = {r[S.ANNOTATION_ID]: r for r in catalogue_io.load_catalogue(catalogue_io.catalogue_path(out))}
    assert len(rows) == 4 + len(BAD)
    for aid, code in BAD.items():
        assert rows[aid][S.STATUS] == S.STATUS_FAILED and rows[aid][S.FAILURE] == code, rows[aid]
        assert rows[aid][S.REASON]
    assert "strokes/000001/000000.json" in rows["bad_kind"][S.REASON] and "kind" in rows["bad_kind"][S.REASON]
    good = [r for a, r in rows.items() if a not in BAD]
    assert all(r[S.STATUS] == S.STATUS_OK for r in good), [r[S.REASON] for r in good]
    assert summary["counts"]["ok"] == 4 and summary["counts"]["failed"] == len(BAD)
    assert summary["counts"]["processed"] == 4 + len(BAD)


def test_outputs_are_closed_meshes_and_clouds_in_mm(first_run, dataset):
    import trimesh

    out, _ = first_run
    cat = catalogue_io.catalogue_dir(out)
    for r in catalogue_io.load_catalogue(catalogue_io.catalogue_path(out)):
        if r[S.STATUS] != S.STATUS_OK:
            continue
        pc = catalogue_io.load_points(cat / r[S.POINTS_PATH])
        assert len(pc.points_m) == r[S.N_POINTS] and pc.source is not None
        raw = trimesh.load(cat / r[S.MESH_PATH], process=False)
        assert raw.is_watertight and r[S.WATERTIGHT]
        # mm on disk: the mesh sits where the cloud is, 0.3-1 m in front of the camera.
        assert 300 < np.median(np.asarray(raw.vertices)[:, 2]) < 1000
        assert r[S.MASS_KG] == pytest.approx(r[S.VOLUME_MM3] * 1e-9 * r[S.DENSITY])
        ds_model = bop_io.load_models_info(dataset / "models" / "models_info.json")[r[S.OBJ_ID]]
        assert 0.3 * ds_model["diameter"] < np.linalg.norm(r[S.BBOX_SIZE_MM]) < 2.0 * ds_model["diameter"]


def test_one_recording_per_annotated_image_and_they_verify(first_run, dataset):
    out, _ = first_run
    recs = sorted((catalogue_io.catalogue_dir(out) / "recordings").glob("*.rrd"))
    images = {(p.parent.name, p.stem) for p in strokes_io.list_stroke_files(dataset)}
    assert len(recs) == len(images)
    res = subprocess.run(
        [str(REPO / ".venv" / "bin" / "rerun"), "rrd", "verify", *map(str, recs)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_results_do_not_depend_on_the_worker(first_run, dataset, tmp_path):
    out, _ = first_run
    rows = {r[S.ANNOTATION_ID]: r for r in catalogue_io.load_catalogue(catalogue_io.catalogue_path(out))}
    items, _ = build_catalogue.collect_items(StrokeDataset(dataset))
    item = next(i for i in items if i["annotation_id"] not in BAD)
    row = CatalogueWorker(str(dataset), "test", str(tmp_path), CatalogueConfig().to_dict(), 0).process(item)
    ref = rows[item["annotation_id"]]
    assert row[S.N_POINTS] == ref[S.N_POINTS] and row[S.VOLUME_MM3] == pytest.approx(ref[S.VOLUME_MM3])


def test_meshes_work_in_pybullet_and_pyrender(first_run):
    import pybullet as p

    from plausible.pipeline.geometry import camera
    from plausible.workers.rendering import Renderer

    out, _ = first_run
    cat = catalogue_io.catalogue_dir(out)
    r = next(r for r in catalogue_io.load_catalogue(catalogue_io.catalogue_path(out)) if r[S.STATUS] == S.STATUS_OK)
    mesh = catalogue_io.load_mesh(cat / r[S.MESH_PATH])
    mesh.apply_translation(-mesh.center_mass)
    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid), physicsClientId=cid)
        # A dynamic body: pybullet takes the convex hull of the vertices.
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=mesh.vertices.tolist(), physicsClientId=cid)
        body = p.createMultiBody(r[S.MASS_KG], shape, basePosition=[0, 0, 0.3], physicsClientId=cid)
        p.changeDynamics(body, -1, rollingFriction=0.02, spinningFriction=0.02, physicsClientId=cid)
        # A static body: the mesh itself as concave triangles; rays from above hit its surface.
        static = p.createCollisionShape(
            p.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.faces.reshape(-1).tolist(),
            flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
            physicsClientId=cid,
        )
        sbody = p.createMultiBody(0, static, basePosition=[1.0, 0, 0.5], physicsClientId=cid)
        for _ in range(1200):
            p.stepSimulation(physicsClientId=cid)
        pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        lin, _ = p.getBaseVelocity(body, physicsClientId=cid)
        assert 0.0 < pos[2] < 0.3 and np.linalg.norm(lin) < 0.05  # fell and came to rest on the plane
        hits = p.rayTestBatch(
            [[1.0 + dx, 0, 1.0] for dx in (-0.01, 0, 0.01)],
            [[1.0 + dx, 0, 0.0] for dx in (-0.01, 0, 0.01)],
            physicsClientId=cid,
        )
        top = 0.5 + mesh.vertices[:, 2].max()
        assert all(h[0] == sbody and 0.5 < h[3][2] <= top + 1e-6 for h in hits)
    finally:
        p.disconnect(cid)
    intr = camera.Intrinsics(300.0, 300.0, 79.5, 59.5, 160, 120)
    T_world_cam = np.eye(4)
    T_world_cam[2, 3] = -0.5  # looking along +z at the mesh around the origin
    renderer = Renderer(160, 120)
    try:
        depth = renderer.render_depth(renderer.make_scene([mesh], intr, T_world_cam, with_table=False), np.eye(4)[None])
    finally:
        renderer.close()
    assert (depth > 0).sum() > 100 and np.all(depth[depth > 0] < 0.6)


def test_a_rerun_skips_what_is_done_and_redoes_what_is_missing(first_run, dataset):
    out, _ = first_run
    cat = catalogue_io.catalogue_dir(out)
    before = catalogue_io.load_catalogue(catalogue_io.catalogue_path(out))
    mtimes = {p: p.stat().st_mtime_ns for p in (cat / "points").glob("*.ply")}
    again = build_catalogue.run(str(dataset), str(out), workers=2, progress=False)
    assert again["counts"]["processed"] == 0 and again["counts"]["skipped"] == len(before)
    assert catalogue_io.load_catalogue(catalogue_io.catalogue_path(out)) == before
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())
    # Lose one image's recording: only that image's annotations are redone.
    rec = sorted((cat / "recordings").glob("*.rrd"))[-1]
    rec.unlink()
    n_image = sum(1 for r in before if f"{r[S.SCENE_ID]:06d}_{r[S.IM_ID]:06d}" == rec.stem)
    third = build_catalogue.run(str(dataset), str(out), workers=2, progress=False)
    assert third["counts"]["processed"] == n_image and rec.exists()


def test_evaluation_reports_similarity_per_kind(first_run, dataset):
    out, _ = first_run
    summary = eval_catalogue.run(str(dataset), str(out), n_samples=8000)
    cat = catalogue_io.catalogue_dir(out)
    assert (cat / "eval.json").exists() and "| **all** |" in (cat / "eval.md").read_text()
    a = summary["all"]
    assert a["evaluated"] == 4 and a["failed"] == 1  # bad_degenerate names its object
    assert a["similarity_mean"] > 75.0 and a["fscore_mean"] > 0.6
    assert a["similarity_mean_all"] < a["similarity_mean"]
    assert set(summary["per_kind"]) <= {"box", "cylinder", "sphere", "duck"}
    for r in summary["annotations"]:
        assert 0.0 <= r["similarity"] <= 100.0 and r["hausdorff"] >= r["chamfer"] > 0
        # The breakdown accounts for the whole Hausdorff distance, and the camera saw part of each object.
        b = r["hausdorff_breakdown"]
        assert max(v for v in b.values() if v is not None) == pytest.approx(r["hausdorff"])
        assert b["from_observed"] is not None and b["to_visible"] is not None
    assert "Where the Hausdorff distance comes from" in (cat / "eval.md").read_text()


def test_the_command_line_runs_and_a_missing_dataset_is_an_error(tmp_path, capsys):
    assert build_catalogue.main(["--dataset", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "dataset directory not found" in capsys.readouterr().err


def test_exit_codes_count_failed_annotations():
    assert build_catalogue.exit_code({"ok": 4, "failed": 0}) == build_catalogue.EXIT_OK == 0
    assert build_catalogue.exit_code({"ok": 4, "failed": 5}) == build_catalogue.EXIT_SOME_FAILED
    assert build_catalogue.exit_code({"ok": 0, "failed": 5}) == build_catalogue.EXIT_ALL_FAILED
