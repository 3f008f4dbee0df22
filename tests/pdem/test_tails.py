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

Tolerances: binomial, 4 standard errors of a probability estimated from 20 000 paths.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from pdem.extremes import gaussian_closure_maxima
from pdem.tails import GaussianBasis, path_functionals, standard_normal_coefficients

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
