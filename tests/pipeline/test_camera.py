import numpy as np

from plausible.pipeline.geometry import camera


def test_project_backproject_roundtrip():
    intr = camera.Intrinsics(500.0, 510.0, 319.5, 239.5, 640, 480)
    rng = np.random.default_rng(0)
    p = np.c_[rng.uniform(-0.3, 0.3, (50, 2)), rng.uniform(0.5, 2, 50)]
    uv = camera.project(p, intr)
    assert np.allclose(camera.backproject(uv, p[:, 2], intr), p)


def test_organized_cloud_marks_missing_as_nan():
    intr = camera.Intrinsics(100.0, 100.0, 1.0, 1.0, 3, 3)
    d = np.ones((3, 3))
    d[2, 2] = 0
    cloud = camera.organized_cloud(d, intr)
    assert np.isnan(cloud[2, 2]).all() and np.allclose(cloud[1, 1], [0, 0, 1])
    assert len(camera.valid_points(d, intr)) == 8


def test_downsampled_intrinsics_match_block_centres():
    intr = camera.Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    for f in (2, 3, 4):
        small = intr.downsampled(f)
        p = np.array([[0.1, -0.05, 1.0]])
        u_full = camera.project(p, intr)[0]
        u_small = camera.project(p, small)[0]
        # the block containing the point's pixel, whose centre maps back consistently
        assert np.allclose(u_small * f + (f - 1) / 2, u_full)


def test_downsample_depth_block_median_ignores_holes():
    d = np.array([[1.0, 0.0, 2.0, 2.0], [3.0, 0.0, 2.0, 0.0]])
    out = camera.downsample_depth(d, 2)
    assert out.shape == (1, 2) and np.allclose(out, [[2.0, 2.0]])


def test_crop_and_roi():
    intr = camera.Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    c = intr.cropped(100, 50, 200, 100)
    p = np.array([[0.1, 0.05, 1.0]])
    assert np.allclose(camera.project(p, c) + [100, 50], camera.project(p, intr))
    assert camera.region_of_interest(np.array([[10.0, 20.0], [630.0, 30.0]]), 640, 480, 20) == (0, 0, 640, 51)
