"""The realistic, multi-view stroke generator and the catalogue on it: shape families at 5-40 cm seen
from 0.7-1.5 m, several posed views per scene with strokes on the first, the views fused by the worker
(real pyrender, open3d, Parquet), the evaluation's tables by distance band and shape family."""

import dataclasses

import numpy as np
import pytest

from plausible.datasets import bop_io, catalogue_io, strokes_io
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.catalogue.job import collect_items
from plausible.jobs.catalogue.worker import CatalogueWorker
from plausible.jobs.evaluate import catalogue as eval_catalogue
from plausible.jobs.generate.strokes import PROFILES, generate
from plausible.pipeline.catalogue.config import CatalogueConfig, FusionConfig
from plausible.schemas import catalogue as S

CFG = dataclasses.replace(
    PROFILES["multiview"],
    annotations=2,
    kinds=("hex_prism", "shape_sorter", "box"),
    objects_per_scene=(1, 1),
    views_per_scene=(3, 3),
    camera_distance_m=(0.7, 0.9),
    width=320,
    height=240,
    min_pixels=80,
    seed=4,
)


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return generate(tmp_path_factory.mktemp("mv") / "ds", CFG, progress=False)


@pytest.fixture(scope="module")
def rows(ds, tmp_path_factory):
    """The annotations' catalogue rows with 1 view, with up to 4 (3 are there) and with the default (0: all)."""
    items, _ = collect_items(StrokeDataset(str(ds), "test"))
    out = {}
    for views in (1, 4, 0):
        cfg = dataclasses.replace(CatalogueConfig(), fusion=FusionConfig(views=views)) if views else CatalogueConfig()
        o = tmp_path_factory.mktemp(f"out{views}")
        w = CatalogueWorker(str(ds), "test", str(o), cfg.to_dict(), 0, keep_for_recording=False)
        out[views] = (o, [w.process(it) for it in items])
        catalogue_io.save_catalogue(catalogue_io.catalogue_path(o), out[views][1])
    return out


def test_scenes_have_posed_views_around_the_table_and_strokes_on_the_first(ds):
    d = StrokeDataset(ds)
    files = strokes_io.list_stroke_files(ds)
    assert sum(len(strokes_io.load_strokes(f).annotations) for f in files) == CFG.annotations
    for f in files:
        sf = strokes_io.load_strokes(f, strict=True)
        assert sf.im_id == 0 and d.posed_views(sf.scene_id) == [0, 1, 2]
        cams = bop_io.load_scene_camera(d.scene_dir(sf.scene_id) / "scene_camera.json")
        gt = bop_io.load_scene_gt(d.scene_dir(sf.scene_id) / "scene_gt.json")
        eyes, centres = [], []
        for im_id, c in cams.items():
            R, t = c.T_cam_world[:3, :3], c.T_cam_world[:3, 3]
            t_obj = gt[im_id][0].t_m2c_m
            assert 0.55 < np.linalg.norm(t_obj) < 1.1  # the camera 0.7-0.9 m from the scene
            eyes.append(-R.T @ t)
            centres.append(R.T @ (t_obj - t))  # the object in the world frame
        az = sorted(np.arctan2(*(e - centres[0])[1::-1]) for e in eyes)
        gaps = np.diff(az + [az[0] + 2 * np.pi])
        assert gaps.min() > np.deg2rad(60)  # spread around the table, not bunched


def test_random_sized_shape_families_are_closed_and_the_sorter_is_concave(ds):
    info = bop_io.load_models_info(ds / "models" / "models_info.json")
    for obj_id, kind in StrokeDataset(ds).models_physics.items():
        mesh = bop_io.load_mesh(bop_io.model_path(ds, obj_id))
        assert mesh.is_watertight and 50 <= info[obj_id]["diameter"] <= 600
        if kind["name"] == "shape_sorter":  # three holes in its top
            assert abs(mesh.volume) < 0.95 * np.prod(mesh.extents)


def test_fused_views_complete_the_object_and_the_row_says_how_many(rows):
    (_, one), (_, four) = rows[1], rows[4]
    assert [r[S.STATUS] for r in one + four] == ["ok"] * (2 * CFG.annotations)
    assert [r[S.VIEWS] for r in one] == [1] * CFG.annotations
    assert [r[S.VIEWS] for r in four] == [3] * CFG.annotations  # all the scene has
    for r1, r4 in zip(one, four):  # the observed points of the fused views reach round the back
        o1, o4 = (catalogue_io.load_points(rows[v][0] / "catalogue" / r[S.POINTS_PATH]) for v, r in ((1, r1), (4, r4)))
        depth = [
            c.points_m[c.source == 0] @ (c.points_m.mean(axis=0) / np.linalg.norm(c.points_m.mean(axis=0)))
            for c in (o1, o4)
        ]
        assert np.ptp(depth[1]) > np.ptp(depth[0]) + 0.01


def test_the_job_fuses_every_posed_view_by_default_and_says_how_many_points_they_added(rows):
    (_, one), (_, four), (_, default) = rows[1], rows[4], rows[0]
    assert CatalogueConfig().fusion.views == 0
    assert [r[S.VIEWS] for r in default] == [3] * CFG.annotations
    assert all(r[S.FUSED_POINTS] > 0 for r in default) and all(r[S.FUSED_POINTS] == 0 for r in one)
    assert [r[S.FUSED_POINTS] for r in default] == [r[S.FUSED_POINTS] for r in four]  # the same three views


def test_the_evaluation_has_tables_by_distance_band_and_family(ds, rows):
    ev1 = eval_catalogue.run(str(ds), str(rows[1][0]), n_samples=5000)
    ev4 = eval_catalogue.run(str(ds), str(rows[4][0]), n_samples=5000)
    assert (
        set(ev4["per_band"]) <= set(eval_catalogue.BAND_NAMES)
        and sum(a["annotations"] for a in ev4["per_band"].values()) == CFG.annotations
    )
    assert set(ev4["per_family"]) <= {"prism", "concave", "box"}
    assert ev4["all"]["recall_mean"] > ev1["all"]["recall_mean"]  # the other views saw the back
    assert "By distance band" in eval_catalogue.markdown(ev4)
    assert eval_catalogue.distance_band(0.65) == "< 0.7 m" and eval_catalogue.distance_band(1.2) == "1.0-1.5 m"
