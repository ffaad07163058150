"""Algorithm 1 end to end on a synthetic view of a box on a table, and its failure codes."""

import numpy as np
import pytest

from plausible.pipeline.catalogue import extraction as se
from plausible.pipeline.catalogue.config import CatalogueConfig
from plausible.pipeline.geometry import camera, mesh

INTR = camera.Intrinsics(500.0, 500.0, 99.5, 99.5, 200, 200)


def _box_scene():
    """Camera straight above a table 0.6 m away; a 6 x 6 x 6 cm box on it (its top at 0.54 m).

    Camera frame: z down toward the table; the table is z = 0.6, up (toward the camera) is -z."""
    v, u = np.mgrid[0:200, 0:200].astype(float)
    x, y = (u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy
    depth = np.full((200, 200), 0.6)
    top = (np.abs(x * 0.54) < 0.03) & (np.abs(y * 0.54) < 0.03)
    depth[top] = 0.54
    rng = np.random.default_rng(0)
    depth += rng.normal(0, 0.0005, depth.shape)
    return camera.organized_cloud(depth, INTR), np.array([0.0, 0.0, -1.0]), 0.6


def _outline(r_px=30, n=80):
    t = np.linspace(0, 2 * np.pi, n)
    return np.stack([99.5 + r_px * np.cos(t), 99.5 + r_px * np.sin(t)], axis=1)


def test_a_box_top_is_extracted_and_closed():
    cloud, n, d = _box_scene()
    t = np.linspace(-20, 20, 30)
    strokes = [("geometric", _outline()), ("geometric", np.stack([99.5 + t, 99.5 + 0.3 * t], 1))]
    ex = se.extract_object(strokes, cloud, INTR, n, d, CatalogueConfig(), np.random.default_rng(0))
    top = ex.points_cam[ex.points_source == se.SOURCE_OBSERVED]
    assert len(top) > 100 and np.allclose(np.median(top[:, 2]), 0.54, atol=0.002)
    assert np.all(np.abs(top[:, :2]) < 0.034)  # nothing of the table
    assert mesh.is_watertight(ex.mesh_faces) and ex.properties.volume_m3 > 0
    assert set(ex.timings_s) >= {"strokes", "selection", "reflection", "mls", "mesh", "total"}


@pytest.mark.parametrize(
    "strokes, code",
    [
        ([("symmetry", _outline())], "no_geometric_stroke"),
        ([("geometric", _outline()), ("geometric", np.array([[500.0, 10.0], [510.0, 12.0]]))], "strokes_off_image"),
        ([("geometric", np.array([[5.0, 5.0], [10.0, 5.0], [10.0, 10.0], [5.0, 10.0]]))], "no_depth_under_strokes"),
        ([("geometric", np.tile([[99.5, 99.5]], (10, 1)))], "degenerate_hull"),
    ],
)
def test_failures_have_codes(strokes, code):
    cloud, n, d = _box_scene()
    with pytest.raises(se.ExtractionError) as e:
        se.extract_object(strokes, cloud, INTR, n, d, CatalogueConfig(), np.random.default_rng(0))
    assert e.value.code == code and str(e.value)


def test_a_flat_cloud_or_a_3d_stroke_is_rejected_by_name():
    cloud, n, d = _box_scene()
    strokes = [("geometric", _outline())]
    with pytest.raises(ValueError, match=r"^cloud_cam: expected \(n, n, 3\) organised cloud, got shape \(40000, 3\)$"):
        se.extract_object(strokes, cloud.reshape(-1, 3), INTR, n, d, CatalogueConfig(), np.random.default_rng(0))
    bad = [("geometric", np.c_[_outline(), np.zeros(80)])]  # (u, v, depth) rows for (u, v)
    with pytest.raises(ValueError, match=r"^stroke 0 \(geometric\): expected \(n, 2\) pixel coordinates"):
        se.extract_object(bad, cloud, INTR, n, d, CatalogueConfig(), np.random.default_rng(0))
