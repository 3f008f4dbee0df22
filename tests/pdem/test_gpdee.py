"""GPDEE solver: exact benchmark, TVD properties, moments, extreme values."""

import numpy as np
import pytest
from scipy import stats

from pdem.gpdee import (
    LIMITERS,
    extreme_value,
    limiter_function,
    solve,
    weighted_kde,
)

TVD_LIMITERS = ["superbee", "minmod", "van-leer", "upwind"]
OM_LO, OM_HI = 5 * np.pi / 4, 7 * np.pi / 4


def _free_vibration(n=101, dt=1e-3, t_end=1.0):
    """docs/pdem.md, benchmark 1: x = cos(ω t), ω ~ U(5π/4, 7π/4), equal-probability midpoints."""
    om = OM_LO + (np.arange(n) + 0.5) * (OM_HI - OM_LO) / n
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    x = np.cos(np.outer(om, t))
    a = -om[:, None] * np.sin(np.outer(om, t))
    return x, a, t, np.full(n, 1.0 / n)


def _exact_density(x, t):
    # docs/pdem.md, benchmark 1 (x₀ = 1): Σ_k [p_ω((2πk + acos x)/t) + p_ω((2π(k+1) − acos x)/t)] / (t√(1−x²)).
    def p_om(w):
        return ((w >= OM_LO) & (w <= OM_HI)) / (OM_HI - OM_LO)

    ac = np.arccos(np.clip(x, -1, 1))
    s = sum(p_om((2 * np.pi * k + ac) / t) + p_om((2 * np.pi * (k + 1) - ac) / t) for k in range(4))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(x) < 1, s / (t * np.sqrt(1 - x**2)), 0.0)


def _cfl_grid(courant=0.95, dt=1e-3, half_width=1.1):
    dx = OM_HI * dt / courant  # largest |rate| is 7π/4
    return np.arange(-half_width, half_width + dx / 2, dx)


def test_free_vibration_l1_error_superbee():
    x, a, t, p = _free_vibration()
    res = solve(x, a, t, p, grid=_cfl_grid(), limiter="superbee")
    assert res.substeps.max() == 1  # the grid was built for Courant 0.95
    l1 = np.sum(np.abs(res.pdf[-1] - _exact_density(res.grid, 1.0))) * res.dx
    # docs/pdem.md: about 0.025 is reachable (measured 0.0235).
    assert l1 < 0.03


def test_unlimited_lax_wendroff_goes_negative():
    x, a, t, p = _free_vibration(t_end=0.3)
    res = solve(x, a, t, p, grid=_cfl_grid(), limiter="lax-wendroff")
    assert res.pdf.min() < -1.0


@pytest.mark.parametrize("limiter", TVD_LIMITERS)
def test_non_negative_and_mass_conserving(limiter):
    x, a, t, p = _free_vibration(n=31, t_end=0.5)
    res = solve(x, a, t, p, grid=_cfl_grid(half_width=1.6), limiter=limiter)
    assert res.pdf.min() >= -1e-12
    np.testing.assert_allclose(res.pdf.sum(axis=1) * res.dx, 1.0, atol=1e-12)
    np.testing.assert_allclose(res.absorbed, 0.0, atol=1e-12)


def test_mass_leaving_the_grid_is_reported():
    x = np.outer(np.ones(3), np.linspace(0.0, 2.0, 101))
    res = solve(x, np.ones_like(x), np.linspace(0.0, 2.0, 101), np.full(3, 1 / 3),
                grid=np.linspace(-0.5, 1.0, 151))
    assert res.absorbed[0] == pytest.approx(0.0, abs=1e-12)
    assert res.absorbed[-1] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("name", sorted(LIMITERS))
def test_limiter_in_sweby_tvd_region_element_by_element(name):
    r = np.linspace(-5.0, 10.0, 30001)
    r_before = r.copy()
    psi = limiter_function(name)(r)
    # the solver calls the same function with its buffer: same values, r left alone
    buffer = np.full_like(r, np.nan)
    assert limiter_function(name)(r, out=buffer) is buffer
    assert np.array_equal(buffer, psi) and np.array_equal(r, r_before)
    in_region = np.where(r <= 0, psi == 0, (psi >= 0) & (psi <= np.minimum(2 * r, 2.0)))
    if name == "lax-wendroff":
        assert not in_region.all()  # ψ ≡ 1 is the non-TVD reference
        return
    assert in_region.all()
    if name != "upwind":  # second-order TVD: ψ(1) = 1, between minmod and superbee
        assert limiter_function(name)(np.array([1.0]))[0] == pytest.approx(1.0)
        pos = r > 0
        lo = LIMITERS["minmod"](r[pos])
        hi = LIMITERS["superbee"](r[pos])
        assert np.all((psi[pos] >= lo - 1e-15) & (psi[pos] <= hi + 1e-15))


@pytest.mark.parametrize(
    "name, expected",
    [
        # Sweby (1984), LeVeque, *Finite Volume Methods for Hyperbolic Problems* (2002) §6.12:
        # superbee max(0, min(2r, 1), min(r, 2)); minmod max(0, min(r, 1)); van Leer
        # (r + |r|)/(1 + |r|); evaluated here by hand at r = −1, 0, ¼, ½, 1, 3/2, 2, 3.
        ("superbee", [0, 0, 0.5, 1, 1, 1.5, 2, 2]),
        ("minmod", [0, 0, 0.25, 0.5, 1, 1, 1, 1]),
        ("van-leer", [0, 0, 0.4, 2 / 3, 1, 1.2, 4 / 3, 1.5]),
        ("upwind", [0] * 8),
        ("lax-wendroff", [1] * 8),
    ],
)
def test_limiter_values_from_their_definitions(name, expected):
    r = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0])
    np.testing.assert_allclose(limiter_function(name)(r), expected, rtol=1e-15, atol=0)


def test_density_moments_equal_weighted_sample_moments():
    x, a, t, p = _free_vibration(n=101)
    res = solve(x, a, t, p, grid=_cfl_grid(half_width=1.3))
    mean_s = p @ x
    std_s = np.sqrt(p @ (x - mean_s) ** 2)
    # The initial delta sits within Δx/2 of the sample; the TVD fluxes move the mean
    # by O(Δx) and add an O(Δx) numerical spread: allow 2Δx.
    assert np.max(np.abs(res.mean - mean_s)) < 2 * res.dx
    assert np.max(np.abs(res.std - std_s)) < 2 * res.dx


def test_cfl_is_respected_by_sub_stepping():
    x, a, t, p = _free_vibration(n=21, dt=1e-2, t_end=1.0)  # Courant 9.5 per analysis step
    res = solve(x, a, t, p, grid=_cfl_grid(), limiter="superbee", cfl=0.95)
    assert res.substeps.max() == 10
    assert res.pdf.min() >= -1e-12


def test_extreme_value_matches_kernel_estimate_and_exceedance():
    n = 300
    q = (np.arange(n) + 0.5) / n
    w = stats.gumbel_r.ppf(q, loc=1.0, scale=0.2)  # a known extreme-value law
    prob = np.full(n, 1.0 / n)
    ev = extreme_value(w, prob, limit=1.5)
    kde = weighted_kde(w, prob, ev.grid)
    l1 = np.sum(np.abs(ev.pdf - kde)) * (ev.grid[1] - ev.grid[0])
    assert l1 < 0.1
    assert ev.cdf[-1] == pytest.approx(1.0, abs=1e-9)
    # P(W > 1.5): exact Gumbel value and the sample fraction agree within 1/n + O(Δx).
    exact = stats.gumbel_r.sf(1.5, loc=1.0, scale=0.2)
    assert ev.exceedance_probability == pytest.approx(exact, abs=2.0 / n)
    assert ev.mean == pytest.approx(p_mean := prob @ w, abs=2 * (ev.grid[1] - ev.grid[0])), p_mean


def test_weighted_kde_integrates_to_one():
    g = np.linspace(-10, 10, 2001)
    k = weighted_kde(np.array([-1.0, 0.0, 2.0]), np.array([0.2, 0.5, 0.3]), g)
    assert np.sum(k) * (g[1] - g[0]) == pytest.approx(1.0, abs=1e-6)


def test_input_validation():
    x, a, t, p = _free_vibration(n=5, t_end=0.01)
    with pytest.raises(ValueError, match="rates"):
        solve(x, a[:, :-1], t, p)
    with pytest.raises(ValueError, match="probabilities"):
        solve(x, a, t, p * 2)
    with pytest.raises(ValueError, match="limiter"):
        solve(x, a, t, p, limiter="mc")
    with pytest.raises(ValueError, match="grid"):
        solve(x, a, t, p, grid=np.array([0.0, 0.1, 0.3]))
    with pytest.raises(ValueError, match="cfl"):
        solve(x, a, t, p, cfl=1.5)
