"""Benchmark 2 of ``docs/pdem.md``: a linear SDOF from rest under SHF excitation.

Problem. ``m ẍ + c ẋ + k x = F(t)``, ``x(0) = ẋ(0) = 0``, with ``m = 1 kg``, ``f_n = 2 Hz``,
``ζ = 5 %``. The load is a stationary process represented by stochastic harmonic functions
(SHF): ``F(t) = Σ_{i=1..N} A_i cos(Ω_i t + φ_i)``, built by the project's own machinery
(:class:`track.irregularity.IrregularityModel` with a custom spectrum: sub-band partition
``sub_band_edges``, amplitude rule ``A_i = √(2 G(Ω_i)/p_i(Ω_i))``), with time in place of the
track coordinate. ``G`` is a one-sided Kanai–Tajimi spectrum on ``[ω_l, ω_u] = [2, 40] rad/s``.
N = 50 (the paper's default), so a representative point lives in ``[0, 1)^100``.

Exact solution. The variance history ``σ²(t) = ∫ G(ω) |I(ω, t)|² dω`` with ``I`` the closed form
derived in :func:`_transfer_to_time` — computed by Gauss–Legendre quadrature in ω, a code path
that shares nothing with the samples (which are integrated in time by Newmark) — and its
stationary limit ``∫ G |H|² dω`` by adaptive quadrature. The reference itself is checked against
a direct quadrature of its defining integral and against Caughey & Stumpf's closed form for
white noise.

Errors are normalised by tolerances sized to the sample count: the relative standard error of
a variance estimated from n equally weighted samples is ``√((κ − 1)/n)`` (κ the kurtosis of the
response), and the GPDEE's own discretisation error is bounded by one grid cell.
"""

import math

import numpy as np
import pytest
from scipy import integrate

from fmus.newmark import Newmark
from pdem.gpdee import solve
from track.irregularity import IrregularityModel
from pdem.points import point_set
from track.psd import PowerSpectrum

# --- the oscillator ---------------------------------------------------------------------------
MASS_KG = 1.0
F_N_HZ = 2.0
ZETA = 0.05
OMEGA_N = 2.0 * np.pi * F_N_HZ
OMEGA_D = OMEGA_N * math.sqrt(1.0 - ZETA**2)

# --- the excitation: one-sided Kanai–Tajimi load spectrum on a finite band --------------------
KT_OMEGA_G = 15.0  # ground "filter" frequency [rad/s]
KT_ZETA_G = 0.6
KT_G0 = 1e-2  # [N²/(rad/s)]
OMEGA_BAND = (2.0, 40.0)  # [rad/s]; contains ω_n = 12.6 rad/s
N_COMPONENTS = 50

# --- time grid: t_n = n h --------------------------------------------------------------------
H_S = 2e-3  # Newmark step; ω_u h = 0.08, measured variance change h -> h/2 below 3e-4
T_END_S = 6.0  # 3.8 decay times 1/(ζω_n): the variance transient e^{−2ζω_n t} is down to 5e-4
N_STEPS = int(round(T_END_S / H_S))
DECIMATION = 5  # GPDEE analysis step 10 ms: ω_n Δt = 0.13 rad
T_SKIP_S = 0.5  # relative errors are compared after one natural period (σ(0) = 0)
LATE_S = 5.0  # "late in the record": the last second

N_MC = 4000
N_PDEM = 300  # the paper's GP-set size
N_GRID = 201

# Tolerances in units of the standard error of the estimate (see _standard_error). The error
# of a variance history is far from white in time: each SHF sample is a fixed sum of harmonics,
# so x_q(t)² beats slowly (neighbouring components near resonance differ by ΔΩ = 0.76 rad/s)
# and oscillates at 2ω_n with a random amplitude, and its sup over the record has a heavier
# tail than a Gaussian. Calibrated, not guessed: over 200 independent MC ensembles (n = 500,
# this problem) the sup over t ≥ T_SKIP_S of the standardised variance error had median 2.6,
# 99th percentile 3.9 and maximum 4.1 (sup of the standardised mean: 3.7 and 3.9); its rms over
# time had median 0.99 and maximum 1.49.
SUP_SE = 5.0  # a sup over the record
RMS_SE = 2.0  # an rms over the record
SINGLE_SE = 4.0  # one number, e.g. a late-record average: P(|Z| > 4) = 6e-5 for a normal Z


class KanaiTajimiSpectrum(PowerSpectrum):
    """``G(ω) = G₀ (1 + 4ζ_g² r²) / ((1 − r²)² + 4ζ_g² r²)``, ``r = ω/ω_g``.

    The Kanai–Tajimi shape (Kanai 1957; Tajimi 1960) of a filtered white noise. One-sided, in
    N²/(rad/s), so the load variance is ``∫ G dω``.
    """

    unit = "N^2/(rad/s)"

    def _evaluate(self, omega):
        r2 = (omega / KT_OMEGA_G) ** 2
        four_zr2 = 4.0 * KT_ZETA_G**2 * r2
        return KT_G0 * (1.0 + four_zr2) / ((1.0 - r2) ** 2 + four_zr2)


def _load_model() -> IrregularityModel:
    # The irregularity model with time for the track coordinate: its "wavelength" band is the
    # period band [2π/ω_u, 2π/ω_l] s. Uniform frequencies in equal sub-bands: A_i = √(2 G ΔΩ).
    return IrregularityModel(
        fields=("vertical",),
        psds={"vertical": KanaiTajimiSpectrum()},
        band=(2.0 * np.pi / OMEGA_BAND[1], 2.0 * np.pi / OMEGA_BAND[0]),
        n_components=N_COMPONENTS,
        partition="equal_omega",
        placement="omega",
        modulate=False,
    )


# --- the reference, by quadrature ------------------------------------------------------------

def _transfer_to_time(omega, t):
    """``I(ω, t) = ∫₀ᵗ h(τ) e^{−iωτ} dτ`` in closed form; ``I(ω, ∞) = H(ω)``.

    Derivation. ``h(τ) = e^{−ζω_n τ} sin(ω_d τ)/(m ω_d)`` (unit impulse response of
    ``m ẍ + c ẋ + k x = δ(t)``, e.g. Clough & Penzien, *Dynamics of Structures*, Duhamel
    integral). With ``sin(ω_d τ) = (e^{iω_d τ} − e^{−iω_d τ})/(2i)``::

        I = 1/(2i m ω_d) [∫₀ᵗ e^{s₊τ} dτ − ∫₀ᵗ e^{s₋τ} dτ],   s± = −ζω_n + i(±ω_d − ω),
          = 1/(2i m ω_d) [(e^{s₊t} − 1)/s₊ − (e^{s₋t} − 1)/s₋]   (Re s± = −ζω_n < 0, s± ≠ 0).

    As t → ∞ the exponentials vanish: ``I → (1/s₋ − 1/s₊)/(2i m ω_d) = 1/(m(ω_n² − ω² + 2iζω_nω))
    = H(ω)``, because ``s₊ − s₋ = 2iω_d`` and ``s₊ s₋ = (ζω_n + iω)² + ω_d² = ω_n² − ω² + 2iζω_nω``.

    Parameters
    ----------
    omega, t : array_like, broadcastable
        [rad/s], [s].
    """
    s_plus = -ZETA * OMEGA_N + 1j * (OMEGA_D - omega)
    s_minus = -ZETA * OMEGA_N - 1j * (OMEGA_D + omega)
    return (np.expm1(s_plus * t) / s_plus - np.expm1(s_minus * t) / s_minus) / (
        2j * MASS_KG * OMEGA_D
    )


def _receptance(omega):
    """``H(ω) = 1/(k − mω² + icω)``: the Fourier transform of h, the t → ∞ limit of ``I``."""
    return 1.0 / (MASS_KG * (OMEGA_N**2 - omega**2 + 2j * ZETA * OMEGA_N * omega))


def _variance_history(psd, band, t, panel_width=1.0, nodes=24):
    """``σ²(t) = ∫_band G(ω) |I(ω, t)|² dω`` (docs/pdem.md, benchmark 2), Gauss–Legendre in ω.

    Why: ``x(t) = ∫₀ᵗ h(τ) F(t − τ) dτ`` and ``E[F(t₁)F(t₂)] = ∫ G(ω) cos(ω(t₁ − t₂)) dω``
    (one-sided G), so ``E[x²] = ∫ G(ω) Re ∫₀ᵗ∫₀ᵗ h(τ₁)h(τ₂) e^{iω(τ₁−τ₂)} dτ₁dτ₂ dω
    = ∫ G |I|² dω``. Panels of 1 rad/s with 24 nodes resolve the resonance (half-power width
    2ζω_n = 1.26 rad/s) and the ω-oscillation of ``I`` (period 2π/t ≥ 1.05 rad/s): halving the
    panels or doubling the nodes changes σ² by < 1e-14 relative (measured).
    """
    lo, hi = band
    edges = np.linspace(lo, hi, max(1, math.ceil((hi - lo) / panel_width)) + 1)
    x, w = np.polynomial.legendre.leggauss(nodes)
    half = 0.5 * np.diff(edges)[:, None]
    omega = (0.5 * (edges[:-1] + edges[1:])[:, None] + half * x).ravel()
    weight = (half * w).ravel() * psd(omega)
    t = np.asarray(t, dtype=float)
    return weight @ np.abs(_transfer_to_time(omega[:, None], t[None, :])) ** 2


def _stationary_variance(psd, band):
    """``σ²_∞ = ∫_band G |H|² dω`` by adaptive quadrature, the resonance as a breakpoint."""
    val, _ = integrate.quad(
        lambda w: float(psd(np.asarray(w))) * abs(_receptance(w)) ** 2,
        *band, points=[OMEGA_N], limit=400, epsabs=0.0, epsrel=1e-12,
    )
    return val


# --- the samples, by time integration --------------------------------------------------------

def _components(model, points):
    """Amplitudes, frequencies, phases of every point's load: three arrays (n_points, N)."""
    row = 2  # the "vertical" row of IrregularityModel.components
    comps = [model.components(u) for u in points]
    return tuple(np.array([c[k][row] for c in comps]) for k in range(3))


def _load_history(amp, om, ph, n_steps, block=64, chunk=500):
    """``F(t_n) = Σ_i A_i cos(Ω_i n h + φ_i)``, n = 0..n_steps, shape (n_points, n_steps + 1).

    ``n = b·block + k``: ``e^{iΩ n h} = e^{iΩ b block h} e^{iΩ k h}`` (exact angle addition,
    no accumulated recurrence), so each component needs ``block + n_steps/block`` complex
    exponentials instead of ``n_steps``.
    """
    n_pts = amp.shape[0]
    n_blocks = -(-(n_steps + 1) // block)
    k = np.arange(block) * H_S
    b = np.arange(n_blocks) * (block * H_S)
    out = np.empty((n_pts, n_blocks * block))
    for s in range(0, n_pts, chunk):
        sl = slice(s, s + chunk)
        c = amp[sl] * np.exp(1j * ph[sl])  # (p, N)
        inner = np.exp(1j * om[sl][:, :, None] * k)  # (p, N, block)
        outer = np.exp(1j * om[sl][:, :, None] * b) * c[:, :, None]  # (p, N, n_blocks)
        out[sl] = np.einsum("pib,pik->pbk", outer, inner).real.reshape(outer.shape[0], -1)
    return out[:, : n_steps + 1]


def _respond(model, points):
    """Newmark (average acceleration) response from rest: displacement and velocity histories.

    Returns
    -------
    x, v : ndarray, shape (n_points, N_STEPS + 1)
    """
    load = _load_history(*_components(model, points), N_STEPS)
    n_pts = load.shape[0]
    stepper = Newmark(
        np.array([[MASS_KG]]),
        np.array([[2.0 * ZETA * OMEGA_N * MASS_KG]]),
        np.array([[OMEGA_N**2 * MASS_KG]]),
        H_S,
    )
    u = np.zeros((1, n_pts))
    v = np.zeros((1, n_pts))
    a = stepper.initial_acceleration(load[None, :, 0], u, v)
    x = np.zeros((n_pts, N_STEPS + 1))
    xd = np.zeros((n_pts, N_STEPS + 1))
    for n in range(1, N_STEPS + 1):
        stepper.step(load[None, :, n], u, v, a)
        x[:, n] = u[0]
        xd[:, n] = v[0]
    return x, xd


def _weighted_moments(x, prob):
    mean = prob @ x
    var = prob @ (x - mean) ** 2
    return mean, var


def _standard_error(kurtosis, n):
    """Relative standard errors of a variance and of a std from n equally weighted samples.

    ``Var(x̄²)/σ⁴ = (κ − 1)/n`` for the mean of x² (κ = E[x⁴]/σ⁴); the std's relative error is
    half the variance's (delta method).
    """
    se_var = math.sqrt((kurtosis - 1.0) / n)
    return se_var, 0.5 * se_var


# --- shared, computed once -------------------------------------------------------------------

@pytest.fixture(scope="module")
def bench():
    model = _load_model()
    psd = model.psds["vertical"]
    band = model.omega_band
    t = np.arange(N_STEPS + 1) * H_S
    out = {
        "model": model,
        "t": t,
        "sigma2": _variance_history(psd, band, t),
        "sigma2_inf": _stationary_variance(psd, band),
    }
    for name, n in (("mc", N_MC), ("gp", N_PDEM), ("sobol", N_PDEM)):
        pts, prob = point_set(name, n, model.n_dim, rng=20160)
        x, v = _respond(model, pts)
        out[name] = (x, v, prob)
    x_mc, _, p_mc = out["mc"]
    mean, var = _weighted_moments(x_mc, p_mc)
    late = t >= T_SKIP_S
    # κ of the response, from the large MC ensemble (SHF responses: measured 2.73, below the
    # Gaussian 3 since a finite-N SHF is not Gaussian).
    out["kurtosis"] = float(np.median((p_mc @ (x_mc - mean) ** 4)[late] / var[late] ** 2))
    return out


# --- the reference is right ------------------------------------------------------------------

@pytest.mark.parametrize(
    "omega, t", [(3.0, 0.7), (OMEGA_N, 2.0), (OMEGA_D + 0.4, 5.5), (37.0, 6.0)]
)
def test_closed_form_inner_integral_equals_direct_quadrature(omega, t):
    def h(tau):  # impulse response, as in _transfer_to_time's docstring
        return np.exp(-ZETA * OMEGA_N * tau) * np.sin(OMEGA_D * tau) / (MASS_KG * OMEGA_D)

    # QUADPACK's QAWO, made for oscillatory weights cos(ωτ), sin(ωτ)
    opts = dict(wvar=omega, limit=400, epsabs=0.0, epsrel=1e-12)
    re = integrate.quad(h, 0.0, t, weight="cos", **opts)[0]
    im = -integrate.quad(h, 0.0, t, weight="sin", **opts)[0]
    np.testing.assert_allclose(_transfer_to_time(omega, t), re + 1j * im, rtol=1e-9)
    # and its t → ∞ limit is the receptance
    np.testing.assert_allclose(_transfer_to_time(omega, 1e3), _receptance(omega), rtol=1e-12)


def test_variance_history_reproduces_caughey_stumpf_for_white_noise():
    # White load G ≡ G₀ on [0, ∞): σ²(t) = πG₀/(4ζω_n³m²) {1 − e^{−2ζω_n t}[1 + (ζω_n/ω_d)
    # sin(2ω_d t) + 2(ζω_n/ω_d)² sin²(ω_d t)]} (Caughey & Stumpf 1961, J. Appl. Mech. 28:563;
    # equal to πG₀∫₀ᵗh² — checked by quad to 1e-16). The band is truncated at ω_max = 2000 rad/s;
    # the dropped tail is, to leading order, ∫_ω_max^∞ G₀ h(t)²/ω² dω = G₀ h(t)²/ω_max (for
    # ω ≫ ω_n, 1/t, integration by parts gives I ≈ i h(t) e^{−iωt}/ω since h(0) = 0), added back
    # here; what is left (O(ω_max⁻³)) is below 1e-6 relative (measured 8e-7 at t = 0.05 s).
    g0 = 2.5e-3
    omega_max = 2000.0

    def white(w):
        return np.full_like(np.asarray(w, dtype=float), g0)

    t = np.array([0.05, 0.3, 1.0, 2.5, 6.0])
    r = ZETA * OMEGA_N / OMEGA_D
    exact = (np.pi * g0 / (4.0 * ZETA * OMEGA_N**3 * MASS_KG**2)) * (
        1.0 - np.exp(-2.0 * ZETA * OMEGA_N * t)
        * (1.0 + r * np.sin(2.0 * OMEGA_D * t) + 2.0 * r * r * np.sin(OMEGA_D * t) ** 2)
    )
    h_t = np.exp(-ZETA * OMEGA_N * t) * np.sin(OMEGA_D * t) / (MASS_KG * OMEGA_D)
    got = _variance_history(white, (0.0, omega_max), t) + g0 * h_t**2 / omega_max
    np.testing.assert_allclose(got, exact, rtol=1e-5)


def test_samples_use_the_library_shf_load():
    # The vectorised load sum equals HarmonicIrregularity.evaluate of the same point, so the
    # ensemble below really is the project's SHF process.
    model = _load_model()
    pts, _ = point_set("gp", 3, model.n_dim)
    t = np.arange(N_STEPS + 1) * H_S
    ours = _load_history(*_components(model, pts), N_STEPS)
    for u, row in zip(pts, ours):
        lib = model.sample(u).evaluate(t)[0][2]
        np.testing.assert_allclose(row, lib, rtol=0, atol=1e-12 * np.abs(lib).max())


# --- check (1): the SHF ensemble reproduces σ²(t) --------------------------------------------

def test_monte_carlo_ensemble_reproduces_variance_history(bench):
    x, _, prob = bench["mc"]
    t, sigma2 = bench["t"], bench["sigma2"]
    mean, var = _weighted_moments(x, prob)
    k = t >= T_SKIP_S
    se_var, _ = _standard_error(bench["kurtosis"], N_MC)  # 2.1 % at N_MC = 4000
    err = var[k] / sigma2[k] - 1.0
    assert np.max(np.abs(err)) / se_var < SUP_SE
    assert np.sqrt(np.mean(err**2)) / se_var < RMS_SE
    # the ensemble mean is zero (uniform phases): SE of a mean is σ/√n
    assert np.max(np.abs(mean[k]) / np.sqrt(sigma2[k])) * math.sqrt(N_MC) < SUP_SE


@pytest.mark.parametrize("name", ["gp", "sobol"])
def test_point_set_error_no_worse_than_monte_carlo(bench, name):
    # The point-set error: the weighted sample variance of the n_pt deterministic runs (what the
    # GPDEE density's moments converge to as Δx → 0) against σ²(t). A representative point set
    # must be at least as good as Monte Carlo of the same size, i.e. within the MC tolerances.
    # Measured at n = 300: GP rms 0.95 SE, sup 2.7 SE (std sup error 9.9 %); Sobol rms 0.68 SE,
    # sup 1.7 SE (6.6 %); an MC set of 4000 (check 1): rms 1.36 SE, sup 4.1 SE (8.4 %).
    x, _, prob = bench[name]
    t, sigma2 = bench["t"], bench["sigma2"]
    _, var = _weighted_moments(x, prob)
    k = t >= T_SKIP_S
    se_var, _ = _standard_error(bench["kurtosis"], N_PDEM)  # 7.6 % at n = 300
    err = var[k] / sigma2[k] - 1.0
    sup, rms = np.max(np.abs(err)) / se_var, np.sqrt(np.mean(err**2)) / se_var
    assert sup < SUP_SE
    assert rms < RMS_SE
    # …and against Monte Carlo of the same size, not only its standard error: the MC-4000
    # ensemble (iid points) split into 13 disjoint ensembles of 300, no extra runs. Measured:
    # MC-300 rms 0.86–1.30 SE (median 1.07, upper quartile 1.25), sup 2.08–3.64 SE (median
    # 2.77, upper quartile 2.90); GP rms 0.95, sup 2.73 (7th of 14: a typical MC-300); Sobol
    # rms 0.68, sup 1.68 (below every MC-300 ensemble). The claim tested: GP at or below the
    # upper quartile of MC-300 (margins 24 % rms, 6 % sup), Sobol at or below the MC-300 median
    # (margins 36 % rms, 39 % sup).
    x_mc, _, _ = bench["mc"]
    mc = []
    for j in range(x_mc.shape[0] // N_PDEM):
        block = x_mc[j * N_PDEM:(j + 1) * N_PDEM]
        _, var_mc = _weighted_moments(block, np.full(N_PDEM, 1.0 / N_PDEM))
        e = var_mc[k] / sigma2[k] - 1.0
        mc.append((np.max(np.abs(e)) / se_var, np.sqrt(np.mean(e**2)) / se_var))
    mc_sup, mc_rms = np.array(mc).T
    assert mc_sup.size == 13
    quantile = 0.5 if name == "sobol" else 0.75
    assert rms <= np.quantile(mc_rms, quantile)
    assert sup <= np.quantile(mc_sup, quantile)


# --- check (2): PDEM with the GP set ---------------------------------------------------------

@pytest.fixture(scope="module")
def pdem_gp(bench):
    x, v, prob = bench["gp"]
    t = bench["t"]
    sl = slice(None, None, DECIMATION)
    return solve(x[:, sl], v[:, sl], t[sl], prob, n_grid=N_GRID)


def test_pdem_gp_density_std_matches_variance_history(bench, pdem_gp):
    res = pdem_gp
    x, _, prob = bench["gp"]
    sl = slice(None, None, DECIMATION)
    sigma = np.sqrt(bench["sigma2"][sl])
    k = res.times >= T_SKIP_S
    _, sample_var = _weighted_moments(x[:, sl], prob)
    # Error budget. |σ_PDEM − σ| ≤ |σ_PDEM − σ_w| + |σ_w − σ|, σ_w the weighted sample std:
    # - GPDEE discretisation |σ_PDEM − σ_w|: numerical spread and front smearing of order one
    #   cell; allow Δx (measured 0.19 Δx = 0.008 σ_∞ at 201 nodes, 0.13 Δx at 301 nodes);
    # - point-set error |σ_w − σ|: within the MC-equivalent std tolerance (previous test).
    # Tolerance: SUP_SE (RMS_SE) relative std standard errors of σ(t), plus Δx.
    assert np.max(np.abs(res.std - np.sqrt(sample_var))[k]) < res.dx
    _, se_std = _standard_error(bench["kurtosis"], N_PDEM)  # 3.8 % at n = 300
    err = np.abs(res.std - sigma)[k]
    assert np.max(err / (SUP_SE * se_std * sigma[k] + res.dx)) < 1.0
    assert np.sqrt(np.mean(err**2)) < RMS_SE * se_std * np.sqrt(np.mean(sigma[k] ** 2)) + res.dx
    # the density's mean ≈ 0: SE of a weighted mean σ/√n, plus a cell
    assert np.max(np.abs(res.mean[k]) / (SUP_SE * sigma[k] / math.sqrt(N_PDEM) + res.dx)) < 1.0


def test_pdem_gp_density_is_a_density(pdem_gp):
    res = pdem_gp
    assert res.pdf.min() >= -1e-12
    np.testing.assert_allclose(res.pdf.sum(axis=1) * res.dx + res.absorbed, 1.0, atol=1e-12)
    assert np.max(np.abs(res.absorbed)) < 1e-9  # the default grid spans every sample
    # it spreads from the initial delta at rest: σ(0) = 0 to σ_∞
    assert res.std[0] < res.dx


# --- check (3): the stationary limit is reached late in the record ---------------------------

def test_stationary_limit_reached_late_in_record(bench, pdem_gp):
    t, sigma2, s2_inf = bench["t"], bench["sigma2"], bench["sigma2_inf"]
    late = t >= LATE_S
    # Reference: the transient decays like e^{−2ζω_n t} (Caughey & Stumpf): ≤ 1.9e-3 at 5 s,
    # while after one second the response is still building up (white noise: 0.72 σ²_∞).
    assert np.max(np.abs(sigma2[late] / s2_inf - 1.0)) < 3e-3
    assert sigma2[np.searchsorted(t, 1.0)] / s2_inf < 0.8
    # The samples: the late-record mean of the MC and PDEM variances approaches σ²_∞; a time
    # average's standard error is at most the pointwise one.
    x, _, prob = bench["mc"]
    _, var = _weighted_moments(x, prob)
    se_var, _ = _standard_error(bench["kurtosis"], N_MC)
    assert abs(np.mean(var[late]) / s2_inf - 1.0) < SINGLE_SE * se_var
    res = pdem_gp
    late_a = res.times >= LATE_S
    _, se_std = _standard_error(bench["kurtosis"], N_PDEM)
    sigma_inf = math.sqrt(s2_inf)
    rms_late = math.sqrt(np.mean(res.std[late_a] ** 2))
    assert abs(rms_late - sigma_inf) < SINGLE_SE * se_std * sigma_inf + res.dx
