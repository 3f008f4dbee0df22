"""The 15-DOF car kernel against references it did not compute.

References: the paper's Table 2 and Eq. (4b), (7); closed-form uncoupled frequency estimates;
a vertical bounce–pitch model of body + two bogies written here by hand; Hooke's law and rigid-body
kinematics.
"""

import math

import numpy as np
import pytest

from fmus.vehicle.kernel import VehicleModel
from fmus.vehicle.matrices import vehicle_matrices
from fmus.vehicle.modes import eigen
from fmus.vehicle.params import TRACTOR, TRAILER

PRESETS = pytest.mark.parametrize("params", [TRACTOR, TRAILER], ids=["tractor", "trailer"])


def full_stiffness(m):
    """The 27 × 27 stiffness of (x, u_w) reassembled from the partitions."""
    return np.block([[m.K, m.K_vw], [m.K_vw.T, m.K_ww]])


def full_damping(m):
    return np.block([[m.C, m.C_vw], [m.C_vw.T, m.C_ww]])


def rigid_motion(p, Y, Z, roll, pitch, yaw):
    """(x, u_w) of every body moved rigidly with the car about the body's centre of gravity.

    Small rotations ω = (roll, pitch, yaw) about x, y, z (right-hand rule); a body centre at
    (x_b, 0, z_b) moves by u + ω × r: δy = Y + yaw x_b − roll z_b, δz = Z − pitch x_b.
    Positions from Table 2's geometry: bogies at x = ±s, 0.8 + h2 below the body's CG; wheelsets
    d before/behind their bogie, a further h3 below.
    """
    z_t = -(p.h1 + p.h2)
    z_w = z_t - p.h3
    x = []
    for x_b, z_b in ((0.0, 0.0), (p.s, z_t), (-p.s, z_t)):
        x += [Y + yaw * x_b - roll * z_b, roll, yaw, Z - pitch * x_b, pitch]
    u = []
    for x_b in (p.s + p.d, p.s - p.d, -p.s + p.d, -p.s - p.d):
        u += [Y + yaw * x_b - roll * z_w, roll, Z - pitch * x_b]
    return np.array(x), np.array(u)


# ---- parameters -----------------------------------------------------------------------------------


def test_presets_read_table_2_stiffness_as_n_per_m():
    # docs/model.md: primary vertical 1.04e6 N/m per side (tractor), damping 5e4 N s/m as printed.
    assert TRACTOR.k1z == 1.04e6 and TRACTOR.c1z == 5.0e4
    assert TRAILER.k1z == 7.0e5 and TRAILER.k2y == 5.6e5
    # Table 2: roll of body 115 000 / 100 000, bogie roll 3200 / 2400, h3 = -0.05 / 0.10.
    assert (TRACTOR.J_cx, TRAILER.J_cx, TRACTOR.J_tx, TRAILER.J_tx) == (115e3, 100e3, 3200, 2400)
    assert (TRACTOR.h3, TRAILER.h3) == (-0.05, 0.10)


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("k1z", -3.0, "k1z must be positive, got -3.0 N/m"),
        ("m_c", 0.0, "m_c must be positive, got 0.0 kg"),
        ("c2y", -1.0, "c2y must be non-negative, got -1.0 N s/m"),
        ("J_ty", math.nan, "J_ty must be finite, got nan kg m^2"),
        ("h2", math.inf, "h2 must be finite, got inf m"),
    ],
)
def test_invalid_parameters_are_rejected_by_name(name, value, message):
    with pytest.raises(ValueError, match=message.replace("^", r"\^")):
        TRAILER.replace(**{name: value})


# ---- matrices -------------------------------------------------------------------------------------


@PRESETS
def test_stiffness_and_damping_are_symmetric(params):
    m = vehicle_matrices(params)
    for mat in (full_stiffness(m), full_damping(m), m.M):
        assert np.array_equal(mat, mat.T)


@PRESETS
def test_rigid_motion_produces_no_suspension_force(params):
    m = vehicle_matrices(params)
    K, C = full_stiffness(m), full_damping(m)
    scale = np.abs(K).max()
    for dof in range(5):
        amplitudes = np.zeros(5)
        amplitudes[dof] = 1e-2
        x, u = rigid_motion(params, *amplitudes)
        q = np.concatenate([x, u])
        assert np.abs(K @ q).max() < 1e-12 * scale
        assert np.abs(C @ q).max() < 1e-12 * np.abs(C).max()
        # and the wheel loads stay static
        F, F_s = m.forces(x, x, u, u, np.zeros(12))
        np.testing.assert_allclose(F_s, m.f_static, rtol=0, atol=1e-9 * scale)


def bogie_mechanism(p, bogie, motion):
    """A bogie yawing or pitching rigidly with its two wheelsets, the body at rest.

    The secondary springs act at the pivot (x = 0 of the bogie), so they resist neither; the
    paper's model has no longitudinal secondary suspension or yaw damper.
    """
    x = np.zeros(15)
    u = np.zeros(12)
    angle = 1e-2
    x[5 * bogie + (2 if motion == "yaw" else 4)] = angle
    for k in (2 * bogie - 2, 2 * bogie - 1):
        dx = p.d if k % 2 == 0 else -p.d
        if motion == "yaw":
            u[3 * k] = angle * dx  # δy = ψ x
        else:
            u[3 * k + 2] = -angle * dx  # δz = −φ x
    return np.concatenate([x, u])


@PRESETS
def test_free_motions_are_the_rigid_car_and_the_bogie_mechanisms(params):
    # 5 rigid motions of the car (x is not a DOF) + yaw and pitch of each bogie with its wheelsets.
    K = full_stiffness(vehicle_matrices(params))
    for bogie in (1, 2):
        for motion in ("yaw", "pitch"):
            q = bogie_mechanism(params, bogie, motion)
            assert np.abs(K @ q).max() < 1e-12 * np.abs(K).max()
    eig = np.linalg.eigvalsh(K)
    assert np.sum(eig < 1e-9 * eig.max()) == 9
    # with the wheelsets held on the track, the car is fully restrained
    assert np.linalg.eigvalsh(vehicle_matrices(params).K).min() > 0


@PRESETS
def test_excitation_matches_paper_eq_4b(params):
    """−K_vw u_w on the bogies against the paper's Eq. (4b), one spring per side (factor 2).

    Eq. (4b) gives the bogie forces from wheelset m (+ for the leading one) as
    (2k1y Y, 2k1z d1² θ − h3 2k1y Y, ±d 2k1y Y, 2k1z Z, ±d 2k1z Z) in the paper's signs. Ours
    follow the right-hand rule with h3 the height of the bogie above the wheelset: the lateral
    spring acts h3 *below* the bogie centre, giving +h3 2k1y Y in roll, and a pitch φ > 0 lowers
    the front, flipping the pitch row. The body row is zero (Eq. 4a).
    """
    p = params
    m = vehicle_matrices(p)
    G = -m.K_vw
    for k in range(4):
        j = 0 if k < 2 else 1
        lead = 1.0 if k % 2 == 0 else -1.0
        cols = G[:, 3 * k:3 * k + 3]
        expected = np.zeros((15, 3))
        rows = slice(5 + 5 * j, 10 + 5 * j)
        expected[rows, 0] = [2 * p.k1y, p.h3 * 2 * p.k1y, lead * p.d * 2 * p.k1y, 0, 0]
        expected[rows, 1] = [0, 2 * p.k1z * p.d1**2, 0, 0, 0]
        expected[rows, 2] = [0, 0, 0, 2 * p.k1z, -lead * p.d * 2 * p.k1z]
        np.testing.assert_allclose(cols, expected, rtol=1e-12, atol=1e-6)


# ---- wheel loads ----------------------------------------------------------------------------------


@PRESETS
def test_static_wheel_load_at_rest(params):
    p = params
    model = VehicleModel(p, 1e-3)
    for _ in range(10):
        model.step(np.zeros(12), np.zeros(12), np.zeros(12))
    F, F_s = model.wheel_forces()
    share = p.g * (p.m_c / 4 + p.m_t / 2 + p.m_w)  # paper Eq. (7), (13)
    expected = np.tile([0.0, 0.0, share], 4)
    np.testing.assert_allclose(F_s, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(F, expected, rtol=1e-12, atol=1e-9)
    # the four loads carry the whole car
    assert F[2::3].sum() == pytest.approx(p.g * (p.m_c + 2 * p.m_t + 4 * p.m_w), rel=1e-12)


def test_wheelset_inertia_enters_the_total_load_only():
    p = TRACTOR
    model = VehicleModel(p, 1e-3)
    a_w = np.array([0.3, -0.2, 1.5, 0.0, 0.7, -2.0, 0.1, 0.0, 0.4, -0.5, 0.25, 3.0])
    model.step(np.zeros(12), np.zeros(12), a_w)
    F, F_s = model.wheel_forces()
    # docs/design.md: Fy = Fy_s − m_w ÿ, Mx = Mx_s − J_w θ̈, Fz = Fz_s + m_w z̈
    expected = np.empty(12)
    expected[0::3] = -p.m_w * a_w[0::3]
    expected[1::3] = -p.J_wx * a_w[1::3]
    expected[2::3] = p.m_w * a_w[2::3]
    np.testing.assert_allclose(F - F_s, expected, rtol=1e-12)
    # the accelerations alone move nothing else: the car still rests
    assert np.abs(model.displacement).max() == 0.0


def test_primary_spring_loads_follow_hookes_law():
    """A wheelset lifted by δ (car held at rest) presses its two vertical springs: ΔFz = 2 k1z δ;
    pushed left by δ, it is pulled back by its two lateral springs and pushes the rail right."""
    p = TRACTOR
    m = vehicle_matrices(p)
    delta = 1e-3
    x = np.zeros(15)
    u = np.zeros(12)
    u[3 * 2 + 2] = delta  # wheelset 3 up
    u[3 * 1 + 0] = delta  # wheelset 2 left
    u[3 * 3 + 1] = delta  # wheelset 4 rolled
    _, F_s = m.forces(x, x, u, np.zeros(12), np.zeros(12))
    dF = F_s - m.f_static
    expected = np.zeros(12)
    expected[3 * 2 + 2] = 2 * p.k1z * delta
    expected[3 * 1 + 0] = -2 * p.k1y * delta
    # roll of the wheelset against the bogie: vertical springs at ±d1 resist with 2 k1z d1² θ
    # (paper Eq. 7); the moment on the rail has the sign of the suspension moment on the wheelset.
    expected[3 * 3 + 1] = -2 * p.k1z * p.d1**2 * delta
    np.testing.assert_allclose(dF, expected, rtol=1e-12, atol=1e-6)


def test_lifted_track_settles_to_static_loads():
    # All wheelsets raised by 5 mm and held: the car rises rigidly, the loads return to static.
    model = VehicleModel(TRACTOR, 5e-3)
    u = np.tile([0.0, 0.0, 5e-3], 4)
    for _ in range(4000):  # 20 s, far beyond the slowest decay (ζ ω ≈ 0.5 /s in body roll)
        model.step(u, np.zeros(12), np.zeros(12))
    x_rigid, _ = rigid_motion(TRACTOR, 0.0, 5e-3, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(model.displacement, x_rigid, atol=1e-9)
    np.testing.assert_allclose(model.wheel_forces()[1], model.matrices.f_static, atol=1e-3)


# ---- frequency response against an independent bounce-pitch model ---------------------------------


def bounce_pitch_model(p):
    """Vertical model of body + 2 bogies (Z_c, φ_c, Z_t1, φ_t1, Z_t2, φ_t2), written by hand.

    Pitch here is positive nose-up (a point at x rises by φ x). Springs per side, two sides:
    secondary 2 k2z at x = ±s, primary 2 k1z at x = ±d about each bogie.
    Returns M, C, K (6 × 6) and the force per unit z of wheelset 1 (front wheelset of bogie 1),
    as (stiffness part, damping part).
    """
    ks, cs, kp, cp = 2 * p.k2z, 2 * p.c2z, 2 * p.k1z, 2 * p.c1z
    s, d = p.s, p.d

    def mat(a2, a1):
        return np.array(
            [
                [2 * a2, 0, -a2, 0, -a2, 0],
                [0, 2 * a2 * s**2, -a2 * s, 0, a2 * s, 0],
                [-a2, -a2 * s, a2 + 2 * a1, 0, 0, 0],
                [0, 0, 0, 2 * a1 * d**2, 0, 0],
                [-a2, a2 * s, 0, 0, a2 + 2 * a1, 0],
                [0, 0, 0, 0, 0, 2 * a1 * d**2],
            ]
        )

    M = np.diag([p.m_c, p.J_cy, p.m_t, p.J_ty, p.m_t, p.J_ty])
    f_k = np.array([0, 0, kp, kp * d, 0, 0])
    f_c = np.array([0, 0, cp, cp * d, 0, 0])
    return M, mat(ks, kp), mat(cs, cp), f_k, f_c


def kernel_transfer(m, omega, k_input):
    """Free-DOF acceleration per unit harmonic wheelset input ``k_input`` (an index into u_w)."""
    Z = -(omega**2) * m.M + 1j * omega * m.C + m.K
    rhs = -(m.K_vw[:, k_input] + 1j * omega * m.C_vw[:, k_input])
    return -(omega**2) * np.linalg.solve(Z, rhs)


@PRESETS
def test_vertical_frequency_response_matches_bounce_pitch_model(params):
    m = vehicle_matrices(params)
    M6, K6, C6, f_k, f_c = bounce_pitch_model(params)
    for f in np.geomspace(0.1, 40.0, 60):
        omega = 2 * math.pi * f
        ref = -(omega**2) * np.linalg.solve(-(omega**2) * M6 + 1j * omega * C6 + K6, f_k + 1j * omega * f_c)
        ours = kernel_transfer(m, omega, 2)  # wheelset 1, z
        # body z and bogie z equal; pitch opposite (right-hand rule: φ > 0 lowers the front)
        mapped = np.array([ours[3], -ours[4], ours[8], -ours[9], ours[13], -ours[14]])
        np.testing.assert_allclose(mapped, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
        # and a vertical input moves nothing lateral (symmetric suspension)
        lateral = ours[[0, 1, 2, 5, 6, 7, 10, 11, 12]]
        assert np.abs(lateral).max() < 1e-12 * np.abs(ours).max()


# ---- natural frequencies --------------------------------------------------------------------------


def _by_description(modes, text):
    return [mo.frequency_hz for mo in modes if mo.description.startswith(text)]


def test_tractor_frequencies_near_model_spec_estimates():
    """docs/model.md: body bounce ≈ 0.84, pitch ≈ 0.97, bogie bounce ≈ 6.3, pitch ≈ 4.8 Hz.

    These are uncoupled estimates, computed here in closed form: the body on the series springs
    of a massless bogie, a bogie under a fixed body. Coupling to the neglected mass shifts the
    frequency by about (m_other/m)·(k_s/(k_s + k_p))² /2 in relative terms (< 0.3 % here), so a
    1 % tolerance is honest. The bogie pitch is exact: the secondary springs act at the pivot and
    give it no pitch stiffness.
    """
    p = TRACTOR
    modes = eigen(p)
    two_pi = 2 * math.pi
    ks, kp = 2 * p.k2z, 4 * p.k1z  # per bogie: 2 secondary, 4 primary springs
    k_series = ks * kp / (ks + kp)
    body_bounce = math.sqrt(2 * k_series / p.m_c) / two_pi
    body_pitch = math.sqrt(2 * k_series * p.s**2 / p.J_cy) / two_pi
    bogie_bounce = math.sqrt((kp + ks) / p.m_t) / two_pi
    bogie_pitch = math.sqrt(kp * p.d**2 / p.J_ty) / two_pi
    # the closed forms reproduce the figures of docs/model.md
    assert (round(body_bounce, 2), round(body_pitch, 2)) == (0.84, 0.97)
    assert (round(bogie_bounce, 1), round(bogie_pitch, 1)) == (6.3, 4.8)
    (f_bb,) = _by_description(modes, "body bounce")
    (f_bp,) = _by_description(modes, "body pitch")
    f_tb = _by_description(modes, "bogie bounce")
    f_tp = _by_description(modes, "bogie pitch")
    assert f_bb == pytest.approx(body_bounce, rel=1e-2)
    assert f_bp == pytest.approx(body_pitch, rel=1e-2)
    assert len(f_tb) == 2 and all(f == pytest.approx(bogie_bounce, rel=1e-2) for f in f_tb)
    assert len(f_tp) == 2 and all(f == pytest.approx(bogie_pitch, rel=1e-9) for f in f_tp)


@PRESETS
def test_modes_are_mass_normalised_and_complete(params):
    modes = eigen(params)
    m = vehicle_matrices(params)
    assert len(modes) == 15
    freqs = [mo.frequency_hz for mo in modes]
    assert freqs == sorted(freqs) and freqs[0] > 0.1
    for mo in modes:
        omega = 2 * math.pi * mo.frequency_hz
        assert mo.shape @ m.M @ mo.shape == pytest.approx(1.0, rel=1e-10)
        assert mo.shape @ m.K @ mo.shape == pytest.approx(omega**2, rel=1e-8)
        assert mo.energy_share.sum() == pytest.approx(1.0, rel=1e-12)
    # each car type has one body bounce and one body pitch mode
    assert len(_by_description(modes, "body bounce")) == 1
    assert len(_by_description(modes, "body pitch")) == 1


# ---- time stepping --------------------------------------------------------------------------------


def test_harmonic_input_converges_to_steady_state_amplitude():
    """Body vertical acceleration under z_w1 = A sin ωt, against the bounce–pitch model's FRF.

    Average-acceleration Newmark errs by O((ωh)²) ≈ 1e-4 at 3 Hz, h = 1 ms; the slowest excited
    transient (body bounce, ζω ≈ 1.9 /s) has decayed by e^-11 after 6 s. Tolerance 1e-3.
    """
    p = TRACTOR
    h, f, A = 1e-3, 3.0, 1e-3
    omega = 2 * math.pi * f
    M6, K6, C6, f_k, f_c = bounce_pitch_model(p)
    H = -(omega**2) * np.linalg.solve(-(omega**2) * M6 + 1j * omega * C6 + K6, f_k + 1j * omega * f_c)
    model = VehicleModel(p, h)
    u, v, a = np.zeros(12), np.zeros(12), np.zeros(12)
    v[2] = A * omega
    model.reset(u, v, a)
    n_steps = int(round(7.0 / h))
    n_fit = int(round(1.0 / h))
    az = np.empty(n_fit)
    t_fit = np.empty(n_fit)
    for n in range(1, n_steps + 1):
        t = n * h
        u[2] = A * math.sin(omega * t)
        v[2] = A * omega * math.cos(omega * t)
        a[2] = -A * omega**2 * math.sin(omega * t)
        model.step(u, v, a)
        i = n - (n_steps - n_fit) - 1
        if i >= 0:
            az[i] = model.acceleration[3]
            t_fit[i] = t
    basis = np.column_stack([np.sin(omega * t_fit), np.cos(omega * t_fit)])
    (s_coef, c_coef), *_ = np.linalg.lstsq(basis, az, rcond=None)
    measured = s_coef + 1j * c_coef  # response = Im(X e^{iωt}) → X = s + i c
    expected = H[0] * A
    assert abs(measured - expected) < 1e-3 * abs(expected)


def test_state_round_trip_reproduces_the_steps():
    model = VehicleModel(TRAILER, 2e-3)
    rng = np.random.default_rng(7)
    inputs = rng.normal(scale=1e-3, size=(20, 3, 12))
    for u, v, a in inputs[:5]:
        model.step(u, v, a)
    saved = model.get_state()
    for u, v, a in inputs[5:]:
        model.step(u, v, a)
    first = (model.displacement.copy(), model.wheel_forces()[0].copy())
    model.set_state(saved)
    for u, v, a in inputs[5:]:
        model.step(u, v, a)
    np.testing.assert_array_equal(model.displacement, first[0])
    np.testing.assert_array_equal(model.wheel_forces()[0], first[1])


def test_wheelset_offsets_from_the_car_front():
    # L_c/2 − (s + d) for the leading wheelset: 12.3875 − 9.9375 = 2.45 m (Table 2 geometry)
    np.testing.assert_allclose(
        TRAILER.wheelset_offsets(), [2.45, 4.95, 19.825, 22.325], rtol=1e-12
    )
