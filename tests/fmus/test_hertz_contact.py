"""Hertz wheel–rail contact in the vehicle kernel (fmus/vehicle/hertz.py) and in Vehicle.fmu.

References: the numbers of Zhai's constant and the tractor's static load worked by hand below;
a linear car assembled here by hand from the rigid car's matrices plus two contact springs per
wheelset; the closed form of a mass under a constant force on a δ^{3/2} spring (energy and a
Beta-function integral).
"""

import math

import numpy as np
import pytest
from scipy.special import beta

from fmus.vehicle.hertz import (N_FREE_HERTZ, HertzVehicleModel, hertz_car_matrices,
                                hertz_constant, hertz_force, linear_contact_stiffness,
                                static_compression, static_wheel_load)
from fmus.vehicle.matrices import N_FREE, vehicle_matrices
from fmus.vehicle.params import TRACTOR, TRAILER


def test_zhai_constant_and_static_compression_by_hand():
    # G = 4.57e-8 · 0.46^-0.149: ln 0.46 = -0.776529, × -0.149 = 0.115703, e^0.115703 = 1.122662
    G = hertz_constant(0.46)
    assert G == pytest.approx(4.57e-8 * 1.122662, rel=1e-6)
    # tractor: P0 = 9.81 (48000/4 + 3200/2 + 2400) / 2 = 9.81 · 16000 / 2 = 78 480 N per wheel
    assert static_wheel_load(TRACTOR) == pytest.approx(78_480.0, rel=1e-12)
    # δ0 = G P0^(2/3): 78480^(2/3) = exp(2/3 · 11.270521) = 1833.04, so δ0 = 9.4045e-5 m
    assert static_compression(TRACTOR, G) == pytest.approx(G * 1833.04, rel=1e-5)
    assert hertz_force(static_compression(TRACTOR, G), G) == pytest.approx(78_480.0, rel=1e-12)
    # k_H = dP/dδ at δ0, by a central difference of the force law itself
    d0, eps = static_compression(TRACTOR, G), 1e-6 * static_compression(TRACTOR, G)
    slope = (hertz_force(d0 + eps, G) - hertz_force(d0 - eps, G)) / (2 * eps)
    assert linear_contact_stiffness(TRACTOR, G) == pytest.approx(slope, rel=1e-8)


@pytest.mark.parametrize("params", [TRACTOR, TRAILER])
def test_car_at_rest_stands_on_each_wheel_with_its_static_load(params):
    G = hertz_constant(0.46)
    model = HertzVehicleModel(params, 2.5e-4, G)
    zero = np.zeros(12)
    for _ in range(200):
        model.step(zero, zero, zero)
    P, contact = model.wheel_loads()
    np.testing.assert_allclose(P, static_wheel_load(params), rtol=1e-12)
    assert contact.min() == 1.0
    F, F_s = model.wheel_forces()
    # the rail carries the whole car: 4 wheelsets × Fz = g (m_c + 2 m_t + 4 m_w)
    weight = params.g * (params.m_c + 2 * params.m_t + 4 * params.m_w)
    assert F[2::3].sum() == pytest.approx(weight, rel=1e-12)
    np.testing.assert_allclose(F[1::3], 0.0, atol=1e-6)


def _hand_built_linear_car(params, k_H):
    """The linear car on contact springs, assembled here: rigid-car blocks + wheelset rows.

    Free: the 15 body DOFs, then (θ_k, z_k); prescribed: the rail (y, θ, z) per contact. Each
    wheel j of wheelset k has the elongation e = z_k ± b θ_k − (r_z ± b r_θ), stiffness k_H.
    """
    vm = vehicle_matrices(params)
    K27 = np.block([[vm.K, vm.K_vw], [vm.K_vw.T, vm.K_ww]])
    C27 = np.block([[vm.C, vm.C_vw], [vm.C_vw.T, vm.C_ww]])
    free = list(range(15)) + [15 + 3 * k + j for k in range(4) for j in (1, 2)]
    wy = [15 + 3 * k for k in range(4)]  # wheelset y = rail y
    n = 23
    K = K27[np.ix_(free, free)].copy()
    C = C27[np.ix_(free, free)].copy()
    K_r = np.zeros((n, 12))
    C_r = np.zeros((n, 12))
    for k in range(4):
        K_r[:, 3 * k] = K27[free, wy[k]]
        C_r[:, 3 * k] = C27[free, wy[k]]
        for side in (1.0, -1.0):
            ex = np.zeros(n)
            ex[15 + 2 * k], ex[15 + 2 * k + 1] = side * params.b, 1.0
            er = np.zeros(12)
            er[3 * k + 1], er[3 * k + 2] = -side * params.b, -1.0
            K += k_H * np.outer(ex, ex)
            K_r += k_H * np.outer(ex, er)
    M = np.diag(list(np.diag(vm.M)) + [params.J_wx, params.m_w] * 4)
    return M, C, K, K_r, C_r


@pytest.mark.parametrize("params", [TRACTOR, TRAILER])
def test_linearised_car_equals_hand_built_linear_car_frequency_response(params):
    """Frequency response of every free DOF to rail motion, 0.5–300 Hz, to 1e-10."""
    G = hertz_constant(0.46)
    m = hertz_car_matrices(params, G)
    M, C, K, K_r, C_r = _hand_built_linear_car(params, linear_contact_stiffness(params, G))
    for f in (0.5, 1.0, 5.0, 20.0, 160.0, 300.0):
        w = 2 * math.pi * f
        ours = np.linalg.solve(-w * w * m.M + 1j * w * m.C + m.K, -(m.K_vw + 1j * w * m.C_vw))
        ref = np.linalg.solve(-w * w * M + 1j * w * C + K, -(K_r + 1j * w * C_r))
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def _harmonic_response(model, f, amplitude, h, n_periods, wheelset=0):
    """Steady-state complex amplitude of body z and wheelset-1 z under rail z of one wheelset."""
    w = 2 * math.pi * f
    n = int(round(n_periods / (f * h)))
    u = np.zeros(12)
    v = np.zeros(12)
    a = np.zeros(12)
    rec = np.empty((n, 2))
    for i in range(n):
        t = (i + 1) * h
        ramp = min(1.0, t * f / 3.0)  # three periods of ramp-in (the ramp's derivatives are
        u[3 * wheelset + 2] = amplitude * ramp * math.sin(w * t)  # left out; transients decay)
        v[3 * wheelset + 2] = amplitude * ramp * w * math.cos(w * t)
        a[3 * wheelset + 2] = -amplitude * ramp * w * w * math.sin(w * t)
        model.step(u, v, a)
        rec[i] = model.displacement[3], model.wheelset_motion()[0, 1]
    t = (np.arange(n) + 1) * h
    tail = t > t[-1] - 4.0 / f  # fit the last four periods
    basis = np.stack([np.sin(w * t[tail]), np.cos(w * t[tail]), np.ones(tail.sum())], axis=1)
    coef, *_ = np.linalg.lstsq(basis, rec[tail], rcond=None)
    return coef[0] + 1j * coef[1]


@pytest.mark.parametrize("f", [6.0, 40.0])
def test_small_amplitude_hertz_car_equals_linear_car_frequency_response(f):
    """0.1 µm of rail motion (δ0 = 94 µm): the Hertz car's response (wheelset z, body z) equals
    the linear car's on k_H = (3/2) P0^(1/3)/G to 1e-3 (the linear car: the hand-built matrices
    above, solved in the frequency domain)."""
    params = TRACTOR.replace(c1z=2.0e5, c2z=2.0e5)  # heavier damping: shorter transients
    G = hertz_constant(0.46)
    h = 1e-4
    model = HertzVehicleModel(params, h, G)
    got = _harmonic_response(model, f, 1e-7, h, n_periods=max(30, int(6 * f)))
    M, C, K, K_r, C_r = _hand_built_linear_car(params, linear_contact_stiffness(params, G))
    w = 2 * math.pi * f
    # Newmark's average acceleration has a period error (ωh)²/12 < 1e-5 here
    X = np.linalg.solve(-w * w * M + 1j * w * C + K, -(K_r[:, 2] + 1j * w * C_r[:, 2]))
    # sin-amplitude convention: x = Re(X) sin + Im(X) cos for an input sin(ωt)
    ref = np.array([X[3], X[N_FREE + 1]]) * 1e-7
    np.testing.assert_allclose(got, ref, rtol=1e-3)


def _drop(params, h, n_steps):
    """The four wheelsets released from rest just touching the rail (δ = 0), car at rest."""
    G = hertz_constant(0.46)
    model = HertzVehicleModel(params, h, G)
    X = np.zeros(N_FREE_HERTZ)
    X[N_FREE + 1::2] = static_compression(params, G)  # each wheelset z up by δ0: δ = 0
    model.set_free_state(X, np.zeros(N_FREE_HERTZ))
    zero = np.zeros(12)
    z, P = np.empty(n_steps + 1), np.empty(n_steps + 1)
    z[0], P[0] = model.wheelset_motion()[0, 1], model.wheel_loads()[0][0, 0]
    for i in range(n_steps):
        model.step(zero, zero, zero)
        z[i + 1], P[i + 1] = model.wheelset_motion()[0, 1], model.wheel_loads()[0][0, 0]
    return model, z, P, G


def test_drop_on_rigid_rail_peak_force_duration_and_energy():
    """A wheelset (suspension nearly removed, undamped) released just touching the rail.

    Each wheel is a mass m = m_w/2 under the constant force P0 (its share of the car's weight,
    held by the suspension's preload) on a spring P = (δ/G)^(3/2). Energy: P0 δ_m = (2/5)
    δ_m^(5/2) / G^(3/2), so the peak force is exactly (5/2) P0 whatever G. The motion is an
    oscillation between δ = 0 and δ_m; its period (contact to contact) is
    T = 2 √(m δ_m / (2 P0)) · (2/3) B(1/3, 1/2) (substitute δ = δ_m s, then s = t^(2/3)).
    """
    params = TRACTOR.replace(k1z=1e-3, c1z=0.0, c1y=0.0, c2z=0.0, c2y=0.0)
    h = 2e-6
    P0 = static_wheel_load(params)
    model, z, P, G = _drop(params, h, 6000)
    d_m = G * (2.5 * P0) ** (2.0 / 3.0)
    period = 2 * math.sqrt(0.5 * params.m_w * d_m / (2 * P0)) * (2.0 / 3.0) * beta(1 / 3, 1 / 2)
    assert P.max() == pytest.approx(2.5 * P0, rel=1e-4)
    # the first return to δ = 0: the force's first minimum after its first peak (it touches zero
    # with zero velocity, so the minimum is where the wheel is back at the contact's edge)
    i_peak = int(np.argmax(np.diff(P) < 0))
    back = i_peak + int(np.argmax(np.diff(P[i_peak:]) > 0))
    assert P[back] < 1e-4 * P0
    t_back = back * h
    assert t_back == pytest.approx(period, abs=2 * h)
    # energy per wheel: ½ m ż² + (2/5) δ^(5/2)/G^(3/2) − P0 δ, conserved (undamped)
    d = static_compression(params, G) - z  # compression (rail at rest)
    v = np.gradient(z, h)
    energy = (0.25 * params.m_w * v ** 2 + 0.4 * np.maximum(d, 0) ** 2.5 / G ** 1.5 - P0 * d)
    scale = P0 * d_m
    assert np.abs(energy[5:-5] - energy[5]).max() < 2e-4 * scale


def test_fmu_hertz_equals_kernel_and_substeps():
    """Vehicle.fmu in-process with delta0 set: the same numbers as the kernel at the same step,
    and a 1 ms communication step split into four 0.25 ms sub-steps (rail motion linear)."""
    from tests.fmus.test_vehicle_slave import vr

    from fmus.vehicle.tb_vehicle_slave import Vehicle

    params = TRACTOR
    G = hertz_constant(0.46)

    def started(h):
        slave = Vehicle(instance_name="t")
        slave.setup_experiment(0.0, None, None)
        slave.enter_initialization_mode()
        values = params.as_dict()
        values.update(speed=50.0, x0=-100.0, delta0=static_compression(params, G))
        slave.set_real(vr(slave, list(values)), list(values.values()))
        slave.exit_initialization_mode()
        return slave

    names_in = [f"wheelset[{k}].{s}" for k in range(1, 5) for s in ("z", "vz", "az")]
    outs = [f"wheelset[{k}].{s}" for k in range(1, 5) for s in ("Fz", "Fz_left", "contact",
                                                                 "m", "J")]

    def rail(t):
        w = 2 * math.pi * 100.0
        return [3e-4 * math.sin(w * t), 3e-4 * w * math.cos(w * t),
                -3e-4 * w * w * math.sin(w * t)] * 4

    # kernel at 0.25 ms against the FMU at 0.25 ms
    slave = started(2.5e-4)
    kernel = HertzVehicleModel(params, 2.5e-4, G)
    t = 0.0
    lifted = False
    for _ in range(400):
        t_next = t + 2.5e-4
        slave.set_real(vr(slave, names_in), rail(t_next))
        slave.do_step(t, 2.5e-4)
        u = np.zeros(12)
        v = np.zeros(12)
        a = np.zeros(12)
        r = rail(t_next)
        u[2::3], v[2::3], a[2::3] = r[0], r[1], r[2]
        kernel.step(u, v, a)
        got = dict(zip(outs, slave.get_real(vr(slave, outs))))
        F, _ = kernel.wheel_forces()
        P, contact = kernel.wheel_loads()
        assert got["wheelset[1].Fz"] == pytest.approx(F[2], rel=1e-12, abs=1e-6)
        assert got["wheelset[1].Fz_left"] == pytest.approx(P[0, 0], rel=1e-12, abs=1e-6)
        assert got["wheelset[1].contact"] == contact[0].min()
        assert got["wheelset[1].m"] == 0.0 and got["wheelset[1].J"] == 0.0
        lifted |= got["wheelset[1].contact"] == 0.0
        t = t_next
    assert lifted  # 0.3 mm at 100 Hz (118 m/s², the wheel needs P0 / (m_w/2) = 65) lifts it

    # a 1 ms step = four sub-steps with linearly interpolated rail motion
    def substepped(scale=1.0):
        """The kernel's wheelset-1 Fz after each 1 ms step of four sub-steps, the rail motion
        multiplied by ``scale``."""
        kernel = HertzVehicleModel(params, 2.5e-4, G)
        prev, t, out = np.zeros(36), 0.0, []
        for _ in range(100):
            r = np.array(rail(t + 1e-3)) * scale
            end = np.zeros(36)
            end[2:12:3], end[14:24:3], end[26:36:3] = r[0], r[1], r[2]
            for i in range(1, 5):
                x = prev + (end - prev) * i / 4
                kernel.step(x[:12], x[12:24], x[24:])
            prev = end
            t += 1e-3
            out.append(kernel.wheel_forces()[0][2])
        return np.array(out)

    # the impacts after each lift amplify round-off: the kernel's own spread when the rail
    # motion changes by one part in 2^52 is 1e-5 to 1.2e-4 N of a 7.7 kN load, depending on
    # OpenBLAS's kernels (Prescott, Zen, SkylakeX), while the FMU and the kernel differ by at
    # most 1.6e-6 N (Zen); the tolerance is 1e-6 N or twice that spread
    reference = substepped()
    spread = float(np.abs(substepped(1.0 + 2.0 ** -52) - reference).max())
    assert spread < 1e-3  # round-off amplified, not a different trajectory
    slave = started(1e-3)
    t = 0.0
    for k in range(100):
        r = np.array(rail(t + 1e-3))
        slave.set_real(vr(slave, names_in), list(r))
        slave.do_step(t, 1e-3)
        t += 1e-3
        got = dict(zip(outs, slave.get_real(vr(slave, outs))))
        assert got["wheelset[1].Fz"] == pytest.approx(reference[k], rel=1e-12,
                                                      abs=max(1e-6, 2 * spread))
