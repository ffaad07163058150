import numpy as np

from plausible.pipeline.pose import resampling


def test_systematic_counts_are_floor_or_ceil():
    rng = np.random.default_rng(0)
    w = rng.random(37)
    w /= w.sum()
    for _ in range(20):
        idx = resampling.systematic_resample(w, rng)
        counts = np.bincount(idx, minlength=len(w))
        assert np.all(counts >= np.floor(len(w) * w) - 1e-9)
        assert np.all(counts <= np.ceil(len(w) * w) + 1e-9)
        assert np.all(np.diff(idx) >= 0)


def test_systematic_resample_n_out_and_degenerate_weight():
    rng = np.random.default_rng(1)
    w = np.zeros(10)
    w[7] = 1.0
    assert np.all(resampling.systematic_resample(w, rng, 4) == 7)


def test_normalized_weights_handles_scale_and_minus_inf():
    w = resampling.normalized_weights(np.array([-1e6, -1e6 - np.log(3), -np.inf]))
    assert np.allclose(w, [0.75, 0.25, 0.0])


def test_ess_bounds():
    assert np.isclose(resampling.effective_sample_size(np.full(8, 1 / 8)), 8)
    assert np.isclose(resampling.effective_sample_size(np.eye(8)[0]), 1)


def test_tempering_reaches_target_ess():
    ll = -np.linspace(0, 5000, 64)
    beta = resampling.tempering_exponent(ll, 0.5)
    assert 0 < beta < 1
    ess = resampling.effective_sample_size(resampling.normalized_weights(ll, beta))
    assert abs(ess - 32) < 0.5
    # already diverse: no tempering
    assert resampling.tempering_exponent(np.zeros(10), 0.5) == 1.0
