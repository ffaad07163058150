import numpy as np

from plausible.pipeline.pose import likelihood


def test_identical_depth_scores_zero_and_ignores_invalid():
    obs = np.full((4, 5), 1.0)
    obs[0, 0] = 0.0
    ren = obs.copy()
    ren[0, 0] = 3.0  # no observed reading there: ignored
    assert likelihood.depth_ssd(ren, obs, 0.05) == 0.0


def test_ssd_clips_and_penalises_missing_render():
    obs = np.full((2, 2), 1.0)
    ren = np.array([[1.01, 2.0], [0.0, 1.0]])
    ssd = likelihood.depth_ssd(ren, obs, 0.05)
    assert np.isclose(ssd, 0.01**2 + 0.05**2 + 0.05**2)


def test_log_likelihood_orders_hypotheses_and_batches():
    obs = np.full((8, 8), 1.0)
    near = obs + 0.002
    far = obs + 0.02
    ll = likelihood.log_likelihood(np.stack([near, far]), obs, sigma_m=0.01, clip_m=0.05)
    assert ll.shape == (2,) and ll[0] > ll[1]
    assert np.isclose(ll[0], -64 * 0.002**2 / (2 * 0.01**2))


def test_out_of_view_penalty_charges_only_objects_outside_the_window():
    from plausible.pipeline.geometry.camera import Intrinsics

    intr = Intrinsics(100.0, 100.0, 50.0, 50.0, 100, 100)
    inside = likelihood.out_of_view_log_penalty(np.array([[0.0, 0.0, 1.0]]), np.array([0.05]), intr, 0.01, 0.05)
    assert inside == 0.0
    half = likelihood.out_of_view_log_penalty(np.array([[0.5, 0.0, 1.0]]), np.array([0.05]), intr, 0.01, 0.05)
    out = likelihood.out_of_view_log_penalty(np.array([[2.0, 0.0, 1.0]]), np.array([0.05]), intr, 0.01, 0.05)
    assert out < half < 0.0
    assert np.isclose(out, -(10 * 10) * 0.05**2 / (2 * 0.01**2))


def test_robust_pixel_model_saturates_occluders_early_and_free_space_late():
    from plausible.pipeline.pose.likelihood import ObservedDepth, robust_differences

    observed = np.array([1.0, 1.0, 1.0, 1.0], np.float32)
    rendered = np.array([1.0, 1.2, 0.8, 0.0], np.float32)  # agree, occluder, free space, nothing rendered
    d = robust_differences(rendered, observed, 0.05, 0.02)
    assert np.allclose(d, [0.0, 0.02, 0.05, 0.02])
    obs = ObservedDepth.of(observed.reshape(2, 2))
    ssd = obs.log_likelihood(rendered.reshape(2, 2), 0.01, 0.05)
    same = obs.log_likelihood(rendered.reshape(2, 2), 0.01, 0.05, occluder_clip_m=0.05)
    robust = obs.log_likelihood(rendered.reshape(2, 2), 0.01, 0.05, occluder_clip_m=0.02)
    assert same == ssd and robust > ssd
