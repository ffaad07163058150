"""The stroke-annotated dataset generator: a complete BOP dataset, reproducible, annotator rules kept."""

import numpy as np
import pytest

from plausible.datasets import bop_io, strokes_io
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.generate.strokes import StrokeGeneratorConfig, generate, main
from plausible.pipeline import support_plane
from plausible.pipeline.geometry import mesh as pipeline_mesh
from plausible.pipeline.types import ImageKey

CFG = StrokeGeneratorConfig(
    annotations=3,
    kinds=("box", "sphere", "teddy"),
    objects_per_scene=(1, 2),
    width=320,
    height=240,
    min_pixels=150,
    seed=5,
)


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return generate(tmp_path_factory.mktemp("gen") / "ds", CFG, progress=False)


def test_a_complete_bop_dataset_is_written(ds):
    info = bop_io.load_models_info(ds / "models" / "models_info.json")
    phys = bop_io.load_models_physics(ds / "models" / "models_physics.json")
    assert sorted(phys[i]["name"] for i in info) == sorted(CFG.kinds)
    for obj_id in info:
        mesh = bop_io.load_mesh(bop_io.model_path(ds, obj_id))
        assert mesh.is_watertight and pipeline_mesh.is_watertight(np.asarray(mesh.faces))
        assert np.allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-6)  # origin at the bbox centre
        assert 1000 * mesh.extents.max() <= info[obj_id]["diameter"] <= 1000 * np.linalg.norm(mesh.extents) + 1e-6
    files = strokes_io.list_stroke_files(ds)
    assert sum(len(strokes_io.load_strokes(f).annotations) for f in files) == CFG.annotations
    d = StrokeDataset(ds)
    for f in files:
        sf = strokes_io.load_strokes(f, strict=True)
        im = d.load_stroke_image(ImageKey(sf.scene_id, sf.im_id))
        assert im.rgb.shape == (240, 320, 3) and not im.plane_estimated
        gt = bop_io.load_scene_gt(d.scene_dir(sf.scene_id) / "scene_gt.json")[sf.im_id]
        for a in sf.annotations:
            assert 1 <= len(a.strokes) <= 6 and a.n_geometric >= 1
            assert a.obj_id in [g.obj_id for g in gt]
            if phys[a.obj_id]["name"] == "box":
                pass  # symmetric: it may get symmetry strokes
            for s in a.strokes:
                assert np.all((s.points_uv >= -10) & (s.points_uv <= [330, 250]))
        # Objects rest on the table (world z = 0) in the ground truth.
        n, dd = im.support_plane_cam
        for g in gt:
            mesh = bop_io.load_mesh(bop_io.model_path(ds, g.obj_id))
            z = (np.asarray(mesh.vertices) @ g.R_m2c.T + g.t_m2c_m) @ n + dd
            assert abs(z.min()) < 0.002


def test_generation_is_reproducible(ds, tmp_path):
    again = generate(tmp_path / "again", CFG, progress=False)
    for f in strokes_io.list_stroke_files(ds):
        g = again / f.relative_to(ds)
        assert g.read_text() == f.read_text()


def test_the_command_line_rejects_unknown_kinds(capsys):
    with pytest.raises(SystemExit):
        main(["--out", "/tmp/never", "--kinds", "box,unicorn"])
    assert "unicorn" in capsys.readouterr().err


def test_without_a_world_pose_the_support_plane_comes_from_the_depth(ds, tmp_path):
    import shutil

    from plausible.pipeline.types import ImageKey

    copy = tmp_path / "no_w2c"
    shutil.copytree(ds, copy)
    f = strokes_io.list_stroke_files(copy)[0]
    sf = strokes_io.load_strokes(f)
    cam_path = copy / "test" / f"{sf.scene_id:06d}" / "scene_camera.json"
    cams = bop_io.load_scene_camera(cam_path)
    truth = StrokeDataset(ds).load_stroke_image(ImageKey(sf.scene_id, sf.im_id)).support_plane_cam
    bop_io.save_scene_camera(cam_path, {k: bop_io.CameraRecord(c.K, c.depth_scale) for k, c in cams.items()})
    im = support_plane.resolve_world_frame(
        StrokeDataset(copy).load_stroke_image(ImageKey(sf.scene_id, sf.im_id)), np.random.default_rng(0)
    )
    n, d = im.support_plane_cam
    assert im.plane_estimated
    assert np.degrees(np.arccos(np.clip(n @ truth[0], -1, 1))) < 2.0 and abs(d - truth[1]) < 0.01


def test_the_close_profile_rejects_the_realistic_shape_families(capsys):
    with pytest.raises(SystemExit):
        main(["--out", "/tmp/never", "--profile", "close", "--kinds", "box,hex_prism"])
    assert "hex_prism" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["capsule", "can", "bottle", "blob", "bowl", "cup"])
def test_the_anyview_families_are_closed_solids_of_household_size(kind):
    from plausible.jobs.generate import shapes

    for seed in range(3):
        mesh, sym = shapes.random_shape(kind, np.random.default_rng(seed))
        assert mesh.is_watertight and mesh.volume > 0
        assert 0.03 < float(np.linalg.norm(mesh.extents)) < 0.45
        if kind in shapes.REVOLUTION_KINDS:  # about model z: a quarter turn maps the mesh onto itself
            v = np.asarray(mesh.vertices)
            turned = v @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]).T
            from scipy.spatial import cKDTree

            assert np.max(cKDTree(v).query(turned)[0]) < 0.1 * np.linalg.norm(mesh.extents)
            assert len(sym.axes) == 1
    a, b = (shapes.random_shape("blob", np.random.default_rng(s))[0] for s in (0, 1))
    assert not np.allclose(a.extents, b.extents)  # each blob its own shape


@pytest.mark.parametrize("kind", ["bowl", "cup"])
def test_bowls_and_cups_are_open_thin_walled_vessels(kind):
    from plausible.jobs.generate import shapes

    for seed in range(3):
        mesh, _ = shapes.random_shape(kind, np.random.default_rng(seed))
        assert mesh.is_watertight and mesh.volume < 0.45 * mesh.convex_hull.volume  # walls, no filling
        v = np.asarray(mesh.vertices)
        lo, hi = mesh.bounds[:, 2]
        axis = np.hypot(v[:, 0], v[:, 1]) < 0.3 * mesh.extents[0] / 2
        assert v[axis, 2].max() < lo + 0.015 < hi - 0.01  # near the axis only the bottom: the top is open


def test_the_careless_profile_draws_loosely_and_lays_most_objects_down():
    from plausible.jobs.generate.strokes import PROFILES
    from plausible.pipeline.synth import annotator

    p = PROFILES["careless"]
    assert p.annotator == annotator.SLOPPY and p.upright < 0.5
    assert {"bowl", "cup", "mug", "hex_prism", "tri_prism", "cylinder", "blob"} <= set(p.kinds)
    assert PROFILES["careless_multi"].views_per_scene == (4, 4)
    assert PROFILES["realistic"].annotator == annotator.AnnotatorConfig()  # the other profiles unchanged


def test_anyview_multi_draws_every_camera_on_its_own():
    from plausible.jobs.generate.strokes import PROFILES

    p = PROFILES["anyview_multi"]
    assert p.view_azimuths == "random" and p.views_per_scene == (4, 4)
    assert p.camera_distance_m == (0.7, 1.3) and p.camera_elevation_deg == (35.0, 70.0)
    assert {"capsule", "can", "bottle", "blob"} <= set(p.kinds)
