"""Pseudo-excitation moments and the random-function representation (track.random_function).

References, none computed by the code under test:

* the stationary variance of a sprung mass moving over a stationary profile,
  ``σ² = ∫ G(Ω) |H(vΩ)|² dΩ`` with ``H(ω) = (k + icω)/(k − mω² + icω)`` (base excitation of a
  single-DOF oscillator, e.g. Newland, *Random Vibrations*, §7), integrated here by
  ``scipy.integrate.quad``; the responses are integrated in time by a Newmark scheme written in
  this file;
* discrete orthogonality of trigonometric polynomials on M equally spaced points (exact for
  harmonics below M);
* a Gaussian Monte Carlo of the same representation for the kurtosis.
"""

import numpy as np
import pytest
from scipy import integrate

from track.irregularity import IrregularityModel
from track.random_function import (RandomFunctionModel, cas, midpoint_wavenumbers,
                                  pseudo_excitation_moments, theta_grid)

#: Sprung mass: 1 Hz, 10 % damping, unit mass; speed 20 m/s (resonance at Ω = 2π/20 rad/m).
M_KG, F_HZ, ZETA, SPEED = 1.0, 1.0, 0.1, 20.0
K = M_KG * (2 * np.pi * F_HZ) ** 2
C = 2 * ZETA * np.sqrt(K * M_KG)
H_S, N_STEPS = 0.002, 15000


def sprung_mass_batch(irregularities):
    """Displacement and acceleration of the sprung mass, average-acceleration Newmark, batched."""
    n = len(irregularities)
    r = np.zeros((N_STEPS + 1, n))
    rd = np.zeros_like(r)
    for j, irr in enumerate(irregularities):
        if irr is None:
            continue
        a, a1, _ = irr.evaluate_moving(np.zeros(1), SPEED * H_S, N_STEPS + 1)
        r[:, j], rd[:, j] = a[2, :, 0], SPEED * a1[2, :, 0]
    z, zd = np.zeros(n), np.zeros(n)
    za = (K * r[0] + C * rd[0]) / M_KG
    zs, zas = np.empty_like(r), np.empty_like(r)
    zs[0], zas[0] = z, za
    keff = K + 2 * C / H_S + 4 * M_KG / H_S ** 2
    for i in range(1, N_STEPS + 1):
        f = K * r[i] + C * rd[i]
        rhs = f + M_KG * (4 * z / H_S ** 2 + 4 * zd / H_S + za) + C * (2 * z / H_S + zd)
        z_new = rhs / keff
        za_new = 4 * (z_new - z) / H_S ** 2 - 4 * zd / H_S - za
        zd = zd + 0.5 * H_S * (za + za_new)
        z, za = z_new, za_new
        zs[i], zas[i] = z, za
    return {"z": zs.T, "az": zas.T}


def exact_variances(model):
    """``∫ G |H|² dΩ`` and ``∫ G ω⁴ |H|² dΩ`` over the band, by adaptive quadrature."""
    g = model.base.psds["vertical"]
    lo, hi = model.omega_band

    def h2(om):
        w = SPEED * om
        return (K ** 2 + (C * w) ** 2) / ((K - M_KG * w * w) ** 2 + (C * w) ** 2)

    res = 2 * np.pi * F_HZ / SPEED
    opts = dict(points=[res], limit=400, epsabs=0.0, epsrel=1e-10)
    var_z = integrate.quad(lambda om: float(g(om)) * h2(om), lo, hi, **opts)[0]
    var_a = integrate.quad(lambda om: float(g(om)) * h2(om) * (SPEED * om) ** 4, lo, hi,
                           **opts)[0]
    return var_z, var_a


def stationary_model(n, spacing="omega"):
    return RandomFunctionModel(IrregularityModel(modulate=False), n, spacing)


def test_midpoint_wavenumbers_cover_band():
    om, w = midpoint_wavenumbers((1.0, 3.0), 4)
    np.testing.assert_allclose(om, [1.25, 1.75, 2.25, 2.75])
    np.testing.assert_allclose(w, 0.5)
    with pytest.raises(ValueError, match="positive integer"):
        midpoint_wavenumbers((1.0, 3.0), 0)
    with pytest.raises(ValueError, match="spacing"):
        midpoint_wavenumbers((1.0, 3.0), 4, "cubic")


@pytest.mark.parametrize("spacing", ["log", "log-linear"])
def test_graded_wavenumbers(spacing):
    lo, hi = 0.1, 6.4
    om, w = midpoint_wavenumbers((lo, hi), 60, spacing)
    np.testing.assert_allclose(w.sum(), hi - lo, rtol=1e-12)  # the cells tile the band
    edges = lo + np.concatenate([[0.0], np.cumsum(w)])
    assert np.all((om > edges[:-1]) & (om < edges[1:]))
    ratio = w / om
    oc = np.sqrt(lo * hi)  # 0.8: log cells (width ∝ Ω) below, and for "log" above too
    below = om < oc * 0.95
    np.testing.assert_allclose(ratio[below], ratio[0], rtol=1e-3)
    above = om > oc * 1.05
    if spacing == "log":
        np.testing.assert_allclose(ratio[above], ratio[0], rtol=1e-3)
    else:
        np.testing.assert_allclose(w[above], w[-1], rtol=1e-9)
        assert w[-1] == pytest.approx(oc * ratio[0], rel=0.05)  # continuous at Ω_c


@pytest.mark.parametrize("spacing", ["omega", "log-linear"])
def test_pem_sprung_mass_matches_closed_form(spacing):
    model = stationary_model(400, spacing)
    mean, var = pseudo_excitation_moments(sprung_mass_batch, model, batch_size=801)
    var_z, var_a = exact_variances(model)
    late = slice(N_STEPS // 2, None)  # 15 s: transients (decay time 1/(ζω) = 1.6 s) are gone
    # Error budget: midpoint rule on a resonance of half-width ζΩ_r = 0.031 rad/m with
    # ΔΩ ≤ 0.0077 rad/m, relative ~(ΔΩ/ζΩ_r)²/24 ≈ 3e-3; Newmark's phase error at ω h ≤ 0.13 is
    # below 1e-3 in amplitude terms.
    np.testing.assert_allclose(var["z"][0, late], var_z, rtol=5e-3)
    np.testing.assert_allclose(var["az"][0, late], var_a, rtol=5e-3)
    np.testing.assert_allclose(mean["z"], 0.0, atol=1e-15)


def test_pem_refuses_a_nonlinear_model():
    model = stationary_model(8)

    def cubic(irregularities):
        out = sprung_mass_batch(irregularities)
        return {"z": out["z"] + 1e3 * out["z"] ** 3}

    with pytest.raises(ValueError, match="not linear"):
        pseudo_excitation_moments(cubic, model)


@pytest.mark.parametrize("n", [1, 5, 40])
def test_theta_coefficients_orthonormal_for_enough_points(n):
    model = RandomFunctionModel(IrregularityModel(), n)
    for m in (2 * n + 1, 2 * n + 7):
        x, y = model.theta_coefficients(m)
        c = np.concatenate([x.reshape(m, -1), y.reshape(m, -1)], axis=1)
        np.testing.assert_allclose(c.T @ c / m, np.eye(2 * n), atol=1e-12)
        np.testing.assert_allclose(c.mean(axis=0), 0.0, atol=1e-12)


@pytest.mark.parametrize("n", [5, 40])
def test_theta_coefficients_not_orthonormal_below_2n_plus_1(n):
    model = RandomFunctionModel(IrregularityModel(), n)
    for m in (2 * n, 2 * n - 1):
        x, y = model.theta_coefficients(m)
        c = np.concatenate([x.reshape(m, -1), y.reshape(m, -1)], axis=1)
        assert np.max(np.abs(c.T @ c / m - np.eye(2 * n))) > 0.5


def test_several_fields_share_one_permutation():
    model = RandomFunctionModel(IrregularityModel(fields=("alignment", "vertical")), 6)
    assert sorted(model.harmonics.ravel()) == list(range(1, 13))
    m = model.exact_points
    assert m == 25
    x, y = model.theta_coefficients(m)
    c = np.concatenate([x.reshape(m, -1), y.reshape(m, -1)], axis=1)
    np.testing.assert_allclose(c.T @ c / m, np.eye(24), atol=1e-12)


def test_theta_points_round_trip_to_cas():
    model = RandomFunctionModel(IrregularityModel(), 7)
    pts, prob = model.theta_points()
    assert pts.shape == (15, 14) and np.all((pts > 0) & (pts < 1))
    np.testing.assert_allclose(prob.sum(), 1.0)
    x, y = model.coefficients(pts[3])
    th = theta_grid(15)[3]
    np.testing.assert_allclose(x[0], cas(model.harmonics[0] * th), atol=1e-13)
    np.testing.assert_allclose(y[0], cas(-model.harmonics[0] * th), atol=1e-13)


def test_sample_is_the_fixed_frequency_series():
    model = RandomFunctionModel(IrregularityModel(modulate=False), 9)
    u = np.random.default_rng(4).random(model.n_dim)
    x_k, y_k = model.coefficients(u)
    xs = np.linspace(-30.0, 200.0, 57)
    expected = (model.amplitudes[0][:, None] * (x_k[0][:, None] * np.cos(np.outer(model.omegas, xs))
                + y_k[0][:, None] * np.sin(np.outer(model.omegas, xs)))).sum(axis=0)
    r, _, _ = model.sample(u).evaluate(xs)
    np.testing.assert_allclose(r[2], expected, rtol=1e-12, atol=1e-15)


def test_random_function_points_reproduce_pem_moments():
    model = stationary_model(30)
    mean, var = pseudo_excitation_moments(sprung_mass_batch, model, batch_size=200)
    pts, prob = model.theta_points()
    samples = sprung_mass_batch([model.sample(p) for p in pts])
    for name in ("z", "az"):
        m = prob @ samples[name]
        v = prob @ (samples[name] - m) ** 2
        peak = np.max(var[name][0])
        # round-off: Newmark's recursion accumulates ~n_steps · 1e-16 = 1.5e-12 of the peak
        np.testing.assert_allclose(m, mean[name], atol=1e-10 * np.sqrt(peak))
        np.testing.assert_allclose(v, var[name][0], atol=1e-9 * peak)
    # M = 2N: only the harmonic n_k = N aliases (X_N, Y_N fully correlated), so the defect is
    # one wavenumber's share, small but a thousand times above the round-off floor above
    pts, prob = model.theta_points(model.exact_points - 1)
    s = sprung_mass_batch([model.sample(p) for p in pts])["z"]
    v = prob @ (s - prob @ s) ** 2
    assert np.max(np.abs(v - var["z"][0])) > 1e-6 * np.max(var["z"][0])


def test_permutation_gives_gaussian_kurtosis():
    """n_k a random permutation: kurtosis near 3; n_k = k: far from it (Liu, Liu & Peng 2016)."""
    model = stationary_model(60)
    pts, prob = model.theta_points()
    xs = np.linspace(0.0, 400.0, 201)
    r = np.array([model.sample(p).evaluate(xs)[0][2] for p in pts])
    kurt = (prob @ r ** 4) / (prob @ r ** 2) ** 2
    # Gaussian reference 3; the sampling spread of a 121-point estimate is about ±0.4, and the
    # average over 201 positions is tighter still
    assert 2.6 < kurt.mean() < 3.4
    model.harmonics = np.arange(1, 61)[None, :]
    pts, prob = model.theta_points()
    r = np.array([model.sample(p).evaluate(xs)[0][2] for p in pts])
    kurt_k = (prob @ r ** 4) / (prob @ r ** 2) ** 2
    assert kurt_k.max() > 6.0


def test_superposed_samples_equal_direct_runs():
    """Linearity: y₀ + c @ basis equals running the sample itself (to round-off)."""
    model = stationary_model(12, "log-linear")
    basis: dict = {}
    mean, var = pseudo_excitation_moments(sprung_mass_batch, model, batch_size=9, basis=basis)
    pts = np.random.default_rng(8).random((5, model.n_dim))
    direct = sprung_mass_batch([model.sample(p) for p in pts])
    coeffs = [model.coefficients(p) for p in pts]
    x = np.stack([c[0] for c in coeffs])
    y = np.stack([c[1] for c in coeffs])
    for name in ("z", "az"):
        assert basis[name].shape == (24, N_STEPS + 1)
        np.testing.assert_allclose(np.ones(24) @ basis[name] ** 2, var[name][0], rtol=1e-12)
        sup = model.superpose(mean[name], basis[name], x, y)
        np.testing.assert_allclose(sup, direct[name], rtol=0,
                                   atol=1e-9 * np.abs(direct[name]).max())
