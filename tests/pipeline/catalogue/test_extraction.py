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


def _state_with_completions():
    """A state after the symmetry stages, on the box scene: the box top selected, one plane's reflections
    under the top (hidden by it), another's over the bare table beside the box."""
    from types import SimpleNamespace

    from plausible.pipeline.catalogue import outline

    cloud, n, d = _box_scene()
    cfg = CatalogueConfig()
    st = se._State([], cloud, INTR, n, d, cfg, np.random.default_rng(0))
    st.plane = (n, d)
    top = cloud[np.abs(cloud[..., 2] - 0.54) < 0.01]
    st.view_segment = st.segment = top
    st.silhouette = outline.silhouette(top, cloud, (n, d), INTR, 5, 0.01, 0.006, 2, np.inf)
    under = top + [0.0, 0.0, 0.05]  # the box's bottom, behind its top
    beside = top + [0.08, 0.0, 0.0]  # 2 cm beyond the box's side, over the table
    stray = np.array([[0.0, 0.0, 0.62]])  # one point of the first plane's below the table
    st.completed = np.concatenate([top, under, stray, beside])
    st.source = np.repeat([0, 1, 1, 2], [len(top), len(under), 1, len(beside)])
    first, second = SimpleNamespace(), SimpleNamespace()
    st.fitted = [(3, first), (4, second)]
    st.accepted = [first, second]
    return st, first, second, len(top), len(under)


def test_a_completion_outside_the_outline_is_refused_and_a_stray_point_trimmed():
    st, first, second, n_top, n_under = _state_with_completions()
    se._trim_to_outline(st)
    assert st.accepted == [first]  # the plane whose mirror image lies over the bare table is refused
    assert (st.source == 0).sum() == n_top and (st.source == 1).sum() == n_under  # the stray point is trimmed
    assert not (st.source == 2).any() and len(st.reflected) == n_under
    assert any("stroke 4 (symmetry): plane refused" in w for w in st.warnings)
    assert any("stroke 3 (symmetry): plane: 1 points" in w and "trimmed" in w for w in st.warnings)


def test_with_the_outline_off_nothing_is_refused():
    import dataclasses

    st, first, second, _, _ = _state_with_completions()
    st.cfg = dataclasses.replace(st.cfg, outline=dataclasses.replace(st.cfg.outline, enabled=False))
    st.silhouette = None  # what _find_silhouette leaves with outline.enabled off
    n = len(st.completed)
    se._trim_to_outline(st)
    assert st.accepted == [first, second] and len(st.completed) == n


def test_a_box_top_extraction_finds_its_silhouette_and_stays_inside_it():
    cloud, n, d = _box_scene()
    t = np.linspace(-20, 20, 30)
    strokes = [("geometric", _outline()), ("geometric", np.stack([99.5 + t, 99.5 + 0.3 * t], 1))]
    ex = se.extract_object(strokes, cloud, INTR, n, d, CatalogueConfig(), np.random.default_rng(0))
    uv = camera.project(ex.mesh_vertices, INTR)
    box_px = 0.03 / 0.54 * 500  # the top's half-width in the image
    assert np.all(np.abs(uv - 99.5) < box_px + 6)  # within the silhouette and its margins
    assert ex.mesh_vertices[:, 2].max() < 0.6 + 0.004  # nothing below the table


def test_a_loose_outline_and_a_straight_scribble_still_select_the_whole_box_top():
    cloud, n, d = _box_scene()
    t = np.linspace(-10, 10, 20)
    strokes = [("geometric", _outline(r_px=60)), ("geometric", np.stack([99.5 + t, 99.5 + 0 * t], 1))]
    ex = se.extract_object(strokes, cloud, INTR, n, d, CatalogueConfig(), np.random.default_rng(0))
    assert any("grows from the strokes" in w for w in ex.warnings)  # the outline lay on the table: a flat hull
    top = ex.segment_cam
    assert np.ptp(top[:, 0]) > 0.05 and np.ptp(top[:, 1]) > 0.05  # the whole 6 cm top, not the scribble's strip
    assert np.all(np.abs(top[:, :2]) < 0.034)  # and nothing of the table
    paper = CatalogueConfig.from_dict({"outline": {"enabled": False}})
    with pytest.raises(se.ExtractionError) as e:
        se.extract_object(strokes, cloud, INTR, n, d, paper, np.random.default_rng(0))
    assert e.value.code == "degenerate_hull"


def test_a_lying_body_of_revolution_that_would_pierce_the_table_says_how_far():
    from plausible.pipeline.catalogue.revolution import RevolutionFit

    cloud, n, d = _box_scene()  # the table: z = 0.6 m, up = -z
    st = se._State([], cloud, INTR, n, d, CatalogueConfig(), np.random.default_rng(0))
    st.plane = (n, d)
    x = np.array([1.0, 0.0, 0.0])
    heights = np.linspace(-0.03, 0.03, 16)

    def lying(axis_height_m, radius_m):
        origin = np.array([0.0, 0.0, 0.6 - axis_height_m])
        fit = RevolutionFit(x, origin, heights, np.full(16, radius_m), 0.001, 0.95, 2.0, True)
        return se._revolved_points(st, fit)

    _, ring, below = lying(0.03, 0.03)  # resting on the table
    assert below < 0.002 and len(ring) > 100
    _, ring, below = lying(0.03, 0.08)  # a radius the height of its axis cannot hold
    assert below == pytest.approx(0.05, abs=0.003)
    assert np.all(ring @ n + d > 0)  # what lies below the table is never kept
