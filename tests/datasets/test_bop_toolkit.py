"""What the BOP toolkit sees: the results CSV passes its checks and its file name parses; the
generated datasets carry the files its evaluation scripts read (camera.json, models_eval/,
scene_gt_info.json, mask/, mask_visib/), consistent with each other.

The toolkit (github.com/thodan/bop_toolkit, ``bop_toolkit_lib``) is not on PyPI, so the two checks
it runs on a results file are re-implemented here, faithfully, from its source:
``bop_toolkit_lib/inout.py`` at commit a3b32563d8e79984275b60246b784429989c2431
(``load_bop_results``, ``check_consistent_timings``, ``check_bop_results``,
``parse_result_filename``), and ``bop_toolkit_lib/misc.py::calc_2d_bbox`` of the same commit for
the bounding boxes of ``scripts/calc_gt_info.py``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from plausible.datasets import bop_io, results_io


# --------------------------------------------------------------------------- the toolkit, re-implemented
def load_bop_results(path, version="bop19"):
    """bop_toolkit_lib/inout.py::load_bop_results (without its max_num_estimates_per_image option)."""
    results = []
    if version == "bop19":
        header = "scene_id,im_id,obj_id,score,R,t,time"
        with open(path) as f:
            line_id = 0
            for line in f:
                line_id += 1
                if line_id == 1 and header in line:
                    continue
                else:
                    elems = line.split(",")
                    if len(elems) != 7:
                        raise ValueError(f"A line does not have 7 comma-sep. elements: {line}")
                    result = {
                        "scene_id": int(elems[0]),
                        "im_id": int(elems[1]),
                        "obj_id": int(elems[2]),
                        "score": float(elems[3]),
                        "R": np.array(list(map(float, elems[4].split())), np.float64).reshape((3, 3)),
                        "t": np.array(list(map(float, elems[5].split())), np.float64).reshape((3, 1)),
                        "time": float(elems[6]),
                    }
                    results.append(result)
    else:
        raise ValueError("Unknown version of BOP results.")
    return results


def check_consistent_timings(results, im_id_key):
    """bop_toolkit_lib/inout.py::check_consistent_timings."""
    times = {}
    times_available = True
    for result in results:
        scene_id, im_id = result["scene_id"], result[im_id_key]
        result_key = f"{scene_id:06d}_{im_id:06d}"
        if result["time"] < 0:
            times_available = False
        if result_key in times:
            if abs(times[result_key] - result["time"]) > 0.001:
                check_msg = (
                    f"The running time for scene {scene_id} and image {im_id} is not the same for all estimates."
                )
                return False, check_msg, times, times_available
        else:
            times[result_key] = result["time"]
    return True, "OK", times, times_available


def check_bop_results(path, version="bop19"):
    """bop_toolkit_lib/inout.py::check_bop_results."""
    try:
        results = load_bop_results(path, version)
        if len(results) == 0:
            return False, "Empty results"
        if version == "bop19":
            check_timings, check_msg_timings, _, _ = check_consistent_timings(results, "im_id")
            if not check_timings:
                return False, check_msg_timings
    except Exception as e:
        return False, f"Error when loading BOP results: {e}"
    return True, "OK"


def parse_result_filename(result_filename):
    """bop_toolkit_lib/inout.py::parse_result_filename: (result_name, method, dataset, split,
    split_type, ext). Like the original it re-raises only ValueError with its message; a name
    without ``_`` or ``-`` fails with IndexError (the eval scripts index the same way)."""
    try:
        filename_split = os.path.basename(result_filename).split(".")
        result_name = filename_split[0]
        ext = ".".join(filename_split[1:])
        result_info = result_name.split("_")
        method = result_info[0]
        dataset_info = result_info[1].split("-")
        dataset = dataset_info[0]
        split = dataset_info[1]
        split_type = str(dataset_info[2]) if len(dataset_info) > 2 else None
        return result_name, method, dataset, split, split_type, ext
    except ValueError as e:
        raise ValueError(f"Wrong format for result file name {result_filename}") from e


def calc_2d_bbox(xs, ys):
    """bop_toolkit_lib/misc.py::calc_2d_bbox (no clipping, as calc_gt_info.py calls it)."""
    bb_min = [xs.min(), ys.min()]
    bb_max = [xs.max(), ys.max()]
    return [bb_min[0], bb_min[1], bb_max[0] - bb_min[0], bb_max[1] - bb_min[1]]


def _bbox_of(mask):
    ys, xs = mask.nonzero()
    return [int(e) for e in calc_2d_bbox(xs, ys)]


# --------------------------------------------------------------------------- result file names
@pytest.mark.parametrize(
    "method, dataset, split, name, parsed",
    [
        ("pipf", "my_boxes", "test", "pipf_myboxes-test.csv", ("pipf", "myboxes", "test", None)),
        ("pipf", "my_boxes-v2", "test", "pipf_myboxesv2-test.csv", ("pipf", "myboxesv2", "test", None)),  # FORMATS.md
        ("pipf", "my_boxes-1", "test", "pipf_myboxes1-test.csv", ("pipf", "myboxes1", "test", None)),
        ("PIMCMC", "cuboids", "test", "pimcmc_cuboids-test.csv", ("pimcmc", "cuboids", "test", None)),
        ("pf", "my.boxes v2", "val", "pf_myboxesv2-val.csv", ("pf", "myboxesv2", "val", None)),
        ("pf", "___", "test", "pf_dataset-test.csv", ("pf", "dataset", "test", None)),
        ("pipf", "tless", "test_primesense", "pipf_tless-test-primesense.csv", ("pipf", "tless", "test", "primesense")),
    ],
)
def test_result_file_names_parse_as_the_bop_toolkit_reads_them(tmp_path, method, dataset, split, name, parsed):
    path = results_io.bop_csv_path(tmp_path, method, dataset, split)
    assert path == tmp_path / "bop" / name
    _, *fields, ext = parse_result_filename(path)
    assert tuple(fields) == parsed and ext == "csv"


@pytest.mark.parametrize("name", ["pipf_my_boxes-test.csv", "pipf_myboxes.csv"])
def test_unsanitised_names_are_what_the_toolkit_rejects(name):
    with pytest.raises((ValueError, IndexError)):
        parse_result_filename(name)


# --------------------------------------------------------------------------- a generated dataset and a run on it
@pytest.fixture(scope="module")
def run_on_my_boxes(tmp_path_factory):
    """A small cuboid dataset in a folder named ``my_boxes-1`` and a pose-job run on it."""
    from plausible.jobs.common.config_file import apply_config_file
    from plausible.jobs.estimate import job as estimate_poses
    from plausible.jobs.generate.cuboids import GeneratorConfig, generate
    from plausible.pipeline.pose.config import EstimatorConfig

    base = tmp_path_factory.mktemp("bop")
    ds = generate(base / "my_boxes-1", GeneratorConfig(scenes_per_category=1, categories=("touching",)), progress=False)
    out = base / "out"
    filter_only = apply_config_file(EstimatorConfig(), Path(__file__).parents[1] / "data" / "filter_only.json")
    config = estimate_poses.build_config("pipf", 0, 4, 1, filter_only)  # the CSV's form is tested, not the search
    summary = estimate_poses.run(str(ds), str(out), config, serial=True, progress=False)
    return ds, out, summary


def _scenes(ds: Path):
    return sorted(p for p in (ds / "test").iterdir() if p.is_dir())


def test_the_run_csv_passes_the_bop_toolkit_checks(run_on_my_boxes):
    ds, out, summary = run_on_my_boxes
    csv_path = out / summary["outputs"]["bop_csv"]
    assert csv_path.name == "pipf_myboxes1-test.csv"
    assert csv_path == results_io.bop_csv_path(out, "pipf", ds.name, "test")
    _, method, dataset, split, split_type, ext = parse_result_filename(csv_path)
    assert (method, dataset, split, split_type, ext) == ("pipf", "myboxes1", "test", None, "csv")
    assert check_bop_results(csv_path) == (True, "OK")
    assert json.loads((out / "run.json").read_text())["dataset_name"] == "my_boxes-1"  # the folder's own name
    results = load_bop_results(csv_path)
    gt = bop_io.load_scene_gt(ds / "test" / "000001" / "scene_gt.json")[0]
    assert sorted(r["obj_id"] for r in results) == sorted(g.obj_id for g in gt)
    for r in results:
        assert np.allclose(r["R"] @ r["R"].T, np.eye(3), atol=1e-6) and np.linalg.det(r["R"]) > 0
        assert 400.0 < r["t"][2, 0] < 1500.0  # mm: the camera is 0.75 m to 1 m from the scene


def test_camera_json_and_models_eval_are_written(run_on_my_boxes):
    ds, _, _ = run_on_my_boxes
    raw = json.loads((ds / "camera.json").read_text())
    assert sorted(raw) == ["cx", "cy", "depth_scale", "fx", "fy", "height", "width"]
    cam = bop_io.load_camera_json(ds / "camera.json")
    for sdir in _scenes(ds):
        for im_id, rec in bop_io.load_scene_camera(sdir / "scene_camera.json").items():
            assert np.allclose(rec.K, cam.K) and rec.depth_scale == cam.depth_scale
            with Image.open(sdir / "depth" / f"{im_id:06d}.png") as im:
                assert im.size == (cam.width, cam.height)
    info = bop_io.load_models_info(ds / "models" / "models_info.json")
    assert bop_io.load_models_info(ds / "models_eval" / "models_info.json") == info
    for obj_id in info:
        evaluated = bop_io.model_path(ds, obj_id, bop_io.MODELS_EVAL_DIR)
        assert evaluated.read_bytes() == bop_io.model_path(ds, obj_id).read_bytes()
    assert sorted(p.name for p in (ds / "models_eval").iterdir()) == ["models_info.json"] + [
        f"obj_{i:06d}.ply" for i in sorted(info)
    ]


def _check_gt_info_against_masks(ds: Path) -> int:
    """Every instance's scene_gt_info entry agrees with its masks and the depth image; returns the
    number of instances checked."""
    n = 0
    targets = bop_io.load_targets(ds / "test_targets_bop19.json")
    for sdir in _scenes(ds):
        gt = bop_io.load_scene_gt(sdir / "scene_gt.json")
        info = bop_io.load_scene_gt_info(sdir / "scene_gt_info.json")
        assert sorted(info) == sorted(gt)
        for im_id, insts in gt.items():
            assert len(info[im_id]) == len(insts)
            with Image.open(sdir / "depth" / f"{im_id:06d}.png") as im:
                depth_valid = np.array(im) > 0
            listed = {
                t["obj_id"]: t["inst_count"] for t in targets if (t["scene_id"], t["im_id"]) == (int(sdir.name), im_id)
            }
            assert listed == {g.obj_id: sum(h.obj_id == g.obj_id for h in insts) for g in insts}  # hidden ones too
            for k, entry in enumerate(info[im_id]):
                assert sorted(entry) == sorted(
                    ["bbox_obj", "bbox_visib", "px_count_all", "px_count_valid", "px_count_visib", "visib_fract"]
                )
                for visib in (False, True):
                    with Image.open(bop_io.mask_path(sdir, im_id, k, visib)) as im:
                        assert im.mode == "L" and set(np.unique(np.array(im))) <= {0, 255}
                mask = bop_io.load_mask(bop_io.mask_path(sdir, im_id, k))
                visible = bop_io.load_mask(bop_io.mask_path(sdir, im_id, k, visib=True))
                assert mask.shape == visible.shape == depth_valid.shape
                assert not (visible & ~mask).any()
                assert entry["px_count_visib"] == int(visible.sum())
                assert entry["px_count_valid"] == int((mask & depth_valid).sum())
                assert entry["px_count_all"] >= int(mask.sum())
                assert entry["visib_fract"] == pytest.approx(
                    entry["px_count_visib"] / entry["px_count_all"] if entry["px_count_all"] else 0.0
                )
                if entry["px_count_visib"] > 0:
                    assert entry["bbox_visib"] == _bbox_of(visible)
                    x, y, w, h = entry["bbox_obj"]
                    inside = 0 < x and 0 < y and x + w < mask.shape[1] - 1 and y + h < mask.shape[0] - 1
                    if inside:  # not cut by the image border: the mask is the whole silhouette
                        assert entry["bbox_obj"] == _bbox_of(mask) and entry["px_count_all"] == int(mask.sum())
                else:  # calc_gt_info.py gives both boxes as -1 when nothing is visible
                    assert entry["bbox_obj"] == entry["bbox_visib"] == [-1, -1, -1, -1]
                n += 1
    return n


def test_scene_gt_info_agrees_with_the_masks(run_on_my_boxes):
    ds, _, _ = run_on_my_boxes
    assert _check_gt_info_against_masks(ds) >= 2


def test_the_stroke_generator_writes_the_same_bop_files(tmp_path):
    from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate

    cfg = StrokeGeneratorConfig(
        annotations=1, kinds=("box", "cylinder"), objects_per_scene=(1, 2), width=320, height=240, min_pixels=150
    )
    ds = generate(tmp_path / "stroke_set", cfg, progress=False)
    cam = bop_io.load_camera_json(ds / "camera.json")
    assert (cam.width, cam.height, cam.depth_scale) == (320, 240, 0.1)
    info = bop_io.load_models_info(ds / "models" / "models_info.json")
    assert bop_io.load_models_info(ds / "models_eval" / "models_info.json") == info
    assert all(bop_io.model_path(ds, i, bop_io.MODELS_EVAL_DIR).is_file() for i in info)
    assert _check_gt_info_against_masks(ds) >= 1


def test_an_object_cut_by_the_image_border_counts_its_whole_silhouette():
    import trimesh

    from plausible.jobs.generate import cuboids as sc
    from plausible.pipeline.geometry import camera
    from plausible.pipeline.synth.views import look_at
    from plausible.workers.rendering import Renderer

    renderer = Renderer(sc.WIDTH, sc.HEIGHT)
    try:
        intr = camera.Intrinsics.from_K(sc.K_DEFAULT, sc.WIDTH, sc.HEIGHT)
        T_world_cam = look_at(np.array([0.5, 0.0, 0.5]), np.zeros(3))
        meshes = [trimesh.creation.box((0.2, 0.1, 0.05))] * 3
        T_world_obj = np.stack([np.eye(4)] * 3)
        T_world_obj[:, :3, 3] = [[0.0, 0.0, 0.025], [0.0, 0.4, 0.025], [0.0, 0.6, 0.025]]  # inside, cut, outside
        clean = renderer.render_depth(renderer.make_scene(meshes, intr, T_world_cam), T_world_obj)
        _, masks = sc._visibility(renderer, meshes, intr, T_world_cam, T_world_obj, clean)
        info = sc.image_gt_info(renderer, meshes, intr, T_world_cam, T_world_obj, masks, clean > 0)
        full, (u0, v0) = sc.whole_silhouette(renderer, meshes[1], intr, T_world_cam, T_world_obj[1])
    finally:
        renderer.close()
    inside, cut, outside = info
    assert inside["px_count_all"] == masks[0][0].sum() and inside["bbox_obj"] == _bbox_of(masks[0][0])
    assert cut["px_count_all"] == full.sum() > masks[1][0].sum() > 0
    assert np.array_equal(full[v0 : v0 + sc.HEIGHT, u0 : u0 + sc.WIDTH], masks[1][0])  # same render, larger canvas
    x, y, w, h = cut["bbox_obj"]
    assert x < 0 or y < 0 or x + w >= sc.WIDTH or y + h >= sc.HEIGHT  # reaches beyond the image
    assert cut["visib_fract"] == pytest.approx(cut["px_count_visib"] / cut["px_count_all"]) and cut["visib_fract"] < 1
    assert outside["px_count_all"] > 0 and outside["px_count_visib"] == 0 and outside["bbox_obj"] == [-1] * 4
