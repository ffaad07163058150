"""The Rerun recordings open ready to read: real small jobs (serial pose estimation on a generated
dataset, the catalogue worker on generated strokes), read back with ``rerun.chunk.RrdReader``:
they verify, carry their blueprint (layout, framing, zoom), hold the expected entities, label
only the estimate, and mark where the refinement starts; the rendered depth and the projected
outlines agree with the data."""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from rerun.chunk import RrdReader

from plausible.jobs.catalogue import recording as catalogue_recording
from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.estimate import recording
from plausible.pipeline.geometry import raycast
from plausible.pipeline.pose.support_tree import SupportTree

RERUN = Path(sys.executable).parent / "rerun"


@functools.cache
def _entities(path: Path, blueprint: bool = False) -> dict[str, dict[str, list]]:
    """Per entity path (no leading slash), per column (``Archetype:field`` or a timeline), the
    values of every row of the recording (or of its blueprint) store; image buffers and point
    positions are left out (large, and not what the tests look at)."""
    reader = RrdReader(path)
    stores = reader.blueprints() if blueprint else reader.recordings()
    assert len(stores) == 1, stores
    out: dict[str, dict[str, list]] = {}
    for chunk in reader.stream(store=stores[0]).to_chunks():
        rb = chunk.to_record_batch()
        cols = out.setdefault(str(chunk.entity_path).lstrip("/"), {})
        for name in rb.schema.names:
            if not name.startswith("rerun.") and not name.endswith((":buffer", ":positions")):
                cols.setdefault(name, []).extend(rb.column(name).to_pylist())
    return out


def _views(bp: dict) -> dict[str, dict]:
    """Views of a blueprint by display name: kind, origin, contents and their other entities."""
    views = {}
    for path, cols in bp.items():
        if path.startswith("view/") and path.count("/") == 1:
            name = cols["ViewBlueprint:display_name"][0][0]
            views[name] = {
                "kind": cols["ViewBlueprint:class_identifier"][0][0],
                "origin": cols["ViewBlueprint:space_origin"][0][0],
                "contents": bp.get(f"{path}/ViewContents", {}).get("ViewContents:query", [[]])[0],
                "path": path,
            }
    return views


def _verify(*paths: Path) -> None:
    proc = subprocess.run([str(RERUN), "rrd", "verify", *map(str, paths)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.fixture(scope="module")
def pose_run(cuboid_dataset, tmp_path_factory):
    """One image through the real job (serial path), its recording as the job writes it (with the
    dataset's RGB), and the same image's recording written without the RGB."""
    out = tmp_path_factory.mktemp("rec")
    seen = []
    original = recording.write_image_recording

    def spy(path, recording_id, result, models, **kw):
        seen.append((result, models))
        return original(path, recording_id, result, models, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(recording, "write_image_recording", spy)
    try:
        cfg = estimate_poses.build_config("pipf", seed=0, particles=6, iterations=2)
        summary = estimate_poses.run(str(cuboid_dataset), str(out), cfg, serial=True, limit=1, progress=False)
    finally:
        mp.undo()
    assert summary["counts"]["ok"] == 1
    result, models = seen[0]
    with_rgb = recording.recording_path(out, result.key.scene_id, result.key.im_id)
    plain = out / "plain.rrd"
    recording.write_image_recording(plain, "test-plain", result, models)
    return SimpleNamespace(result=result, models=models, plain=plain, with_rgb=with_rgb, dataset=cuboid_dataset)


def test_pose_recordings_verify(pose_run):
    assert pose_run.plain.is_file()
    _verify(pose_run.plain, pose_run.with_rgb)


def test_pose_blueprint_layout_and_framing(pose_run):
    bp = _entities(pose_run.with_rgb, blueprint=True)
    views = _views(bp)
    kinds = sorted(v["kind"] for v in views.values())
    assert kinds == ["2D", "2D", "2D", "2D", "3D", "TextLog", "TimeSeries"], views
    scene = next(v for v in views.values() if v["kind"] == "3D")
    assert scene["origin"] == "world"
    # depth images stay out of the 3D view (they would be drawn as clouds in the frustum)
    assert {f"- {recording.DEPTH}", f"- {recording.RENDERED}", f"- {recording.RESIDUAL}"} <= set(scene["contents"])
    assert views["RGB + estimate"]["contents"][0] == f"+ {recording.IMAGE}"
    assert views["observed depth"]["contents"] == [f"+ {recording.DEPTH}"]
    assert views["rendered depth"]["contents"] == [f"+ {recording.RENDERED}"]
    (plot,) = [v for v in views.values() if v["kind"] == "TimeSeries"]
    assert plot["origin"] == recording.LOGLIK  # one plot holds every log-likelihood series
    # the 3D view is the large one: first in a horizontal root taking 3/5 of the width
    containers = [c for p, c in bp.items() if p.startswith("container/")]
    (root,) = [c for c in containers if c.get("ContainerBlueprint:col_shares") == [[3.0, 2.0]]]
    assert root["ContainerBlueprint:contents"][0][0] == scene["path"]
    # framed on the objects: the eye looks at the estimate from closer than the camera
    eye = bp[f"{scene['path']}/EyeControls3D"]
    target, position = np.array(eye["EyeControls3D:look_target"][0][0]), np.array(eye["EyeControls3D:position"][0][0])
    centres = pose_run.result.states_world[:, :3]
    cam = pose_run.result.record.T_world_cam[:3, 3]
    assert np.linalg.norm(target - centres.mean(axis=0)) < 0.1
    assert np.linalg.norm(position - target) < 0.7 * np.linalg.norm(cam - target)
    # the 2D views are zoomed on the objects: every estimated centre projects inside the window
    (x0, x1), (y0, y1) = (
        bp[f"{views['observed depth']['path']}/VisualBounds2D"]["VisualBounds2D:range"][0][0][k]
        for k in ("x_range", "y_range")
    )
    intr = pose_run.result.record.intrinsics
    assert (x1 - x0) * (y1 - y0) < 0.8 * intr.width * intr.height
    uv = recording.camera.project(pose_run.result.T_cam_obj[:, :3, 3], intr)
    assert np.all((uv[:, 0] > x0) & (uv[:, 0] < x1) & (uv[:, 1] > y0) & (uv[:, 1] < y1))
    # the time panel follows the last iteration of the iteration timeline
    assert bp["time_panel"]["TimePanelBlueprint:timeline"][0] == ["iteration"]


def test_pose_recording_entities(pose_run):
    ents = _entities(pose_run.with_rgb)
    expected = {
        recording.CAMERA,
        recording.IMAGE,
        recording.DEPTH,
        recording.RENDERED,
        recording.RESIDUAL,
        recording.OUTLINE,
        recording.OUTLINE_LABELS,
        recording.CLOUD,
        recording.GROUND_TRUTH,
        recording.ESTIMATE,
        recording.ESTIMATE_LABELS,
        recording.PARTICLES,
        recording.ITERATION_BEST,
        f"{recording.LOGLIK}/best_so_far",
        f"{recording.LOGLIK}/iteration_best",
        f"{recording.LOGLIK}/iteration_mean",
        recording.PHASE,
    }
    assert expected <= set(ents), expected - set(ents)
    depth = pose_run.result.record.depth_m
    fmt = ents[recording.IMAGE]["Image:format"][0][0]
    assert (fmt["height"], fmt["width"]) == depth.shape  # the dataset's RGB, at the depth's resolution
    n_models = len(pose_run.models)
    assert len(ents[recording.ESTIMATE]["Boxes3D:half_sizes"][0]) == n_models
    assert len(ents[recording.GROUND_TRUTH]["Boxes3D:half_sizes"][0]) == len(pose_run.result.record.gt)
    n_iter = len(pose_run.result.history)
    for series in ("best_so_far", "iteration_best", "iteration_mean"):
        assert len(ents[f"{recording.LOGLIK}/{series}"]["Scalars:scalars"]) == n_iter
    # without RGB the image view falls back to the depth
    plain = _entities(pose_run.plain)
    assert recording.IMAGE not in plain and recording.DEPTH in plain and recording.OUTLINE in plain
    views = _views(_entities(pose_run.plain, blueprint=True))
    assert views["observed depth + estimate"]["contents"][0] == f"+ {recording.DEPTH}"


def test_labels_only_on_the_estimate(pose_run):
    ents = _entities(pose_run.with_rgb)
    labelled = {p: cols for p, cols in ents.items() for c in cols if c.endswith(":labels")}
    assert set(labelled) == {recording.ESTIMATE_LABELS, recording.OUTLINE_LABELS}
    want = [f"obj {m.obj_id}" for m in pose_run.models]
    assert ents[recording.ESTIMATE_LABELS]["Points3D:labels"][0] == want
    assert ents[recording.OUTLINE_LABELS]["Points2D:labels"][0] == want
    gt_color = ents[recording.GROUND_TRUTH]["Boxes3D:colors"][0]
    est_color = ents[recording.ESTIMATE]["Boxes3D:colors"][0]
    assert gt_color != est_color


def test_phase_is_recorded_and_marked(pose_run):
    history = pose_run.result.history
    phases = [it.phase for it in history]
    assert phases[0] == "assignment" and "filter" in phases and "refinement" in phases and "sweep" in phases
    first_filter, first_refine, first_sweep = phases.index("filter"), phases.index("refinement"), phases.index("sweep")
    assert set(phases[:first_filter]) == {"assignment"}  # the support tree first, then the filter
    assert set(phases[first_refine:first_sweep]) == {"refinement"}  # the refinement comes once, after the filter
    assert set(phases[first_sweep:]) == {"sweep"}  # then the sweep, recorded as its own phase
    ents = _entities(pose_run.with_rgb)
    log = ents[recording.PHASE]
    assert log["TextLog:text"] == [[SupportTree.text], ["filter"], ["refinement"], ["object-wise sweep"]]
    assert log["iteration"] == [history[i].iteration for i in (0, first_filter, first_refine, first_sweep)]
    marker = ents[f"{recording.LOGLIK}/refinement_starts"]
    assert marker["iteration"] == [history[first_refine].iteration]


def test_rendered_depth_of_the_ground_truth_matches_the_observed_depth(pose_run):
    record = pose_run.result.record
    models = [next(m for m in pose_run.models if m.obj_id == g.obj_id) for g in record.gt]
    rendered = recording.rendered_depth(record, models, np.stack([g.T_cam_obj for g in record.gt]))
    assert rendered.shape == record.depth_m.shape
    rays = raycast.RayGrid.of(record.intrinsics)
    table = raycast.table_depth(rays, record.T_cam_world, raycast.TABLE_HALF_SIZE_M)
    on_boxes = (np.abs(rendered - table) > 1e-6) & (record.depth_m > 0)
    assert np.count_nonzero(on_boxes) > 500
    err = np.abs(rendered - record.depth_m)[on_boxes]
    assert np.median(err) < 0.003, np.median(err)
    res = recording.residual_image(rendered, record.depth_m)
    assert np.median(res[on_boxes].astype(float), axis=0).min() > 200  # agreement is near white
    # the outline of each box (projected with the intrinsics) bounds its rendered silhouette
    for g, m in zip(record.gt, models):
        alone = np.zeros_like(rendered)
        raycast.add_box(alone, rays, g.T_cam_obj, m.half_extents)
        v, u = np.nonzero(alone)
        (uv,) = recording.box_outlines_uv(g.T_cam_obj[None], m.half_extents[None], record.intrinsics)
        assert abs(uv[:, 0].min() - u.min()) < 1.5 and abs(uv[:, 0].max() - u.max()) < 1.5
        assert abs(uv[:, 1].min() - v.min()) < 1.5 and abs(uv[:, 1].max() - v.max()) < 1.5


@pytest.fixture(scope="module")
def catalogue_recordings(tmp_path_factory):
    """The catalogue worker in process on 2 generated annotations of one image, with the
    recording it writes."""
    from plausible.jobs.catalogue.job import collect_items
    from plausible.jobs.catalogue.worker import CatalogueWorker
    from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate
    from plausible.pipeline.catalogue.config import CatalogueConfig

    root = generate(
        tmp_path_factory.mktemp("data") / "strokes_rec",
        StrokeGeneratorConfig(
            annotations=2, kinds=("box", "duck"), objects_per_scene=(2, 2), width=320, height=240, min_pixels=150
        ),
        progress=False,
    )
    out = tmp_path_factory.mktemp("cat")
    worker = CatalogueWorker(str(root), "test", str(out), CatalogueConfig().to_dict(), 0, True)
    items, _ = collect_items(worker.dataset)
    key = (items[0]["scene_id"], items[0]["im_id"])
    its = [it for it in items if (it["scene_id"], it["im_id"]) == key]
    rows = [worker.process(it) for it in its]
    path = Path(worker.record(key[0], key[1], *rows))
    return SimpleNamespace(path=path, rows=rows)


def test_catalogue_recording_blueprint_and_entities(catalogue_recordings):
    path, rows = catalogue_recordings.path, catalogue_recordings.rows
    _verify(path)
    views = _views(_entities(path, blueprint=True))
    kinds = sorted(v["kind"] for v in views.values())
    assert kinds == ["2D", "2D", "3D", "TextDocument"], views
    assert views["RGB + strokes"]["contents"][0] == f"+ {catalogue_recording.RGB}"
    scene = next(v for v in views.values() if v["kind"] == "3D")
    assert f"- {catalogue_recording.DEPTH}" in scene["contents"]
    bp = _entities(path, blueprint=True)
    hidden = [
        p
        for p, c in bp.items()
        if p.endswith("/completed/visualizers") and c.get("EntityBehavior:visible") == [[False]]
    ]
    assert len(hidden) == len(rows)  # the completed clouds are hidden (they cover the points by source)
    assert f"{scene['path']}/EyeControls3D" in bp
    ents = _entities(path)
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok, rows
    key = SimpleNamespace(name=f"{rows[0]['scene_id']:06d}_{rows[0]['im_id']:06d}")
    for r in ok:
        base = f"{catalogue_recording.OBJECTS}/{catalogue_recording.short_id(r['annotation_id'], key)}"
        assert {f"{base}/mesh", f"{base}/strokes_3d", f"{base}/segment", f"{base}/label"} <= set(ents)
    labelled = sorted(p for p, cols in ents.items() for c in cols if c.endswith(":labels"))
    assert labelled == sorted(
        [f"{catalogue_recording.OBJECTS}/{catalogue_recording.short_id(r['annotation_id'], key)}/label" for r in ok]
        + [catalogue_recording.IMAGE_LABELS]
    )
    doc = ents[catalogue_recording.SUMMARY]["TextDocument:text"][0][0]
    table = [line for line in doc.splitlines() if line.startswith("| ")][1:]  # past the header
    assert [line.split(" | ")[0][2:] for line in table] == [
        catalogue_recording.short_id(r["annotation_id"], key) for r in rows
    ]


def test_rendered_depth_of_meshes_is_drawn_as_the_evaluator_draws_them(pose_run):
    """Models without a ray shape (any mesh) get a rendered depth too (pyrender, the evaluator's
    ObjectDepth): on the boxes' own meshes it agrees with their exact ray cast."""
    from dataclasses import replace

    record = pose_run.result.record
    boxes = [next(m for m in pose_run.models if m.obj_id == g.obj_id) for g in record.gt]
    meshes = [replace(m, is_box=False, cylinder_axis=-1) for m in boxes]
    T = np.stack([g.T_cam_obj for g in record.gt])
    cast, drawn = recording.rendered_depth(record, boxes, T), recording.rendered_depth(record, meshes, T)
    assert drawn.shape == cast.shape
    both = (cast > 0) & (drawn > 0)
    assert np.count_nonzero(both) > 0.9 * np.count_nonzero(cast > 0)
    assert np.median(np.abs(drawn - cast)[both]) < 0.001
