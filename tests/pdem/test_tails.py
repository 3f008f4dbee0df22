"""Exact Gaussian paths of several responses from weighted points (``pdem.tails``).

The points are those of a random-function representation with N = 2 wavenumbers (Liu, Liu &
Peng, Prob. Eng. Mech. 2016): coefficients ``cas(±k Θ)`` on M = 2N + 1 = 5 equally spaced Θ,
whose weighted second moments are exactly those of four independent standard normals (discrete
orthogonality). Two responses built on them have closed-form functionals when they are Gaussian:

* ``X₁(t) = ξ₁ cos t + ξ₂ sin t`` over a full period: ``max_t |X₁| = √(ξ₁² + ξ₂²)``, Rayleigh,
  ``P(max > r) = exp(−r²/2)``;
* ``X₂(t) = ξ₃ cos t + ξ₄ sin t``: at ``t = 0`` ``max(X₁, X₂) = max(ξ₁, ξ₃)``, two independent
  standard normals, ``P(max ≤ x) = Φ(x)²`` — only if the paths reproduce the *cross*-covariance
  of the two responses (zero) as well as their own.

A mixture of two such processes, ``b_k X₁`` with probability ``P_k`` (the points scaled by
``b_k``, one group each, as the parameter points of a product design), has the maximum
``P(max > r) = Σ_k P_k exp(−r²/(2 b_k²))``; the single Gaussian process with the mixture's
pooled covariance, ``exp(−r²/(2 Σ_k P_k b_k²))``, is not it.

Tolerances: binomial, 4 standard errors of a probability estimated from 20 000 paths.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from pdem.extremes import gaussian_closure_maxima
from pdem.tails import (GaussianBasis, group_path_counts, mixture_path_functionals,
                        path_functionals, standard_normal_coefficients)

N_PATHS = 20000


def _cas(x):
    return np.cos(x) + np.sin(x)


@pytest.fixture(scope="module")
def toy():
    theta = -np.pi + 2 * np.pi * (np.arange(5) + 0.5) / 5
    xi = np.stack([_cas(theta), _cas(-theta), _cas(2 * theta), _cas(-2 * theta)], axis=1)
    p = np.full(5, 0.2)
    assert np.allclose(xi.T @ (p[:, None] * xi), np.eye(4), atol=1e-12)  # exact moments
    t = np.linspace(0.0, 2 * np.pi, 3601)
    x1 = xi[:, [0]] * np.cos(t) + xi[:, [1]] * np.sin(t)
    x2 = xi[:, [2]] * np.cos(t) + xi[:, [3]] * np.sin(t)
    return GaussianBasis({"x1": x1, "x2": x2}, p), {"x1": x1, "x2": x2}


def _binomial_ok(estimate, exact, n=N_PATHS, k=4.0):
    return abs(estimate - exact) <= k * np.sqrt(exact * (1 - exact) / n)


def test_maximum_over_a_period_is_rayleigh(toy):
    basis, _ = toy
    w = path_functionals(basis, lambda d: {"m": np.abs(d["x1"]).max(axis=1)}, N_PATHS,
                         seed=3)["m"]
    for r in (1.0, 2.0, 3.0):
        assert _binomial_ok(np.mean(w > r), np.exp(-r * r / 2)), r


def test_a_functional_of_two_responses_sees_their_joint_law(toy):
    basis, _ = toy
    v = path_functionals(basis, lambda d: {"v": np.maximum(d["x1"][:, 0], d["x2"][:, 0])},
                         N_PATHS, seed=4)["v"]
    for x in (-0.5, 0.5, 1.5):
        assert _binomial_ok(np.mean(v <= x), stats.norm.cdf(x) ** 2), x
    # what fully correlated responses (the points' own one-parameter family, say) would give
    # is far outside that: Φ(0.5) against Φ(0.5)²
    assert not _binomial_ok(stats.norm.cdf(0.5), stats.norm.cdf(0.5) ** 2)


def test_point_coefficients_give_the_points_own_histories(toy):
    basis, samples = toy
    for q in range(5):
        paths = basis.paths(basis.point_coefficients(q)[None, :])
        for name in samples:
            assert np.allclose(paths[name][0], samples[name][q], rtol=0, atol=1e-12)


def test_chunking_and_the_single_channel_closure_give_the_same_paths(toy):
    basis, samples = toy
    f = lambda d: {"m": np.abs(d["x1"]).max(axis=1)}  # noqa: E731
    a = path_functionals(basis, f, 1000, seed=7, chunk=1000)["m"]
    b = path_functionals(basis, f, 1000, seed=7, chunk=33)["m"]
    c = gaussian_closure_maxima(samples["x1"], np.full(5, 0.2), 1000, seed=7)
    assert np.array_equal(a, b)
    assert np.allclose(a, c, rtol=1e-14, atol=0)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="probabilities"):
        GaussianBasis({"x": np.zeros((3, 4))}, [0.5, 0.5, 0.5])
    with pytest.raises(ValueError, match="points"):
        GaussianBasis({"x": np.zeros((3, 4)), "y": np.zeros((2, 4))}, np.full(3, 1 / 3))
    with pytest.raises(ValueError, match="n_paths"):
        standard_normal_coefficients(0, 3)
    basis = GaussianBasis({"x": np.eye(3)}, np.full(3, 1 / 3))
    with pytest.raises(ValueError, match="shape"):
        path_functionals(basis, lambda d: {"bad": d["x"]}, 10)


# -- mixtures of Gaussian processes (random parameters) ---------------------------------------

SCALES, WEIGHTS = np.array([1.0, 3.0]), np.array([0.7, 0.3])


def _mixture(toy):
    """The points of ``b_k X₁`` for both groups: samples, probabilities ``P_k / 5``, groups."""
    _, samples = toy
    x = np.concatenate([b * samples["x1"] for b in SCALES])
    p = np.repeat(WEIGHTS / 5, 5)
    return x, p, np.repeat([0, 1], 5)


def test_mixture_closure_is_the_mixture_of_rayleighs(toy):
    x, p, groups = _mixture(toy)
    w = gaussian_closure_maxima(x, p, N_PATHS, seed=5, groups=groups)
    pooled = gaussian_closure_maxima(x, p, N_PATHS, seed=5)
    for r in (1.0, 3.0, 6.0):
        exact = float(WEIGHTS @ np.exp(-r * r / (2 * SCALES ** 2)))
        assert _binomial_ok(np.mean(w > r), exact), r
    # the one Gaussian process of the pooled covariance misses the tail: at r = 6,
    # exp(-36 / 6.8) = 0.005 against the mixture's 0.041
    exact = float(WEIGHTS @ np.exp(-18.0 / SCALES ** 2))
    assert _binomial_ok(np.mean(pooled > 6.0), np.exp(-36.0 / (2 * WEIGHTS @ SCALES ** 2)))
    assert not _binomial_ok(np.mean(pooled > 6.0), exact)


def test_mixture_paths_per_group_and_functionals_of_two_responses(toy):
    _, samples = toy
    x = {c: np.concatenate([b * samples[c] for b in SCALES]) for c in ("x1", "x2")}
    p, groups = np.repeat(WEIGHTS / 5, 5), np.repeat([0, 1], 5)
    v = mixture_path_functionals(x, p, groups, lambda d: {
        "v": np.maximum(d["x1"][:, 0], d["x2"][:, 0])}, N_PATHS, seed=6, chunk=777)["v"]
    for y in (-1.0, 0.5, 2.0):
        exact = float(WEIGHTS @ stats.norm.cdf(y / SCALES) ** 2)
        assert _binomial_ok(np.mean(v <= y), exact), y
    # the first 0.7 n paths are group 0's, unit-scale: their spread is that of N(0, 1)'s max
    n0 = round(WEIGHTS[0] * N_PATHS)
    assert abs(np.std(v[:n0]) - np.std(v[n0:]) / 3) < 0.05


def test_one_functional_per_group(toy):
    # group k's functional scales its maxima by c_k: the mixture of P_k exp(-r²/(2 (b_k c_k)²))
    x, p, groups = _mixture(toy)
    scale = [2.0, 0.5]
    w = mixture_path_functionals({"x": x}, p, groups, [
        (lambda d, c=c: {"m": c * np.abs(d["x"]).max(axis=1)}) for c in scale], N_PATHS,
        seed=8)["m"]
    for r in (1.0, 2.0, 4.0):
        exact = float(WEIGHTS @ np.exp(-r * r / (2 * (SCALES * scale) ** 2)))
        assert _binomial_ok(np.mean(w > r), exact), r
    with pytest.raises(ValueError, match="one per group"):
        mixture_path_functionals({"x": x}, p, groups, [lambda d: d], 10)


def test_group_counts_are_systematic():
    p = np.array([0.1, 0.25, 0.0, 0.65])
    for seed in range(20):
        counts = group_path_counts(p, 1003, seed)
        assert counts.sum() == 1003
        assert np.all(np.abs(counts - 1003 * p) < 1.0)  # floor or ceil of n P_k
    # the expectation is n P_k exactly: over u, the mean count of a group with n P_k = 0.3
    mean = np.mean([group_path_counts([0.3, 0.7], 1, seed)[0] for seed in range(4000)])
    assert abs(mean - 0.3) < 4 * np.sqrt(0.21 / 4000)


def test_mixture_bad_groups_are_named(toy):
    x, p, groups = _mixture(toy)
    f = lambda d: {"m": d["x"].max(axis=1)}  # noqa: E731
    with pytest.raises(ValueError, match="groups"):
        mixture_path_functionals({"x": x}, p, groups[:-1], f, 10)
    with pytest.raises(ValueError, match="group 1"):
        mixture_path_functionals({"x": x}, p, groups * 2, f, 10)
    with pytest.raises(ValueError, match="n_paths"):
        group_path_counts([0.5, 0.5], 0)


# -- small exceedance probabilities ----------------------------------------------------------


def test_first_excursion_of_a_random_phase_cosine_is_rayleigh(toy):
    """``max_t |ξ₁ cos t + ξ₂ sin t|`` over a period is Rayleigh: ``P(> 5) = e^{−12.5}``
    = 3.73e-6, which plain Monte Carlo would need some 10⁸ paths to resolve to 5 %. The
    discrete grid (3601 instants) lowers the maximum by at most a factor ``cos(π/3600)``, a
    change of ``P`` below 1e-5 of itself."""
    from pdem.tails import first_excursion_probability

    basis, _ = toy
    exact = np.exp(-12.5)
    est = first_excursion_probability(basis, "x1", 5.0, n_samples=2000, seed=1)
    se = est.cov * est.probability
    assert abs(est.probability - exact) <= 3 * se, (est, exact)  # -2.2 se with this seed
    assert est.cov < 0.05 and est.n_samples == 2000


def test_first_excursion_of_independent_instants():
    """Four independent standard normal instants (five random-function points): ``P(max |ξ_i|
    > a) = 1 − (1 − 2Φ(−a))⁴`` — the union of nearly disjoint events, where the count
    correction ``1/n(ζ)`` matters little, and one-sided ``1 − (1 − Φ(−a))⁴``."""
    from pdem.tails import first_excursion_probability

    theta = -np.pi + 2 * np.pi * (np.arange(5) + 0.5) / 5
    xi = np.stack([_cas(theta), _cas(-theta), _cas(2 * theta), _cas(-2 * theta)], axis=1)
    basis = GaussianBasis({"x": xi}, np.full(5, 0.2))
    for a, two in ((4.0, True), (4.5, False)):
        tail = stats.norm.sf(a)
        exact = 1 - (1 - (2 if two else 1) * tail) ** 4
        est = first_excursion_probability(basis, "x", a, n_samples=2000, seed=2, two_sided=two)
        # a sample in two events has probability ~Φ(−a)², never met in 2000 samples: then
        # every term is Σ_j P(E_j) and the sample variance is 0; the estimate is within the
        # inclusion–exclusion bound Σ_{i<j} P(E_i) P(E_j) of the exact value
        n_events = 4 * (2 if two else 1)
        pairs = n_events * (n_events - 1) / 2 * tail ** 2
        assert abs(est.probability - exact) <= 3 * est.cov * est.probability + pairs, \
            (a, est, exact)


def test_first_excursion_with_a_mean_against_direct_monte_carlo(toy):
    """With a deterministic mean ``0.8 sin 3t`` added the design points move off the
    symmetric ones. Reference: a Monte Carlo of 10⁶ paths ``ξ₁ cos t + ξ₂ sin t + m(t)`` drawn
    directly (no basis; 721 instants), ``P ≈ 2.5e-3`` with its binomial standard error; and the
    basis' own plain paths (:func:`exceedance_by_paths`, 2·10⁵). Tolerance: 3 combined
    standard errors."""
    from pdem.tails import exceedance_by_paths, first_excursion_probability

    _, samples = toy
    t = np.linspace(0.0, 2 * np.pi, 721)
    m = 0.8 * np.sin(3 * t)
    x1 = samples["x1"][:, ::5]
    shifted = GaussianBasis({"x": x1 + m}, np.full(5, 0.2))
    est = first_excursion_probability(shifted, "x", 4.0, n_samples=2000, seed=3)
    rng = np.random.default_rng(9)
    hits, n = 0, 0
    for _ in range(20):
        z = rng.standard_normal((50000, 2))
        x = z[:, [0]] * np.cos(t) + z[:, [1]] * np.sin(t) + m
        hits += int(np.count_nonzero(np.abs(x).max(axis=1) > 4.0))
        n += 50000
    ref, ref_se = hits / n, np.sqrt(hits) / n
    se = est.cov * est.probability
    assert 1e-3 < ref < 5e-3
    assert abs(est.probability - ref) <= 3 * np.hypot(se, ref_se), (est, ref, ref_se)
    plain = exceedance_by_paths(shifted, "x", 4.0, 200000, seed=0)
    assert abs(plain.probability - ref) <= 3 * np.hypot(plain.cov * plain.probability, ref_se)
    assert se < ref_se  # 2000 samples against 10⁶


def test_first_excursion_refuses_a_certain_event(toy):
    from pdem.tails import first_excursion_probability

    basis, _ = toy
    shifted = GaussianBasis({"x": 3.0 + np.zeros((5, 4))}, np.full(5, 0.2))
    with pytest.raises(ValueError, match="level must exceed"):
        first_excursion_probability(shifted, "x", 2.0)
    with pytest.raises(ValueError, match="n_samples"):
        first_excursion_probability(basis, "x1", 4.0, n_samples=1)
