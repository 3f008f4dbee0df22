"""The pythonfmu adapter of the car, in-process (no FMU is built here)."""

import math

import numpy as np
import pytest

from fmus.slave_support import FmiInputError
from fmus.vehicle.kernel import VehicleModel
from fmus.vehicle.params import TRACTOR, TRAILER
from fmus.vehicle.tb_vehicle_slave import Vehicle

# docs/interfaces.md, "Vehicle.fmu": the public names, written out here independently.
PARAMETERS = [
    "m_c", "J_cx", "J_cy", "J_cz", "m_t", "J_tx", "J_ty", "J_tz", "m_w", "J_wx",
    "k1z", "k1y", "c1z", "c1y", "k2z", "k2y", "c2z", "c2y",
    "s", "d", "d1", "d2", "b", "h1", "h2", "h3", "L_c", "speed", "x0", "g", "delta0",
]
INPUTS = [
    f"wheelset[{k}].{s}"
    for k in range(1, 5)
    for s in ("y", "roll", "z", "vy", "vroll", "vz", "ay", "aroll", "az")
]
OUTPUTS = [
    f"wheelset[{k}].{s}"
    for k in range(1, 5)
    for s in ("x", "Fy", "Mx", "Fz", "Fy_s", "Mx_s", "Fz_s", "m", "J", "Fz_left", "Fz_right",
              "contact")
] + [
    f"{b}.{s}"
    for b in ("body", "bogie[1]", "bogie[2]")
    for s in ("y", "roll", "yaw", "z", "pitch", "ay", "aroll", "ayaw", "az", "apitch")
]


def vr(slave, names):
    index = {v.name: v.value_reference for v in slave.vars.values()}
    return [index[n] for n in names]


def started(params=TRACTOR, speed=50.0, x0=-100.0):
    slave = Vehicle(instance_name="t")
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    values = params.as_dict()
    values.update(speed=speed, x0=x0)
    slave.set_real(vr(slave, list(values)), list(values.values()))
    slave.exit_initialization_mode()
    return slave


def harmonic_inputs(n, h, rng):
    """Inputs at the step ends t = (i + 1) h: random harmonic rail motion, shape (n, 36) in INPUTS order."""
    t = (np.arange(n) + 1)[:, None] * h
    amp = rng.normal(scale=1e-3, size=12)
    w = 2 * math.pi * rng.uniform(0.5, 20.0, size=12)
    u = amp * np.sin(w * t)
    v = amp * w * np.cos(w * t)
    a = -amp * w**2 * np.sin(w * t)
    out = np.empty((n, 36))
    for k in range(4):
        for j in range(3):
            out[:, 9 * k + j] = u[:, 3 * k + j]
            out[:, 9 * k + 3 + j] = v[:, 3 * k + j]
            out[:, 9 * k + 6 + j] = a[:, 3 * k + j]
    return out


def test_variable_names_and_causalities_are_the_public_contract():
    slave = Vehicle(instance_name="t")
    by_causality = {}
    for var in slave.vars.values():
        by_causality.setdefault(var.causality.name, []).append(var.name)
        assert var.description.endswith("]"), var.name  # STYLE: unit in brackets
    assert sorted(by_causality["parameter"]) == sorted(PARAMETERS)
    assert sorted(by_causality["input"]) == sorted(INPUTS)
    assert sorted(by_causality["output"]) == sorted(OUTPUTS)
    # value references are indices into the table (RealTable owns every variable)
    assert [v.value_reference for v in slave.vars.values()] == list(range(len(slave.vars)))


def test_parameter_start_values_are_the_trailer():
    slave = Vehicle(instance_name="t")
    names = list(TRAILER.as_dict())
    assert slave.get_real(vr(slave, names)) == list(TRAILER.as_dict().values())


def test_outputs_at_initialization():
    p = TRACTOR
    slave = started(p, speed=50.0, x0=-100.0)
    x = slave.get_real(vr(slave, [f"wheelset[{k}].x" for k in range(1, 5)]))
    # front offsets L_c/2 − (±s ± d) from Table 2: 2.45, 4.95, 19.825, 22.325 m
    np.testing.assert_allclose(x, -100.0 - np.array([2.45, 4.95, 19.825, 22.325]), rtol=1e-12)
    share = p.g * (p.m_c / 4 + p.m_t / 2 + p.m_w)  # paper Eq. (7)
    for k in range(1, 5):
        fz, fz_s, fy, m, j = slave.get_real(
            vr(slave, [f"wheelset[{k}].{s}" for s in ("Fz", "Fz_s", "Fy", "m", "J")])
        )
        assert (fz, fz_s, fy, m, j) == (pytest.approx(share, rel=1e-12),
                                        pytest.approx(share, rel=1e-12), 0.0, p.m_w, p.J_wx)


def test_outputs_follow_parameters_set_during_initialization():
    slave = Vehicle(instance_name="t")
    slave.enter_initialization_mode()
    slave.set_real(vr(slave, ["m_c", "x0"]), [40_000.0, 7.0])
    fz, x1 = slave.get_real(vr(slave, ["wheelset[1].Fz", "wheelset[1].x"]))
    p = TRAILER
    assert fz == pytest.approx(p.g * (40_000.0 / 4 + p.m_t / 2 + p.m_w), rel=1e-12)
    assert x1 == pytest.approx(7.0 - 2.45, rel=1e-12)


def test_do_step_equals_the_kernel():
    p, h, n = TRACTOR, 1e-3, 200
    speed, x0 = 50.0, -100.0
    slave = started(p, speed, x0)
    model = VehicleModel(p, h)
    inputs = harmonic_inputs(n, h, np.random.default_rng(3))
    vr_in, vr_out = vr(slave, INPUTS), vr(slave, OUTPUTS)
    for i in range(n):
        slave.set_real(vr_in, inputs[i].tolist())
        assert slave.do_step(i * h, h)
        row = inputs[i].reshape(4, 3, 3)  # wheelset, (disp, vel, acc), (y, θ, z)
        model.step(row[:, 0].ravel(), row[:, 1].ravel(), row[:, 2].ravel())
    out = dict(zip(OUTPUTS, slave.get_real(vr_out)))
    F, F_s = model.wheel_forces()
    t = n * h
    for k in range(4):
        assert out[f"wheelset[{k + 1}].x"] == pytest.approx(
            x0 + speed * t - p.wheelset_offsets()[k], rel=1e-12
        )
        for j, (f, f_s) in enumerate((("Fy", "Fy_s"), ("Mx", "Mx_s"), ("Fz", "Fz_s"))):
            assert out[f"wheelset[{k + 1}].{f}"] == F[3 * k + j]
            assert out[f"wheelset[{k + 1}].{f_s}"] == F_s[3 * k + j]
    for b, body in enumerate(("body", "bogie[1]", "bogie[2]")):
        for j, (d, a) in enumerate(
            (("y", "ay"), ("roll", "aroll"), ("yaw", "ayaw"), ("z", "az"), ("pitch", "apitch"))
        ):
            assert out[f"{body}.{d}"] == model.displacement[5 * b + j]
            assert out[f"{body}.{a}"] == model.acceleration[5 * b + j]
    # the excitation really moved the car (the comparison above is not between zeros)
    assert np.abs(model.acceleration).max() > 1e-3


def test_changed_step_size_rebuilds_the_integrator():
    p = TRAILER
    slave = started(p)
    model = VehicleModel(p, 1e-3)
    inputs = harmonic_inputs(20, 1e-3, np.random.default_rng(5))
    vr_in = vr(slave, INPUTS)
    steps = np.array([1e-3] * 10 + [2.5e-3] * 10)
    starts = np.concatenate([[0.0], np.cumsum(steps)[:-1]])
    for i, (t, h) in enumerate(zip(starts, steps)):
        slave.set_real(vr_in, inputs[i].tolist())
        slave.do_step(t, h)
        if h != model.h:
            model.set_step_size(h)
        row = inputs[i].reshape(4, 3, 3)
        model.step(row[:, 0].ravel(), row[:, 1].ravel(), row[:, 2].ravel())
    assert slave.get_real(vr(slave, ["body.az"])) == [model.acceleration[3]]


def test_state_rollback_repeats_the_steps_exactly():
    slave = started()
    inputs = harmonic_inputs(30, 1e-3, np.random.default_rng(11))
    vr_in, vr_out = vr(slave, INPUTS), vr(slave, OUTPUTS)

    def run(first, last):
        for i in range(first, last):
            slave.set_real(vr_in, inputs[i].tolist())
            slave.do_step(i * 1e-3, 1e-3)
        return slave.get_real(vr_out)

    run(0, 10)
    state = slave._get_fmu_state()
    first = run(10, 30)
    slave._set_fmu_state(state)
    assert slave.get_real(vr_out) != first
    assert run(10, 30) == first
    # the state survives serialisation too
    blob = Vehicle._fmu_state_to_bytes(state)
    slave._set_fmu_state(Vehicle._fmu_state_from_bytes(blob))
    assert run(10, 30) == first


def test_nan_input_is_rejected_naming_the_variable():
    slave = started()
    with pytest.raises(FmiInputError, match=r"wheelset\[2\]\.vz must be finite"):
        slave.set_real(vr(slave, ["wheelset[1].z", "wheelset[2].vz"]), [0.0, math.nan])


def test_non_positive_parameter_is_rejected_naming_it():
    slave = Vehicle(instance_name="t")
    slave.enter_initialization_mode()
    slave.set_real(vr(slave, ["k2z"]), [0.0])
    with pytest.raises(FmiInputError, match="k2z must be positive, got 0.0 N/m"):
        slave.exit_initialization_mode()


def test_negative_speed_is_rejected():
    slave = Vehicle(instance_name="t")
    slave.set_real(vr(slave, ["speed"]), [-3.0])
    slave.enter_initialization_mode()
    with pytest.raises(FmiInputError, match="speed must be non-negative, got -3.0 m/s"):
        slave.exit_initialization_mode()


def test_parameters_are_fixed_after_initialization():
    slave = started()
    with pytest.raises(FmiInputError, match="k1z is a fixed parameter"):
        slave.set_real(vr(slave, ["wheelset[1].z", "k1z"]), [0.0, 1e6])


def test_outputs_cannot_be_set():
    slave = started()
    with pytest.raises(FmiInputError, match=r"body\.az is an output"):
        slave.set_real(vr(slave, ["body.az"]), [1.0])
