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


def _two_segments():
    """A 10 x 10 image at 1 m: segment 0 (left half, 50 px), segment 1 (right half), one
    unsegmented row on top."""
    obs = np.full((10, 10), 1.0, np.float32)
    seg = np.zeros((10, 10), np.int32)
    seg[:, 5:] = 1
    seg[0] = -1
    return obs, seg


PARTIAL = likelihood.PartialCover(clip_m=0.05, share=0.5, covered_tol_m=0.05)


def test_segment_accounting_charges_a_segment_covered_in_part_not_one_left_alone():
    obs, seg = _two_segments()
    od = likelihood.ObservedDepth.of(obs, seg)
    assert list(od.segment_px) == [45, 45]
    whole = np.where(seg == 0, 1.0, 0.0).astype(np.float32)  # covers segment 0, leaves segment 1 alone
    half = np.where((seg == 0) & (np.arange(10)[:, None] >= 5), 1.0, 0.0).astype(np.float32)
    half_other = half.copy()
    half_other[0, :5] = 1.0  # covers unsegmented pixels too: they never count for a segment
    score = {
        name: od.log_likelihood(r, 0.01, 0.05, 1.0, 0.02, PARTIAL)
        for name, r in (("whole", whole), ("half", half), ("half_other", half_other))
    }
    plain = {name: od.log_likelihood(r, 0.01, 0.05, 1.0, 0.02) for name, r in (("whole", whole), ("half", half))}
    assert np.isclose(score["whole"], plain["whole"])  # a whole segment and an untouched one: as the pixel model
    # half of segment 0 covered (25 of 45 pixels: share 0.56 >= 0.5): its 20 uncovered pixels cost 5 cm each
    extra = 20 * (0.05**2 - 0.02**2) / (2 * 0.01**2)
    assert np.isclose(score["half"], plain["half"] - extra)
    assert score["whole"] > score["half"]


def test_segment_penalty_grows_with_the_covered_share_below_partial_share():
    obs, seg = _two_segments()
    od = likelihood.ObservedDepth.of(obs, seg)
    rows = np.arange(10)[:, None]
    penalties = []
    for first in (9, 8, 7, 6):  # cover 5, 10, 15, 20 pixels of segment 0
        r = np.where((seg == 0) & (rows >= first), 1.0, 0.0).astype(np.float32)
        penalties.append(
            likelihood.segment_penalty(r.ravel()[od.index], od.values_m, od.segments, od.segment_px, 0.02, PARTIAL)
        )
    assert np.all(np.diff(penalties) > 0)
    r = np.where(seg == 0, 1.06, 0.0).astype(np.float32)  # rendered 6 cm behind (hidden): not covered
    assert (
        likelihood.segment_penalty(r.ravel()[od.index], od.values_m, od.segments, od.segment_px, 0.02, PARTIAL) == 0.0
    )


def test_observed_depth_without_segments_or_with_a_wrong_shape():
    obs, seg = _two_segments()
    assert likelihood.ObservedDepth.of(obs, np.full_like(seg, -1)).segments is None
    import pytest

    with pytest.raises(ValueError, match="segments: expected shape"):
        likelihood.ObservedDepth.of(obs, seg[:5])


def test_the_tables_own_render_covers_no_segment():
    obs, seg = _two_segments()
    table = np.full(obs.shape, 1.03, np.float32)  # the table alone, drawn 3 cm behind the readings
    od = likelihood.ObservedDepth.of(obs, seg).with_background(table)
    half = np.where((seg == 0) & (np.arange(10)[:, None] >= 5), 1.0, table).astype(np.float32)
    r = half.ravel()[od.index]
    with_table = likelihood.segment_penalty(r, od.values_m, od.segments, od.segment_px, 0.02, PARTIAL, od.background_m)
    every_pixel = likelihood.segment_penalty(r, od.values_m, od.segments, od.segment_px, 0.02, PARTIAL)
    # the object covers 25 of segment 0's 45 pixels: its 20 others are charged; segment 1, where only
    # the table is drawn, is not covered (without the background it would count as wholly covered)
    assert np.isclose(with_table, 20 * (0.05**2 - 0.02**2))
    assert every_pixel == 0.0
