"""``evaluate_moving`` (uniformly moving points, the train's wheelsets) equals ``evaluate``."""

import numpy as np
import pytest

from track.irregularity import IrregularityModel, SmoothRail


@pytest.mark.parametrize("placement", ["omega", "wavelength"])
def test_moving_points_equal_direct_evaluation(placement):
    model = IrregularityModel(fields=("alignment", "cross_level", "vertical"), placement=placement,
                              bridge_length=96.0, transition_length=20.0)
    sample = model.sample(np.random.default_rng(7).random(model.n_dim))
    x0 = -60.0 - np.array([0.0, 2.5, 17.4, 19.9, 24.8])  # crosses every modulation segment
    dx, n = 0.0667, 3000  # 240 km/h at 1 ms over 200 m
    direct = sample.evaluate(x0[None, :] + dx * np.arange(n)[:, None])
    moving = sample.evaluate_moving(x0, dx, n)
    for d, m in zip(direct, moving):
        assert m.shape == (3, n, x0.size)
        scale = np.abs(d).max(axis=(1, 2), keepdims=True)
        assert np.all(scale > 0)
        np.testing.assert_allclose(m, d, rtol=0, atol=1e-11 * scale.max())


def test_smooth_rail_moving_is_zero():
    r, r1, r2 = SmoothRail().evaluate_moving(np.zeros(4), 0.1, 10)
    assert r.shape == (3, 10, 4) and not (r.any() or r1.any() or r2.any())
