"""SHF irregularity samples: PSD exactness, derivatives, modulation, step check."""

import numpy as np
import pytest
from scipy import signal, stats

from track.irregularity import (
    PARTITIONS,
    IrregularityModel,
    Modulation,
    SmoothRail,
)
from pdem.points import mc_points

N_ENSEMBLE = 8000


def _ensemble_at_origin(model, n, seed):
    pts, _ = mc_points(n, model.n_dim, rng=seed)
    x0 = np.zeros(1)
    return np.array([model.sample(u).evaluate(x0)[0][2, 0] for u in pts])


@pytest.mark.parametrize("placement", ["omega", "wavelength"])
@pytest.mark.parametrize("partition", sorted(PARTITIONS))
def test_ensemble_variance_equals_band_integral(partition, placement):
    model = IrregularityModel(
        partition=partition, placement=placement, n_components=20, modulate=False
    )
    r = _ensemble_at_origin(model, N_ENSEMBLE, seed=11)
    target = model.variance("vertical")
    # E[r²] = ∫G dΩ exactly; Var(r²) = (κ − 1)σ⁴ < 2σ⁴ (kurtosis κ < 3), so the
    # relative standard error of the mean of r² is below √(2/n); allow 4 of them.
    tol = 4.0 * np.sqrt(2.0 / N_ENSEMBLE)
    assert np.mean(r**2) == pytest.approx(target, rel=tol)


def test_amplitude_without_density_correction_would_be_detected():
    # Sanity of the test above: uniform-ω amplitudes with wavelength-uniform
    # frequencies bias the variance by Ω_{i-1}Ω_i/Ω² (docs/pdem.md: about +24 % over 1–80 m).
    model = IrregularityModel(band=(1.0, 80.0), n_components=50, modulate=False)
    lo, hi = model.edges["vertical"][:-1], model.edges["vertical"][1:]
    u = (np.arange(4000) + 0.5) / 4000
    w = 1.0 / (1.0 / lo[:, None] - (1.0 / lo - 1.0 / hi)[:, None] * u[None, :])
    g = model.psds["vertical"](w)
    biased = np.sum(g.mean(axis=1) * (hi - lo))
    assert biased / model.variance("vertical") > 1.2


def test_welch_estimate_of_ensemble_psd_matches_target():
    model = IrregularityModel(n_components=50, modulate=False)
    dx, n_x, n_samples = 0.25, 4096, 300
    x = np.arange(n_x) * dx
    pts, _ = mc_points(n_samples, model.n_dim, rng=5)
    acc = 0.0
    for u in pts:
        z = model.sample(u).evaluate(x)[0][2]
        f, pz = signal.welch(z, fs=1.0 / dx, nperseg=1024, window="hann", detrend=False)
        acc = acc + pz
    s_omega = acc / n_samples / (2.0 * np.pi)  # per (1/m) -> per (rad/m)
    omega = 2.0 * np.pi * f
    g = model.psds["vertical"]
    # Power in wide interior bins (edges excluded: window leakage at the band ends).
    for lo, hi in [(0.15, 0.3), (0.3, 0.6), (0.6, 1.2), (1.2, 2.5)]:
        sel = (omega >= lo) & (omega < hi)
        est = np.sum(s_omega[sel]) * (omega[1] - omega[0])
        ref = g.variance((omega[sel][0] - 0.5 * (omega[1] - omega[0]), omega[sel][-1] + 0.5 * (omega[1] - omega[0])))
        assert est == pytest.approx(ref, rel=0.1), (lo, hi)


def test_derivatives_match_finite_differences_through_the_transitions():
    model = IrregularityModel(
        fields=("alignment", "cross_level", "vertical"), bridge_length=64.0, transition_length=20.0
    )
    u = np.random.default_rng(3).random(model.n_dim)
    irr = model.sample(u)
    x = np.linspace(-40.0, 100.0, 1401) + 0.0123  # avoid the Φ'' jumps exactly
    h = 1e-3
    r, r1, r2 = irr.evaluate(x)
    rp, rm = irr.evaluate(x + h)[0], irr.evaluate(x - h)[0]
    for row in range(3):
        scale1, scale2 = np.abs(r1[row]).max(), np.abs(r2[row]).max()
        np.testing.assert_allclose(r1[row], (rp[row] - rm[row]) / (2 * h), atol=1e-5 * scale1)
        np.testing.assert_allclose(r2[row], (rp[row] - 2 * r[row] + rm[row]) / h**2, atol=1e-4 * scale2)


def test_evaluate_shape_inactive_rows_and_smooth_rail():
    model = IrregularityModel(fields=("vertical",))
    irr = model.sample(np.full(model.n_dim, 0.5))
    x = np.linspace(0, 10, 12).reshape(3, 4)
    r, r1, r2 = irr.evaluate(x)
    assert r.shape == r1.shape == r2.shape == (3, 3, 4)
    assert np.all(r[:2] == 0) and np.any(r[2] != 0)
    z = SmoothRail().evaluate(x)
    assert all(a.shape == (3, 3, 4) and not np.any(a) for a in z)
    assert IrregularityModel(fields=("alignment", "vertical")).n_dim == 200


def test_point_validation():
    model = IrregularityModel()
    with pytest.raises(ValueError, match="shape"):
        model.sample(np.zeros(3))
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        model.sample(np.ones(model.n_dim))
    with pytest.raises(ValueError, match="fields"):
        IrregularityModel(fields=("gauge",))


def test_modulation_continuity_and_values():
    c, l0, big_l = 0.7, 20.0, 96.0
    m = Modulation(c, l0, big_l)
    eps = 1e-9
    for x0 in (-l0, 0.0, big_l, big_l + l0):
        lo, hi = m.evaluate(np.array([x0 - eps, x0 + eps]))[:2]
        assert abs(lo[1] - lo[0]) < 1e-8 and abs(hi[1] - hi[0]) < 1e-8
    phi = m.evaluate(np.array([-500.0, -l0 - 1, 1.0, 50.0, big_l - 1e-6, big_l + l0 + 1, 1e4]))[0]
    np.testing.assert_allclose(phi, [1, 1, np.sqrt(c), np.sqrt(c), np.sqrt(c), 1, 1], rtol=1e-12)
    # Φ'' jumps by ½(1−√c)(π/L₀)² at the transition ends (documented, not a defect).
    d2 = m.evaluate(np.array([-eps, eps]))[2]
    assert abs(d2[0] - d2[1]) == pytest.approx(0.5 * (1 - np.sqrt(c)) * (np.pi / l0) ** 2, rel=1e-6)


def test_modulation_scales_the_variance_on_the_bridge():
    model = IrregularityModel(n_components=20, bridge_length=96.0)
    pts, _ = mc_points(N_ENSEMBLE, model.n_dim, rng=2)
    x = np.array([-200.0, 48.0])
    r = np.array([model.sample(u).evaluate(x)[0][2] for u in pts])
    ratio = np.mean(r[:, 1] ** 2) / np.mean(r[:, 0] ** 2)
    # Ratio of two correlated variance estimates: relative error below ~2√(2/n) each.
    assert ratio == pytest.approx(0.7, rel=8 * np.sqrt(2.0 / N_ENSEMBLE))


def test_check_time_step_rejects_unresolved_band():
    model = IrregularityModel(band=(2.0, 80.0))
    model.check_time_step(100.0, 1.0e-3)  # 50 Hz needs h <= 1 ms exactly
    with pytest.raises(ValueError, match="2-80 m"):
        model.check_time_step(100.0, 1.2e-3)
    with pytest.raises(ValueError, match="speed"):
        model.check_time_step(-1.0, 1e-3)


def test_finite_n_shf_is_platykurtic():
    model = IrregularityModel(modulate=False)
    r = _ensemble_at_origin(model, N_ENSEMBLE, seed=21)
    kurt = stats.kurtosis(r, fisher=False)
    # Under Gaussianity the standard error of the sample kurtosis is √(24/n) ≈ 0.055.
    assert kurt < 3.0 - 4.0 * np.sqrt(24.0 / N_ENSEMBLE)
