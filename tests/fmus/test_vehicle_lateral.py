"""Lateral, roll and yaw of the car against a model written here by hand.

The kernel assembles its matrices from spring rows (``u + ω × r`` for every spring end); the
vertical bounce–pitch comparison of ``test_vehicle_kernel.py`` does not see the lateral springs.
The reference below writes the lateral–roll–yaw subsystem out entry by entry from Table 2 and
the lever conventions of ``fmus/vehicle/README.md``:

- axes ``x`` forward, ``y`` left, ``z`` up; roll ``θ`` about ``x`` and yaw ``ψ`` about ``z`` by the
  right-hand rule, so a point at ``(r_x, r_y, r_z)`` of a body moves by
  ``δy = Y − θ r_z + ψ r_x`` and ``δz = Z + θ r_y − φ r_x``;
- the secondary springs sit ``h1`` below the body's centre of gravity and ``h2`` above the bogie
  centre, at ``x = ±s`` and ``y = ±d2``; the primary springs at the wheelset centre height, ``h3``
  below the bogie centre, at ``x = ±d`` from the bogie and ``y = ±d1``;
- one spring per side.

So, per side, the secondary lateral spring of bogie ``j`` (at ``x_j = ±s``) stretches by
``y_c + h1 θ_c + x_j ψ_c − y_j + h2 θ_j``, the secondary vertical ones by ``±d2 (θ_c − θ_j)``, the
primary lateral spring of wheelset ``k`` (at ``±d`` from its bogie) by
``y_j + h3 θ_j ± d ψ_j − y_wk`` and the primary vertical ones by ``±d1 (θ_j − θ_wk)``.
Bounce and pitch do not enter: the car is symmetric about its vertical centre plane.
"""

import math

import numpy as np
import pytest

from fmus.vehicle.matrices import vehicle_matrices
from fmus.vehicle.params import TRACTOR, TRAILER
from fmus.vehicle.tb_vehicle_slave import Vehicle

PRESETS = pytest.mark.parametrize("params", [TRACTOR, TRAILER], ids=["tractor", "trailer"])

#: Kernel indices of the nine lateral DOFs, in the order of :func:`lateral_roll_model`:
#: body (y, θ, ψ), bogie 1 (y, θ, ψ), bogie 2 (y, θ, ψ) (kernel order: y, θ, ψ, z, φ per body).
LATERAL_DOFS = [0, 1, 2, 5, 6, 7, 10, 11, 12]
#: Kernel indices of the vertical DOFs (z, φ of each body).
VERTICAL_DOFS = [3, 4, 8, 9, 13, 14]

#: Wheelset inputs (y of ws1..4, then θ of ws1..4) of the three cases, per unit amplitude.
CASES = {
    # the rail moves all four wheelsets sideways together (alignment at a long wavelength)
    "in-phase lateral": np.array([1.0, 1.0, 1.0, 1.0, 0, 0, 0, 0]),
    # front bogie's wheelsets one way, rear bogie's the other: the body yaws
    "anti-phase lateral": np.array([1.0, 1.0, -1.0, -1.0, 0, 0, 0, 0]),
    # cross-level: every wheelset rolled by the same angle
    "wheelset roll": np.array([0, 0, 0, 0, 1.0, 1.0, 1.0, 1.0]),
}


def lateral_roll_model(p):
    """Body and two bogies in lateral, roll and yaw, matrices written out by hand.

    Parameters
    ----------
    p : VehicleParams

    Returns
    -------
    M, K, C : ndarray, shape (9, 9)
        Over ``(y_c, θ_c, ψ_c, y_1, θ_1, ψ_1, y_2, θ_2, ψ_2)`` [m, rad, rad, …].
    K_in, C_in : ndarray, shape (9, 8)
        Generalised force per unit wheelset displacement and velocity, over
        ``(y_w1, y_w2, y_w3, y_w4, θ_w1, θ_w2, θ_w3, θ_w4)``: ``f = K_in u + C_in u̇``.
    """
    s, d, h1, h2, h3, d1, d2 = p.s, p.d, p.h1, p.h2, p.h3, p.d1, p.d2

    def stiffness(k2y, k2z, k1y, k1z):
        A = 2 * k2y  # secondary lateral, two sides, per bogie
        B = 2 * k2z * d2**2  # secondary vertical, two sides, on θ_c − θ_j
        P = 2 * k1y  # primary lateral, two sides, per wheelset
        Q = 2 * k1z * d1**2  # primary vertical, two sides, on θ_j − θ_wk
        K = np.zeros((9, 9))
        K[0, 0] = 2 * A
        K[0, 1] = 2 * A * h1
        K[1, 1] = 2 * A * h1**2 + 2 * B
        K[2, 2] = 2 * A * s**2
        K_in = np.zeros((9, 8))
        for j, x_j in enumerate((s, -s)):
            y, th, ps = 3 + 3 * j, 4 + 3 * j, 5 + 3 * j
            K[0, y], K[0, th] = -A, A * h2
            K[1, y], K[1, th] = -A * h1, A * h1 * h2 - B
            K[2, y], K[2, th] = -A * x_j, A * x_j * h2
            K[y, y] = A + 2 * P
            K[y, th] = -A * h2 + 2 * P * h3
            K[th, th] = A * h2**2 + B + 2 * P * h3**2 + 2 * Q
            K[ps, ps] = 2 * P * d**2
            for k, dx in ((2 * j, d), (2 * j + 1, -d)):  # leading, trailing wheelset of bogie j
                K_in[y, k] = P
                K_in[th, k] = P * h3
                K_in[ps, k] = P * dx
                K_in[th, 4 + k] = Q
        K = np.triu(K) + np.triu(K, 1).T
        return K, K_in

    K, K_in = stiffness(p.k2y, p.k2z, p.k1y, p.k1z)
    C, C_in = stiffness(p.c2y, p.c2z, p.c1y, p.c1z)
    M = np.diag([p.m_c, p.J_cx, p.J_cz, p.m_t, p.J_tx, p.J_tz, p.m_t, p.J_tx, p.J_tz])
    return M, K, C, K_in, C_in


def reference_acceleration(p, omega, case):
    """Acceleration of the nine lateral DOFs per unit harmonic input of ``case``, shape (9,)."""
    M, K, C, K_in, C_in = lateral_roll_model(p)
    u = CASES[case]
    return -(omega**2) * np.linalg.solve(-(omega**2) * M + 1j * omega * C + K,
                                         (K_in + 1j * omega * C_in) @ u)


def kernel_input(case):
    """The case as a 12-vector of the kernel's wheelset DOFs (y, θ, z per wheelset)."""
    u = np.zeros(12)
    u[0::3] = CASES[case][:4]
    u[1::3] = CASES[case][4:]
    return u


def kernel_acceleration(m, omega, case):
    """The kernel's free-DOF acceleration per unit harmonic input of ``case``, shape (15,)."""
    u = kernel_input(case)
    Z = -(omega**2) * m.M + 1j * omega * m.C + m.K
    return -(omega**2) * np.linalg.solve(Z, -(m.K_vw + 1j * omega * m.C_vw) @ u)


@PRESETS
def test_hand_model_is_symmetric_and_rigid_motion_free(params):
    # Property checks of the reference itself: symmetric, and the whole car shifted sideways
    # with its wheelsets (y everywhere 1, no rotation) stretches no spring.
    M, K, C, K_in, C_in = lateral_roll_model(params)
    assert np.array_equal(K, K.T) and np.array_equal(C, C.T)
    shift = np.array([1.0, 0, 0, 1.0, 0, 0, 1.0, 0, 0])
    np.testing.assert_allclose(K @ shift, K_in @ CASES["in-phase lateral"], rtol=1e-14)
    assert np.linalg.eigvalsh(K).min() > 0


@PRESETS
@pytest.mark.parametrize("case", sorted(CASES))
def test_kernel_frequency_response_matches_hand_model(params, case):
    """The kernel's matrices against the hand model, 0.05–40 Hz, to round-off.

    Both solve a 9- or 15-DOF linear system of condition ≲ 1e8 at these frequencies: 1e-9.
    """
    m = vehicle_matrices(params)
    for f in np.geomspace(0.05, 40.0, 50):
        omega = 2 * math.pi * f
        ref = reference_acceleration(params, omega, case)
        ours = kernel_acceleration(m, omega, case)
        np.testing.assert_allclose(ours[LATERAL_DOFS], ref, rtol=1e-9,
                                   atol=1e-12 * np.abs(ref).max(), err_msg=f"{case}, {f:.3g} Hz")
        # a lateral or roll input moves nothing vertical (symmetric suspension)
        assert np.abs(ours[VERTICAL_DOFS]).max() < 1e-12 * np.abs(ours).max()


@PRESETS
def test_anti_phase_input_yaws_and_in_phase_does_not(params):
    # The hand model's own prediction, checked on the kernel: only the anti-phase case yaws the
    # body (the bogies at ±s pull the body's ends opposite ways), and it does not sway it.
    m = vehicle_matrices(params)
    omega = 2 * math.pi * 1.2
    anti = kernel_acceleration(m, omega, "anti-phase lateral")
    inph = kernel_acceleration(m, omega, "in-phase lateral")
    assert abs(anti[2]) > 0.05 and abs(anti[0]) < 1e-12 * abs(anti[2])
    assert abs(inph[2]) < 1e-12 * abs(inph[0])


# ---- the slave stepped in time (what Vehicle.fmu runs) ---------------------------------------------

#: Excitation frequencies [Hz]: below, at and between the body sway/yaw modes (0.4–1.3 Hz) and
#: near the bogie roll mode (6 Hz).
FREQUENCIES = np.array([0.3, 0.8, 1.7, 4.0, 9.0])
H = 2e-3  # step [s]
T_END, T_FIT = 24.0, 10.0  # run [s]; the last T_FIT seconds are fitted


def slave_multisine(params, case):
    """Step the in-process ``Vehicle`` slave under a sum of sines of the case's inputs.

    Every frequency has amplitude 1 mm (1 mrad) and its own phase. The inputs are the wheelset
    motion at the step end (README "Behaviour of the FMU"). Returns the fitted complex amplitude
    per unit input, at each frequency, of ``body.ay``, ``body.aroll``, ``body.ayaw``, shape (3, 5).
    """
    slave = Vehicle(instance_name="lateral")
    index = {v.name: v.value_reference for v in slave.vars.values()}
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    values = params.as_dict()
    slave.set_real([index[n] for n in values], list(values.values()))
    slave.exit_initialization_mode()
    names, amps = [], []
    for k in range(1, 5):
        for j, q in enumerate(("y", "roll")):
            a = CASES[case][4 * j + k - 1]
            if a:
                names.append((f"wheelset[{k}].{q}", f"wheelset[{k}].v{q}", f"wheelset[{k}].a{q}"))
                amps.append(a)
    vr_in = [index[n] for triple in names for n in triple]
    vr_out = [index[n] for n in ("body.ay", "body.aroll", "body.ayaw")]
    A = 1e-3
    omega = 2 * math.pi * FREQUENCIES
    phase = np.linspace(0.0, 2.0, FREQUENCIES.size)
    n_steps = int(round(T_END / H))
    n_fit = int(round(T_FIT / H))
    t = np.arange(1, n_steps + 1) * H
    arg = omega[None, :] * t[:, None] + phase
    r = A * np.sin(arg).sum(axis=1)
    rv = A * (omega * np.cos(arg)).sum(axis=1)
    ra = -A * (omega**2 * np.sin(arg)).sum(axis=1)
    out = np.empty((n_fit, 3))
    amps = np.array(amps)
    for n in range(n_steps):
        slave.set_real(vr_in, list(np.outer(amps, [r[n], rv[n], ra[n]]).ravel()))
        slave.do_step(n * H, H)
        if n >= n_steps - n_fit:
            out[n - (n_steps - n_fit)] = slave.get_real(vr_out)
    tf = t[-n_fit:]
    argf = omega[None, :] * tf[:, None] + phase
    basis = np.hstack([np.sin(argf), np.cos(argf)])
    coef, *_ = np.linalg.lstsq(basis, out, rcond=None)
    # response Im(X e^{i(ωt+φ)}) = Re X sin + Im X cos
    return (coef[: FREQUENCIES.size] + 1j * coef[FREQUENCIES.size:]).T / A


@PRESETS
@pytest.mark.parametrize("case", sorted(CASES))
def test_slave_time_response_matches_hand_model(params, case):
    """Body lateral, roll and yaw acceleration of the stepped slave within 1 % of the hand model.

    Expected deviation: Newmark average acceleration responds at the warped frequency
    ``(2/h) tan(ωh/2)``, a relative error of about ``(ωh)²/12`` ≤ 1.1e-3 at 9 Hz and 2 ms, times
    the response's sensitivity near a resonance; the start-up transient decays as ``e^{−0.50 t}``
    (slowest lateral mode, tractor) and is ``e^{−7}`` ≈ 1e-3 of its start when the fit begins.
    Measured: at most 0.22 % (tractor, 9 Hz; 0.02 % or less up to 4 Hz), so the 1 % tolerance of
    the channel's amplitude at that frequency leaves a margin of 4.5.
    """
    measured = slave_multisine(params, case)
    # the anti-phase input only yaws the body; the other two sway and roll it without yaw
    compared = ["ayaw"] if case == "anti-phase lateral" else ["ay", "aroll"]
    for i, f in enumerate(FREQUENCIES):
        ref = reference_acceleration(params, 2 * math.pi * f, case)[[0, 1, 2]]
        scale = np.abs(measured[:, i]).max()
        for c, name in enumerate(("ay", "aroll", "ayaw")):
            if name in compared:
                err = abs(measured[c, i] - ref[c]) / abs(ref[c])
                assert err < 1e-2, f"{case}, {f} Hz, body.{name}: {100 * err:.3g} %"
            else:
                assert abs(measured[c, i]) < 1e-9 * scale, f"{case}, {f} Hz, body.{name}"
