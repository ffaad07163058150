"""Where the annotated view says an object is not (pipeline/catalogue/outline.py), on a synthetic view.

The camera looks straight down at a table 1 m away; a disc-topped object 10 cm high (radius 6 cm) stands
under the image centre, and a second object, as high, 4 cm beyond its edge.
"""

import numpy as np

from plausible.pipeline.catalogue import outline
from plausible.pipeline.geometry import camera

W = H = 200
INTR = camera.Intrinsics.from_K(np.array([[400.0, 0, 99.5], [0, 400.0, 99.5], [0, 0, 1]]), W, H)
SUPPORT = (np.array([0.0, 0.0, -1.0]), 1.0)  # n . x + d = height above the table, n toward the camera


def _scene():
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    x, y = (uu - 99.5) / 400.0, (vv - 99.5) / 400.0  # ray directions at z = 1
    depth = np.full((H, W), 1.0)
    obj = np.hypot(x * 0.9, y * 0.9) < 0.06
    depth[obj] = 0.9
    other = (x * 0.9 > 0.10) & (x * 0.9 < 0.16) & (np.abs(y * 0.9) < 0.05)
    depth[other] = 0.9
    cloud = camera.organized_cloud(depth, INTR)
    heights = cloud @ SUPPORT[0] + SUPPORT[1]
    return depth, cloud, heights, obj, other


def _silhouette(segment_px, grow_px=15, margin_px=2):
    depth, cloud, heights, _, _ = _scene()
    seg = cloud[segment_px]
    return outline.silhouette(seg, cloud, SUPPORT, INTR, grow_px, 0.01, 0.006, margin_px, np.inf)


def test_the_silhouette_grows_over_the_object_but_not_onto_the_table_or_a_neighbour():
    depth, cloud, heights, obj, other = _scene()
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    inner = obj & (np.hypot(uu - 99.5, vv - 99.5) < 18)  # an outline drawn well inside the rim
    sil = _silhouette(inner, margin_px=0)
    assert sil.mask[obj].mean() > 0.99  # the rim is found again
    assert not sil.mask[~obj].any()  # neither the table nor the other object
    assert not (sil.grown & ~obj).any() and not (sil.grown & inner).any()
    assert sil.grown.sum() > 0.5 * (obj & ~inner).sum()


def test_a_point_outside_the_silhouette_is_outside_unless_something_nearer_hides_it():
    depth, cloud, heights, obj, other = _scene()
    sil = _silhouette(obj)
    inside_top = camera.backproject(np.array([[99.5, 99.5]]), np.array([0.95]), INTR)  # inside the object
    over_table = camera.backproject(np.array([[10.0, 99.5]]), np.array([0.95]), INTR)  # over the bare table
    behind_other = camera.backproject(np.array([[170.0, 99.5]]), np.array([0.95]), INTR)  # under the neighbour
    below = camera.backproject(np.array([[99.5, 99.5]]), np.array([1.02]), INTR)  # under the table
    pts = np.concatenate([inside_top, over_table, behind_other, below])
    out = outline.outside_view(pts, sil, depth, INTR, SUPPORT, hidden_margin_m=0.01, below_m=0.004)
    assert out.tolist() == [False, True, False, True]


def test_points_off_the_image_or_behind_the_camera_are_outside():
    depth, cloud, heights, obj, other = _scene()
    sil = _silhouette(obj)
    pts = np.array([[0.5, 0.0, 0.95], [0.0, 0.0, -0.2]])  # far off to the side; behind the camera
    assert outline.outside_view(pts, sil, depth, INTR, SUPPORT, 0.01, 0.004).all()


def test_an_empty_segment_gives_an_empty_silhouette():
    depth, cloud, heights, _, _ = _scene()
    sil = outline.silhouette(np.zeros((0, 3)), cloud, SUPPORT, INTR, 5, 0.01, 0.006, 2, np.inf)
    assert not sil.mask.any() and not sil.grown.any()


def test_inside_a_drawn_outline_the_silhouette_grows_past_its_limit_but_no_further():
    depth, cloud, heights, obj, other = _scene()
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    core = obj & (np.hypot(uu - 99.5, vv - 99.5) < 8)  # a strokes' hull that caught only the middle
    seg = cloud[core]
    drawn = np.hypot(uu - 99.5, vv - 99.5) < 40  # a loose outline around the whole object
    args = (cloud, SUPPORT, INTR, 3, 0.01, 0.006, 0, np.inf)  # no flying pixels in this depth
    assert outline.silhouette(seg, *args).mask[obj].mean() < 0.5  # 3 px of growth alone
    sil = outline.silhouette(seg, *args, drawn=drawn)
    assert sil.mask[obj].mean() > 0.99 and not sil.mask[~obj].any()


def test_drawn_outlines_are_closed_loops_one_stroke_or_two_in_a_row():
    from plausible.pipeline.catalogue.selection import drawn_outlines

    t = np.linspace(0, 2.1 * np.pi, 200)
    circle = np.c_[100 + 40 * np.cos(t), 100 + 40 * np.sin(t)]
    first, second = circle[:70], circle[80:]  # the pen lifted once
    s = np.linspace(0, 1, 60)
    scribble = np.c_[np.r_[s, s[::-1]] * 50 + 80, np.r_[s, s[::-1]] * 5 + 100]  # there and back
    assert len(drawn_outlines([circle, scribble])) == 1
    (pair,) = drawn_outlines([first, second, scribble])
    assert len(pair) == len(first) + len(second)
    assert drawn_outlines([scribble]) == drawn_outlines([first]) == []
