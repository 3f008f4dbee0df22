"""The bridge kernel against closed-form beam solutions (in-process tier).

Reference numbers come from formulas written beside each test (Euler–Bernoulli and Saint-Venant
beam theory, Frýba's moving-force solution, Rayleigh's quotient), not from the code under test.
"""

import numpy as np
import pytest

from fmus.bridge.kernel import OFF_BRIDGE_X, BridgeKernel, BridgeParams

P0 = BridgeParams()  # Table 1 of the paper
L = P0.span_length


@pytest.fixture(scope="module")
def full_fe():
    return BridgeKernel(BridgeParams(n_spans=1, n_modes=0), n_contacts=1)


@pytest.fixture(scope="module")
def modal():
    return BridgeKernel(BridgeParams(n_spans=1), n_contacts=1)


def static(kernel, x, Fy=0.0, Mx=0.0, Fz=0.0):
    """Static solution ``K q = Σ R^T f`` and the rows at ``x`` (loads as the kernel receives them)."""
    _, _, K = kernel.matrices()
    r = kernel.contact_rows([x])
    q = np.linalg.solve(K, Fy * r.y[0] + Mx * r.roll[0] - Fz * r.z[0])
    return q, r


# ------------------------------------------------------------------ natural frequencies


@pytest.mark.parametrize("n", [1, 2, 3])
def test_bending_frequencies_match_euler_bernoulli(full_fe, n):
    # f_n = (nπ/L)² √(EI/m) / 2π for a simply supported Euler–Bernoulli beam.
    modes = full_fe.modes()
    for kind, EI in (("vertical", P0.EI_y), ("lateral", P0.EI_z)):
        exact = (n * np.pi / L) ** 2 * np.sqrt(EI / P0.m) / (2 * np.pi)
        # Hermite elements converge as h⁴: 20 elements are within 1e-4 up to n = 3.
        assert modes.of_kind(kind)[n - 1] == pytest.approx(exact, rel=1e-4)


def test_first_vertical_frequency_is_table_1_value_not_5_12_hz(full_fe):
    # (π/2L²) √(EI_y/m) = 6.325 Hz from Table 1 (docs/model.md); the paper's text says 5.12 Hz.
    f1 = full_fe.modes().of_kind("vertical")[0]
    assert f1 == pytest.approx(np.pi / (2 * L**2) * np.sqrt(P0.EI_y / P0.m), rel=1e-5)
    assert abs(f1 - 5.12) > 1.0


@pytest.mark.parametrize("n", [1, 2, 3])
def test_torsional_frequencies(full_fe, n):
    # Continuum: f_n = (n / 2L) √(GI_t / (ρ I_0)) (twist held at both ends).
    c = np.sqrt(P0.GI_t / (P0.rho * P0.I_0))
    f = full_fe.modes().of_kind("torsional")[n - 1]
    # Linear elements with consistent mass overestimate ω by about (nπ/N)²/24 (< 1 % here)…
    assert f == pytest.approx(n * c / (2 * L), rel=1e-2)
    # …and match the exact discrete chain: ω² = (6 c²/h²)(1 − cos kh)/(2 + cos kh), kh = nπ/N.
    h = L / P0.n_elements
    kh = n * np.pi / P0.n_elements
    omega = np.sqrt(6 * c**2 / h**2 * (1 - np.cos(kh)) / (2 + np.cos(kh)))
    assert f == pytest.approx(omega / (2 * np.pi), rel=1e-9)


def test_axial_frequency_and_mode_types(full_fe):
    # Axial bar fixed–free: f_1 = (1/4L) √(E/ρ) (EA / m = E/ρ with A = m/ρ).
    modes = full_fe.modes()
    assert modes.of_kind("axial")[0] == pytest.approx(np.sqrt(P0.E / P0.rho) / (4 * L), rel=1e-3)
    assert modes.kinds[:3] == ("vertical", "torsional", "lateral")  # 6.3, 17.1, 17.7 Hz
    assert np.all(modes.shares.max(axis=0) > 0.999)  # the four families do not mix


def test_modal_basis_leaves_out_axial_modes(modal, full_fe):
    assert "axial" not in modal.mode_kinds
    kept = full_fe.modes().frequencies_hz[[k != "axial" for k in full_fe.modes().kinds]]
    np.testing.assert_allclose(modal.mode_frequencies_hz, kept[: P0.n_modes], rtol=1e-10)


# ------------------------------------------------------------------ statics


def test_static_midspan_deflection_full_fe(full_fe):
    # δ = P L³ / (48 EI), exact at a node for cubic Hermite elements.
    P = 1.0e5
    q, _ = static(full_fe, L / 2, Fz=P)
    mon = full_fe.monitor_rows()
    assert mon.z[0] @ q == pytest.approx(-P * L**3 / (48 * P0.EI_y), rel=1e-9)
    q, _ = static(full_fe, L / 2, Fy=P)
    assert mon.y[0] @ q == pytest.approx(P * L**3 / (48 * P0.EI_z), rel=1e-9)


def test_static_midspan_deflection_modal(modal):
    # The same with the default modes: the truncated tail Σ_{n≥9, odd} n⁻⁴ is below 3e-4.
    P = 1.0e5
    q, _ = static(modal, L / 2, Fz=P)
    assert modal.monitor_rows().z[0] @ q == pytest.approx(-P * L**3 / (48 * P0.EI_y), rel=1e-3)


def test_eccentric_vertical_load_adds_torsion_at_the_rail(full_fe):
    # Rail (track centre, lever e) under a wheel load P at mid-span:
    # z_w = −P L³/(48 EI_y) − e² P L / (4 GI_t)  (twist θ = T L / (4 GI_t), T = −e P).
    P = 1.0e5
    q, r = static(full_fe, L / 2, Fz=P)
    rail = r.z[0] @ q
    assert rail == pytest.approx(-P * L**3 / (48 * P0.EI_y) - P0.e**2 * P * L / (4 * P0.GI_t), rel=1e-9)
    assert full_fe.monitor_rows().roll[0] @ q == pytest.approx(-P0.e * P * L / (4 * P0.GI_t), rel=1e-9)


def test_lateral_load_at_wheelset_height_twists_the_deck(full_fe):
    # M_θ = −h4 Fy (design.md): θ = −h4 Fy L / (4 GI_t); the wheelset sees y_w = Y − h4 θ.
    Fy = 5.0e4
    q, r = static(full_fe, L / 2, Fy=Fy)
    theta = -P0.h4 * Fy * L / (4 * P0.GI_t)
    assert r.roll[0] @ q == pytest.approx(theta, rel=1e-9)
    assert r.y[0] @ q == pytest.approx(Fy * L**3 / (48 * P0.EI_z) - P0.h4 * theta, rel=1e-9)


def test_contact_off_the_bridge_is_rigid_ground():
    k = BridgeKernel(BridgeParams(), n_contacts=3)
    rows = k.contact_rows([-0.5, 3 * L + 0.5, 40.0])
    for r in rows:
        assert not r[:2].any()
        assert r[2].any()
    k.set_contacts(np.array([-0.5, 3 * L + 0.5, OFF_BRIDGE_X]))
    k.step(np.full(3, 1e4), np.full(3, 1e4), np.full(3, 1e5), np.full(3, 2e3), np.full(3, 1e3))
    assert not k.get_state().any()
    assert not k.contact_motion().any()


def test_contact_motion_is_feedthrough_of_positions():
    k = BridgeKernel(BridgeParams(), n_contacts=1)
    k.set_contacts(np.array([16.0]))
    for _ in range(20):
        k.step([0.0], [0.0], [1e5], [0.0], [0.0])
    at_16 = k.contact_motion()[2, 0]
    k.set_contacts(np.array([4.0]))  # no step in between
    at_4 = k.contact_motion()[2, 0]
    q = k.get_state()[0]
    assert at_4 == pytest.approx(k.contact_rows([4.0]).z[0] @ q, rel=1e-12)
    assert at_16 == pytest.approx(k.contact_rows([16.0]).z[0] @ q, rel=1e-12)
    assert abs(at_4) < 0.6 * abs(at_16)


# ------------------------------------------------------------------ dynamics


def fryba_midspan(t, v, P, n_terms=60):
    """Mid-span deflection (positive down) of a simply supported beam under a force P moving at v.

    Frýba, *Vibration of solids and structures under moving loads* (1972), ch. 1, undamped case;
    derived here from modal superposition with modal mass mL/2 and modal force P sin(ϖ_n t):
    w = Σ (2P / mL) / (ω_n² − ϖ_n²) [sin ϖ_n t − (ϖ_n/ω_n) sin ω_n t] sin(nπ/2), ϖ_n = nπv/L.
    """
    n = np.arange(1, n_terms + 1)[:, None]
    om = (n * np.pi / L) ** 2 * np.sqrt(P0.EI_y / P0.m)
    vom = n * np.pi * v / L
    q = 2 * P / (P0.m * L) / (om**2 - vom**2) * (np.sin(vom * t) - vom / om * np.sin(om * t))
    return (q * np.sin(n * np.pi / 2)).sum(axis=0)


@pytest.mark.parametrize("n_modes", [0, P0.n_modes])
def test_moving_force_against_fryba(n_modes):
    v, P, h = 50.0, 1.0e5, 2.5e-4
    k = BridgeKernel(
        BridgeParams(n_spans=1, n_modes=n_modes, damping_ratio=0.0, e=0.0, h4=0.0), n_contacts=1, h=h
    )
    n_steps = int(round(L / v / h))
    z = np.empty(n_steps)
    for i in range(n_steps):
        k.set_contacts(np.array([v * (i + 1) * h]))
        k.step([0.0], [0.0], [P], [0.0], [0.0])
        z[i] = k.monitors()[0, 0]
    t = h * np.arange(1, n_steps + 1)
    exact = -fryba_midspan(t, v, P)
    static_deflection = P * L**3 / (48 * P0.EI_y)
    picks = [n_steps // 4, n_steps // 2, 3 * n_steps // 4, n_steps - 1]
    # Newmark at h = 0.25 ms and 20 elements: 0.2 % of the static deflection.
    np.testing.assert_allclose(z[picks], exact[picks], atol=2e-3 * static_deflection)


def train_passage(n_modes, n_steps=700, h=1e-3):
    """Four wheelsets with mass and roll inertia crossing one span at 60 m/s, dynamic loads."""
    k = BridgeKernel(BridgeParams(n_spans=1, n_modes=n_modes), n_contacts=4, h=h)
    offsets = np.array([0.0, 2.5, 17.375, 19.875])
    out = np.empty((n_steps, 5))
    acc = np.empty((n_steps, 4))
    for i in range(n_steps):
        t = (i + 1) * h
        k.set_contacts(60.0 * t - offsets)
        Fz = 1.2e5 * (1 + 0.1 * np.sin(2 * np.pi * 23.0 * t + offsets))
        k.step(np.full(4, 5e3), np.full(4, 1e3), Fz, np.full(4, 2000.0), np.full(4, 1200.0))
        out[i] = k.monitors()[0]
        acc[i] = k.contact_motion()[8]
    return out, acc


def test_modal_default_agrees_with_full_fe_on_a_passage():
    ref, ref_acc = train_passage(0)
    mod, mod_acc = train_passage(P0.n_modes)
    peak = np.abs(ref).max(axis=0)
    err = np.abs(mod - ref).max(axis=0) / peak
    # Measured with 32 modes (README): z 7e-5, az 2.2 %, y 4e-4, roll 4e-6, contact az 1.7 %
    # (24 modes: az 4.7 %, contact az 12 %). The lateral acceleration (peak 0.004 m/s²)
    # converges slowest (12 %) and is not asserted here.
    assert err[0] < 1e-3  # mid-span z
    assert err[1] < 3e-2  # mid-span az
    assert err[2] < 1e-3  # mid-span y
    assert err[4] < 1e-4  # mid-span roll
    assert np.abs(mod_acc - ref_acc).max() < 2.5e-2 * np.abs(ref_acc).max()  # contact az


def test_rayleigh_damping_hits_the_two_vertical_modes(full_fe):
    # ζ from the eigenvalues of the first-order system of the full FE span: ζ = −Re λ / |λ|.
    M, C, K = full_fe.matrices()
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    f_damped = np.abs(lam) / (2 * np.pi)
    zeta = -lam.real / np.abs(lam)
    vertical = full_fe.modes().of_kind("vertical")
    for f in vertical[:2]:
        i = np.argmin(np.abs(f_damped - f))
        assert zeta[i] == pytest.approx(P0.damping_ratio, rel=1e-6)
    # Between the targets Rayleigh damping is lower (at the lateral 17.7 Hz mode).
    i = np.argmin(np.abs(f_damped - full_fe.modes().of_kind("lateral")[0]))
    assert zeta[i] < 0.9 * P0.damping_ratio


def test_modal_damping_matches(modal):
    _, C, K = modal.matrices()
    zeta = np.diag(C) / (2 * np.sqrt(np.diag(K)))
    first_two = [i for i, k in enumerate(modal.mode_kinds) if k == "vertical"][:2]
    np.testing.assert_allclose(zeta[first_two], P0.damping_ratio, rtol=1e-10)


def peak_frequency(series, h, band):
    """Frequency [Hz] of the largest spectral peak of ``series`` inside ``band`` (Hann window,
    16× zero padding, parabolic interpolation of the log magnitude)."""
    n = series.size
    spectrum = np.abs(np.fft.rfft(series * np.hanning(n), 16 * n))
    freq = np.fft.rfftfreq(16 * n, h)
    inside = np.flatnonzero((freq > band[0]) & (freq < band[1]))
    i = inside[np.argmax(spectrum[inside])]
    a, b, c = np.log(spectrum[i - 1 : i + 2])
    return freq[i] + 0.5 * (a - c) / (a - 2 * b + c) * (freq[1] - freq[0])


def test_contact_mass_lowers_the_first_vertical_frequency():
    # Rayleigh quotient with the sine mode: f ≈ f₁ / √(1 + 2M/(mL)) for a point mass M at
    # mid-span (an upper bound, accurate to O((M/mL)²)).
    params = BridgeParams(n_spans=1, damping_ratio=0.0, e=0.0, h4=0.0)
    mass = 0.1 * P0.m * L
    series, f1 = free_vibration(params, load=(0.0, 0.0, 1e6), mass=mass, inertia=0.0, column=0)
    expected = f1 / np.sqrt(1 + 2 * mass / (P0.m * L))
    measured = peak_frequency(series, 2.5e-4, (0.5 * f1, 1.05 * f1))
    # The spectral peak of a 2 s record is located to about 0.1 %; the mass lowers f₁ by 8.7 %.
    assert measured == pytest.approx(expected, rel=2e-3)
    assert measured < 0.95 * f1


def test_contact_roll_inertia_lowers_the_first_torsional_frequency():
    # Exact continuum: a shaft of torsional mass ρI₀ fixed in twist at both ends with a point
    # inertia J at mid-span; the symmetric mode θ = sin(βx) on the left half satisfies
    # 2 GI_t θ'(L/2) = J ω² θ(L/2), i.e. cot(u) = (J / (ρ I_0 L)) u with u = βL/2.
    import scipy.optimize

    params = BridgeParams(n_spans=1, damping_ratio=0.0, e=0.0, h4=0.0)
    inertia = 0.1 * P0.rho * P0.I_0 * L
    series, f1 = free_vibration(params, load=(0.0, 1e6, 0.0), mass=0.0, inertia=inertia, column=4)
    r = inertia / (P0.rho * P0.I_0 * L)
    u = scipy.optimize.brentq(lambda u: np.cos(u) - r * u * np.sin(u), 1e-6, np.pi / 2)
    c = np.sqrt(P0.GI_t / (P0.rho * P0.I_0))
    exact = c * (2 * u / L) / (2 * np.pi)
    measured = peak_frequency(series, 2.5e-4, (0.5 * f1, 1.05 * f1))
    # Linear elements put the torsional frequencies 0.1 % high (test_torsional_frequencies).
    assert measured == pytest.approx(exact, rel=3e-3)
    assert measured < 0.95 * f1


def free_vibration(params, load, mass, inertia, column, h=2.5e-4, duration=2.0):
    """Mid-span monitor ``column`` after an impulse at mid-span, with mass/inertia riding there."""
    k = BridgeKernel(params, n_contacts=1, h=h)
    k.set_contacts(np.array([L / 2]))
    kind = "vertical" if column == 0 else "torsional"
    series = np.empty(int(duration / h))
    quiet = ([0.0], [0.0], [0.0])
    for i in range(series.size):
        k.step(*(([f] for f in load) if i == 0 else quiet), [mass], [inertia])
        series[i] = k.monitors()[0, column]
    return series, k.modes().of_kind(kind)[0]


def test_state_round_trip_repeats_a_step():
    k = BridgeKernel(BridgeParams(), n_contacts=2)
    args = ([1e4, 0.0], [0.0, 1e3], [1e5, 1e5], [2e3, 2e3], [1e3, 1e3])
    k.set_contacts(np.array([10.0, 50.0]))
    for _ in range(5):
        k.step(*args)
    saved = k.get_state()
    k.step(*args)
    first = k.get_state()
    k.set_state(saved)
    k.step(*args)
    np.testing.assert_array_equal(k.get_state(), first)
    k.reset()
    assert not k.get_state().any()


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"EI_y": 0.0}, "EI_y must be positive, got 0 N·m²"),
        ({"m": -1.0}, "m must be positive, got -1 kg/m"),
        ({"n_spans": 2.5}, "n_spans must be an integer, got 2.5"),
        ({"n_elements": 1}, "n_elements must be an integer >= 2"),
        ({"damping_ratio": 1.5}, "damping_ratio must be in [0, 1)"),
        ({"e": float("nan")}, "e must be finite"),
    ],
)
def test_bad_parameters_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace(")", r"\)")):
        BridgeParams(**kwargs)


@pytest.mark.parametrize("n_elements", [2, 3, 7, 20])
def test_n_modes_bound_is_the_counted_non_axial_modes(n_elements):
    # Count the families of the full FE eigen-analysis: BridgeParams' closed-form bound 5n − 1
    # (beam.n_non_axial_modes) must be exactly the number of non-axial modes found.
    kinds = BridgeKernel(BridgeParams(n_elements=n_elements, n_modes=0), n_contacts=1).modes().kinds
    counted = sum(1 for k in kinds if k != "axial")
    assert counted == 5 * n_elements - 1
    BridgeKernel(BridgeParams(n_elements=n_elements, n_modes=counted), n_contacts=1)
    with pytest.raises(ValueError, match=rf"n_modes must be at most {counted} \(the non-axial modes "
                                         rf"of a span with n_elements={n_elements}\), got {counted + 1}"):
        BridgeParams(n_elements=n_elements, n_modes=counted + 1)


def test_too_many_modes_and_bad_positions_are_rejected():
    with pytest.raises(ValueError, match="n_modes must be at most 99"):
        BridgeParams(n_modes=500)
    k = BridgeKernel(BridgeParams(), n_contacts=2)
    with pytest.raises(ValueError, match="contact position x must be finite"):
        k.set_contacts(np.array([1.0, np.inf]))
