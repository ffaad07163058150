import numpy as np

from plausible.pipeline.synth import depth_noise as dn

K = np.array([[570.0, 0.0, 79.5], [0.0, 570.0, 59.5], [0.0, 0.0, 1.0]])


def _step(near=0.8, far=1.2, shape=(120, 160), col=80):
    d = np.full(shape, far)
    d[:, :col] = near  # a near surface on the left half
    return d


def test_flying_pixels_lie_between_the_two_sides_of_an_edge():
    d = _step()
    out = dn.flying_pixels(d, np.random.default_rng(0), 1.0, 0.02)
    changed = out != d
    assert changed.any() and not changed[:, :78].any() and not changed[:, 82:].any()  # only at the edge
    assert np.all((out[changed] > 0.8) & (out[changed] < 1.2))


def test_the_emitter_shadow_is_as_wide_as_the_disparity_jump():
    d = _step()
    bf = 0.05 * 570.0
    shadow = dn.emitter_shadow(d, bf, 30)
    width = bf * (1 / 0.8 - 1 / 1.2)  # about 11.9 px, right of the near edge
    row = shadow[60]
    assert not row[:80].any()
    assert abs(int(row.sum()) - width) <= 1.0 and row[80 : 80 + int(width)].all()


def test_steep_surfaces_lose_their_readings_and_facing_ones_keep_them():
    h, w = 120, 160
    u = np.arange(w)[None].repeat(h, 0).astype(float)
    facing = np.full((h, w), 1.0)
    # a plane seen at grazing incidence: depth grows fast along u
    x = (u - K[0, 2]) / K[0, 0]
    slope = np.tan(np.radians(84.0))  # z = z0 + slope * X: normal about 84 deg from the axis
    steep = 1.0 / (1.0 - slope * x.clip(-0.05, 0.05))
    assert dn.incidence_deg(facing, *K[[0, 1, 0, 1], [0, 1, 2, 2]]).max() < 10.0
    assert np.median(dn.incidence_deg(steep, *K[[0, 1, 0, 1], [0, 1, 2, 2]])[10:-10, 60:100]) > 78.0
    cfg = dn.SensorNoise(holes_per_image=(0, 0))
    rng = np.random.default_rng(2)
    assert np.mean(dn.apply_sensor_noise(facing, K, rng, cfg) > 0) > 0.97
    assert np.mean(dn.apply_sensor_noise(steep, K, rng, cfg)[10:-10, 60:100] > 0) < 0.6


def test_axial_noise_grows_with_distance():
    cfg = dn.SensorNoise(holes_per_image=(0, 0))
    rng = np.random.default_rng(3)
    spread = []
    for z in (0.8, 1.5, 2.5):
        out = dn.apply_sensor_noise(np.full((120, 160), z), K, rng, cfg)
        spread.append(np.std(out[out > 0]))
    assert spread[0] < spread[1] < spread[2]
    assert spread[0] < 0.003 and spread[2] > 0.005
