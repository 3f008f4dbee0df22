"""The Gaussian closure of the maximum, weighted quantiles and the bootstrap interval.

References the code does not compute itself:

* a direct Gaussian Monte Carlo of the same process, ``x(t) = m(t) + Σ_k a_k (ξ_k cos ω_k t +
  η_k sin ω_k t)`` with ``ξ, η ~ N(0, 1)`` drawn here;
* NumPy's ``quantile(method="hazen")`` (Hazen's plotting position ``(i − ½)/n``);
* the asymptotic standard deviation of a sample quantile, ``√(q(1 − q)/n) / f(x_q)``
  (e.g. David & Nagaraja, *Order Statistics*, 3rd ed., §10.2), for N(0, 1) samples.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from pdem.extremes import (bootstrap_quantiles, gaussian_closure_maxima,
                           histogram_extreme_value, weighted_quantiles)

K = 12
T = np.linspace(0.0, 10.0, 400)
OMEGA = np.linspace(0.4, 6.0, K)
AMP = 1.0 / np.sqrt(K) * (1.0 + 0.5 * np.cos(np.arange(K)))
MEAN = 0.3 * np.sin(0.2 * T)
Q = np.array([0.5, 0.9, 0.99])


def _paths(xi, eta):
    """x(t) for coefficient rows xi, eta, shape (n, K) → (n, n_steps)."""
    c, s = np.cos(np.outer(OMEGA, T)), np.sin(np.outer(OMEGA, T))
    return MEAN + (xi * AMP) @ c + (eta * AMP) @ s


def _theta_samples():
    """Random-function samples on 2K + 1 equally spaced Θ: X_k = cas(n_k Θ), Y_k = cas(−n_k Θ),
    n_k a permutation of 1..K: their covariance is the process's exactly."""
    m = 2 * K + 1
    theta = -np.pi + (np.arange(m) + 0.5) * 2 * np.pi / m
    n = np.random.default_rng(4).permutation(K) + 1
    arg = np.outer(theta, n)
    return _paths(np.cos(arg) + np.sin(arg), np.cos(-arg) + np.sin(-arg)), np.full(m, 1.0 / m)


def _mc_quantile_sd(maxima, q):
    """Asymptotic sd of the sample quantiles, with the density from a histogram."""
    x = np.quantile(maxima, q)
    h = 0.05 * maxima.std()
    f = np.array([np.mean(np.abs(maxima - v) < h) / (2 * h) for v in x])
    return np.sqrt(q * (1 - q) / maxima.size) / f


def test_the_theta_samples_reproduce_the_covariance_exactly():
    samples, p = _theta_samples()
    # the exact covariance, Σ a_k² cos ω_k (t − s), closed form
    exact = (AMP ** 2 * np.cos(np.subtract.outer(T, T)[..., None] * OMEGA)).sum(axis=-1)
    dev = samples - p @ samples
    np.testing.assert_allclose(p @ samples, MEAN, atol=1e-13)
    np.testing.assert_allclose((dev * p[:, None]).T @ dev, exact, atol=1e-12)


def test_closure_maxima_match_a_direct_gaussian_monte_carlo():
    n = 40000
    rng = np.random.default_rng(11)
    direct = np.abs(_paths(rng.standard_normal((n, K)), rng.standard_normal((n, K)))).max(axis=1)
    samples, p = _theta_samples()
    closure = gaussian_closure_maxima(samples, p, n_paths=n, seed=3, chunk=7000)
    sd = np.hypot(_mc_quantile_sd(direct, Q), _mc_quantile_sd(closure, Q))
    diff = np.quantile(closure, Q) - np.quantile(direct, Q)
    assert np.all(np.abs(diff) < 4 * sd), (diff, sd)
    # the samples themselves are one-parameter family whose maximum is far from Gaussian here
    # (12 terms): what the closure corrects is measurable, so the check above can fail
    own = weighted_quantiles(np.abs(samples).max(axis=1), p, Q)
    assert np.max(np.abs(own - np.quantile(direct, Q)) / sd) > 8


def test_closure_is_reproducible_and_chunk_independent():
    samples, p = _theta_samples()
    a = gaussian_closure_maxima(samples, p, 500, seed=5, chunk=64)
    b = gaussian_closure_maxima(samples.astype(np.float32), p, 500, seed=5, chunk=500)
    np.testing.assert_allclose(a, b, rtol=1e-6)
    assert not np.array_equal(a, gaussian_closure_maxima(samples, p, 500, seed=6))


@pytest.mark.parametrize("bad", [dict(n_paths=0), dict(n_paths=2.5), dict(chunk=0),
                                 dict(probabilities=np.full(25, 0.5))])
def test_closure_rejects_bad_arguments(bad):
    samples, p = _theta_samples()
    kw = dict(probabilities=p, n_paths=10) | bad
    with pytest.raises(ValueError):
        gaussian_closure_maxima(samples, **kw)


def test_weighted_quantiles_are_hazen_for_equal_weights_and_respect_weights():
    v = np.random.default_rng(2).normal(size=101)
    q = np.linspace(0.01, 0.99, 17)
    np.testing.assert_allclose(weighted_quantiles(v, np.ones(101), q),
                               np.quantile(v, q, method="hazen"), rtol=1e-14)
    # weights 1, 3, 1 (of 5) put the values at the step middles F = 0.1, 0.5, 0.9, by hand
    got = weighted_quantiles([2.0, 0.0, 1.0], [1.0, 1.0, 3.0], [0.05, 0.1, 0.3, 0.5, 0.8, 0.95])
    np.testing.assert_allclose(got, [0.0, 0.0, 0.5, 1.0, 1.75, 2.0], rtol=1e-14)


def test_bootstrap_interval_has_the_asymptotic_width():
    """The bootstrap estimate of a quantile's spread converges slowly, with relative error of
    order n^(−1/4) (Hall & Martin, Probab. Theory Relat. Fields 1988): 8 % at n = 20000, so the
    width is checked to 30 % (about 3.5 of those)."""
    n = 20000
    v = np.random.default_rng(8).standard_normal(n)
    q = np.array([0.5, 0.9])
    est, lo, hi = bootstrap_quantiles(v, q, n_boot=400)
    half = 1.96 * np.sqrt(q * (1 - q) / n) / norm.pdf(norm.ppf(q))
    np.testing.assert_allclose((hi - lo) / 2, half, rtol=0.3)
    assert np.all((lo < est) & (est < hi))
    assert np.all(np.abs(est - norm.ppf(q)) < 2.6 * half / 1.96)


def test_histogram_extreme_value_counts_and_exceedance():
    from pdem.gpdee import extreme_value

    w = np.random.default_rng(3).gumbel(2.0, 0.3, size=5000)
    ev = histogram_extreme_value(w, n_grid=101, margin=0.1)
    dx = ev.grid[1] - ev.grid[0]
    edges = np.concatenate([ev.grid - dx / 2, [ev.grid[-1] + dx / 2]])
    np.testing.assert_allclose(ev.pdf * w.size * dx, np.histogram(w, bins=edges)[0], rtol=1e-12)
    np.testing.assert_allclose(ev.cdf[-1], 1.0, rtol=1e-15)
    # P(W > limit) at a cell edge is the fraction of the sample above it, counted here
    for k in (40, 70, 90):
        assert ev.exceedance(edges[k + 1]) == pytest.approx(np.mean(w > edges[k + 1]), abs=1e-12)
    # the mean of the cell-centred density is the sample mean to within half a cell
    assert abs(np.sum(ev.grid * ev.pdf) * dx - w.mean()) <= dx / 2
    assert ev.mean == pytest.approx(w.mean(), rel=1e-14)
    # on the grid the GPDEE estimate uses
    gp = extreme_value(w[:300], np.full(300, 1 / 300), n_grid=101, margin=0.1)
    np.testing.assert_array_equal(gp.grid, histogram_extreme_value(w[:300], 101, 0.1).grid)
