"""The control variate for a distribution function against nonlinear toys with a closed form.

The toys mimic a Hertz study's maximum against its linearised companion: ``X ~ N(0, 1)`` (the
linear output, whose distribution a large sample gives), and ``Y = min(X, c) + σ ε`` with
``ε ~ N(0, 1)`` independent (a clipped, noisy nonlinear output: the cap of ``ΔP/P`` at 1 when a
wheel lifts, the contact's own dynamics as noise). Its distribution function is, exactly,

    F(y) = ∫_{e > (y − c)/σ} Φ(y − σe) φ(e) de + Φ((y − c)/σ),

evaluated by adaptive quadrature (``scipy.integrate.quad``, absolute error below 1e-10) and
inverted by ``brentq``: the reference quantiles carry no sampling error. Two toys: ``c = 2.5,
σ = 0.1`` (the control informative up to the 99 % quantile, as for the deck and car-body
accelerations) and ``c = 1.5, σ = 0.3`` (the 99 % quantile set by the cap, which the control
does not have).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, optimize, stats

from pdem.control_variate import control_variate_cdf, control_variate_extreme

LEVELS = (0.5, 0.9, 0.99)


def exact_quantiles(c: float, sigma: float, levels=LEVELS) -> np.ndarray:
    def cdf(y):
        lower = (y - c) / sigma
        part, _ = integrate.quad(lambda e: stats.norm.cdf(y - sigma * e) * stats.norm.pdf(e),
                                 lower, np.inf, epsabs=1e-12)
        return part + stats.norm.cdf(lower)
    return np.array([optimize.brentq(lambda y: cdf(y) - p, -10.0, 10.0, xtol=1e-12)
                     for p in levels])


def toy(n: int, c: float, sigma: float, rng):
    x = rng.standard_normal(n)
    return np.minimum(x, c) + sigma * rng.standard_normal(n), x


def replicate(c, sigma, n_rep=30, n=400, seed=1, **options):
    """RMS and mean error of the control variate and of Monte Carlo on the same pairs."""
    truth = exact_quantiles(c, sigma)
    rng = np.random.default_rng(seed)
    err_cv, err_mc = [], []
    for _ in range(n_rep):
        y, x = toy(n, c, sigma, rng)
        r = control_variate_extreme(y, x, rng.standard_normal(20_000), levels=LEVELS,
                                    n_boot=0, n_grid=400, **options)
        err_cv.append(r.quantiles - truth)
        err_mc.append(np.quantile(y, LEVELS) - truth)
    rms = lambda e: np.sqrt(np.mean(np.square(e), axis=0))  # noqa: E731
    return rms(err_cv), rms(err_mc), np.mean(err_cv, axis=0)


def test_exact_quantiles_of_the_toy_against_a_dense_monte_carlo():
    """The closed form itself: a Monte Carlo of 2·10⁶ samples (standard error of the 99 %
    quantile about 0.003) agrees within 0.01."""
    y, _ = toy(2_000_000, 1.5, 0.3, np.random.default_rng(0))
    assert np.quantile(y, LEVELS) == pytest.approx(exact_quantiles(1.5, 0.3), abs=0.01)


def test_control_variate_needs_many_times_fewer_runs_where_the_control_is_informative():
    """c = 2.5, σ = 0.1 (correlation 0.995), 30 replications of 400 pairs and 2·10⁴ companion
    points: the RMS error of the 50 and 90 % quantiles is below 0.45 of Monte Carlo's on the
    same pairs, of the 99 % below 0.7 (measured with 40 replications: 0.29, 0.24, 0.46, i.e.
    12, 17 and 4.7 times fewer runs for the same error), and the mean error is within 3
    standard errors of zero."""
    rms_cv, rms_mc, bias = replicate(2.5, 0.1)
    assert np.all(rms_cv < np.array([0.45, 0.45, 0.7]) * rms_mc), (rms_cv, rms_mc)
    assert np.all(np.abs(bias) < 3 * rms_cv / np.sqrt(30)), (bias, rms_cv)


def test_where_the_control_knows_nothing_the_estimate_stays_unbiased_and_as_good_as_mc():
    """c = 1.5, σ = 0.3: the 99 % quantile lies in the cap, which the control does not see. The
    variance-minimising β keeps it within 1.3 times Monte Carlo's RMS error there (measured
    1.02; with β = 1 it was 1.44) and unbiased; the 50 % quantile, below the cap, still gains
    (measured 0.46 of MC's RMS)."""
    rms_cv, rms_mc, bias = replicate(1.5, 0.3, seed=2)
    assert rms_cv[2] < 1.3 * rms_mc[2]
    assert rms_cv[0] < 0.7 * rms_mc[0]
    assert np.all(np.abs(bias) < 3 * rms_cv / np.sqrt(30)), (bias, rms_cv)


def test_bootstrap_intervals_cover_the_exact_quantiles():
    """12 replications of 400 pairs (c = 2.5, σ = 0.1), 30 bootstrap replicates each: every
    quantile's 95 % interval holds the exact value in at least 8 of the 12 (a binomial(12,
    0.95) falls below 9 with probability 2 %; an interval of half the right width would cover
    about 2 in 3). Measured with 20 replications of 1000 pairs and 40 replicates: 85, 95 and
    95 %."""
    truth = exact_quantiles(2.5, 0.1)
    rng = np.random.default_rng(11)
    hits = np.zeros(3)
    for r in range(12):
        y, x = toy(400, 2.5, 0.1, rng)
        res = control_variate_extreme(y, x, rng.standard_normal(20_000), levels=LEVELS,
                                      n_boot=30, n_grid=300, seed=r)
        hits += (res.quantiles_low <= truth) & (truth <= res.quantiles_high)
    assert np.all(hits >= 8), hits


def test_small_exceedance_within_an_interval_three_times_narrower_than_mc():
    """c = 3.5, σ = 0.1 (the cap beyond the 99.9 % quantile), 1000 pairs: the exceedance of
    the exact 99.9 % quantile is 1e-3 within its 95 % interval, which is at least three times
    narrower than Monte Carlo's of the same 1000 samples (±1.96 √(p(1−p)/n) = ±1.96e-3;
    measured 0.69e-3 wide, 5.7 times narrower)."""
    rng = np.random.default_rng(3)
    y, x = toy(1000, 3.5, 0.1, rng)
    level = exact_quantiles(3.5, 0.1, (0.999,))[0]
    r = control_variate_extreme(y, x, rng.standard_normal(100_000), levels=LEVELS,
                                limits=[level], n_boot=60, n_grid=400, seed=4)
    assert r.exceedance_low[0] <= 1e-3 <= r.exceedance_high[0]
    width = r.exceedance_high[0] - r.exceedance_low[0]
    assert width < 2 * 1.96 * np.sqrt(1e-3 * 0.999 / 1000) / 3
    assert 0.99 < r.correlation < 1.0


def test_transport_alternative_is_biased_near_the_cap():
    """The local regression transport, the measured alternative: as accurate below the cap
    (50 % quantile within 0.45 of MC's RMS error) but its 99 % quantile on the c = 2.5 toy
    is biased by more than its own 3 standard errors (measured −0.056 against an RMS of
    0.071), which is why it is not the default."""
    rms_tr, rms_mc, bias = replicate(2.5, 0.1, method="transport")
    assert rms_tr[0] < 0.45 * rms_mc[0]
    assert abs(bias[2]) > 3 * rms_tr[2] / np.sqrt(30)


def test_an_atom_at_the_lower_end_is_a_quantile():
    """``Y = max(0, X − 1.8) (1 + noise)`` is zero with probability Φ(1.8) = 0.964: its 50 % and
    90 % quantiles are exactly 0, and the estimate says so, with either method."""
    rng = np.random.default_rng(5)
    x = rng.standard_normal(500)
    y = np.maximum(0.0, x - 1.8) * (1 + 0.1 * rng.standard_normal(500))
    x_extra = rng.standard_normal(100_000)
    for method in ("cdf", "transport"):
        r = control_variate_extreme(y, np.maximum(0.0, x - 1.8),
                                    np.maximum(0.0, x_extra - 1.8), levels=(0.5, 0.9),
                                    n_boot=0, method=method)
        assert np.all(r.quantiles == 0.0)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="y and x"):
        control_variate_cdf([0.0], [1.0, 2.0, 3.0], [1.0, 2.0], [0.0])
    with pytest.raises(ValueError, match="probabilities"):
        control_variate_cdf([0.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [0.0], [0.5, 0.5, 0.5])
    with pytest.raises(ValueError, match="x_extra"):
        control_variate_cdf([0.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [])
    with pytest.raises(ValueError, match="method"):
        control_variate_extreme([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [0.0], method="magic")
    with pytest.raises(ValueError, match="finite"):
        control_variate_cdf([0.0], [1.0, np.nan, 3.0], [1.0, 2.0, 3.0], [0.0])
    with pytest.raises(ValueError, match="confidence"):
        control_variate_extreme([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [0.0], confidence=1.5)
