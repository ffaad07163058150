import numpy as np

from plausible.pipeline.geometry.transforms import make_transform, quat_to_matrix
from plausible.pipeline.synth import distractors as di

SHAPES = [di.Shape("box", (0.1, 0.06, 0.04)), di.Shape("cylinder", (0.03, 0.12)), di.Shape("sphere", (0.04,))]


def _random_pose(rng):
    q = rng.normal(size=4)
    return make_transform(quat_to_matrix(q / np.linalg.norm(q)), rng.uniform(-0.1, 0.1, 3))


def test_support_and_signed_distance_agree_with_the_surface_points():
    rng = np.random.default_rng(0)
    for shape in SHAPES:
        T = _random_pose(rng)
        pts = di.surface_points(shape, T, 0.003)
        assert np.abs(di.signed_distance(shape, T, pts)).max() < 1e-9  # on the surface
        for _ in range(10):
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            reach = (pts - T[:3, 3]) @ d
            assert reach.max() <= di.support(shape, T[:3, :3], d) + 1e-9
            assert reach.max() > di.support(shape, T[:3, :3], d) - 0.004  # sampled densely enough
        assert di.signed_distance(shape, T, T[None, :3, 3])[0] < 0  # the centre is inside


def test_placed_beside_touches_or_keeps_apart_and_never_intersects():
    rng = np.random.default_rng(1)
    box = di.Shape("box", (0.12, 0.08, 0.06))
    scene = [(box, make_transform(quat_to_matrix(np.array([0.92, 0, 0, 0.38])), np.array([0.0, 0.0, 0.03])))]
    for touching in (True, False):
        for shape in SHAPES:
            T = di.place_beside(rng, shape, scene, touching)
            assert T is not None
            gap = di.min_distance(shape, T, scene)
            assert gap > 0
            if touching:
                assert gap < 0.0025  # slid in to 1 mm (surface points 4 mm apart)
            else:
                assert gap >= 0.01
            assert np.isclose(T[2, 3], shape.rest_height_m() + 0.001)
