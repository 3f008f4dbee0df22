"""``Bridge(Fmi2Slave)`` in-process: the adapter moves the kernel's numbers unchanged."""

import numpy as np
import pytest

from fmus.bridge import kernel
from fmus.bridge.kernel import OFF_BRIDGE_X
from fmus.bridge.tb_bridge_slave import INTEGER_PARAMETERS, N_CONTACTS, N_SPANS_MONITORED, Bridge
from fmus.slave_support import FmiInputError


def contact_vrs(slave, quantity):
    return slave.table.slice([f"contact[{c}].{quantity}" for c in range(1, N_CONTACTS + 1)]).tolist()


def started(**parameters):
    slave = Bridge(instance_name="t")
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    for name, value in parameters.items():
        set_parameter(slave, name, value)
    slave.exit_initialization_mode()
    return slave


def set_parameter(slave, name, value):
    """fmi2SetInteger for the Integer parameters, fmi2SetReal for the others."""
    if name in INTEGER_PARAMETERS:
        slave.set_integer([slave.table.index[name]], [value])
    else:
        slave.set_real([slave.table.index[name]], [value])


def real_vrs(slave):
    return [i for i, n in enumerate(slave.table.names) if n not in INTEGER_PARAMETERS]


def test_names_follow_the_interface_contract():
    slave = Bridge(instance_name="t")
    names = set(slave.table.names)
    for name in ("n_spans", "EI_y", "GI_t", "I_0", "h4", "n_modes", "contact[1].x",
                 f"contact[{N_CONTACTS}].J", "contact[1].vroll", "contact[5].az",
                 "span[1].mid.z", f"span[{N_SPANS_MONITORED}].mid.roll", "span[2].mid.ay"):
        assert name in names
    assert slave.table.values[slave.table.index["contact[7].x"]] == OFF_BRIDGE_X


def test_outputs_equal_the_kernel():
    slave = started(n_spans=2)
    ref = kernel.BridgeKernel(kernel.BridgeParams(n_spans=2), N_CONTACTS, 1e-3)
    rng = np.random.default_rng(3)
    x = np.where(np.arange(N_CONTACTS) < 10, rng.uniform(0, 64, N_CONTACTS), -50.0)
    loads = {q: rng.uniform(0.5, 1.5, N_CONTACTS) * s
             for q, s in (("Fy", 1e4), ("Mx", 1e3), ("Fz", 1e5), ("m", 2e3), ("J", 1e3))}
    slave.set_real(contact_vrs(slave, "x"), x.tolist())
    for q, v in loads.items():
        slave.set_real(contact_vrs(slave, q), v.tolist())
    ref.set_contacts(x)
    for n in range(4):
        assert slave.do_step(n * 1e-3, 1e-3)
        ref.step(*(loads[q] for q in ("Fy", "Mx", "Fz", "m", "J")))
    motion = ref.contact_motion()
    for row, q in enumerate(kernel.CONTACT_MOTION_NAMES):
        np.testing.assert_array_equal(slave.get_real(contact_vrs(slave, q)), motion[row])
    mon = ref.monitors()
    for s in range(2):
        for col, q in enumerate(kernel.MONITOR_NAMES):
            assert slave.get_real([slave.table.index[f"span[{s + 1}].mid.{q}"]])[0] == mon[s, col]
    # n_spans = 2 < 3 monitored spans: the third span's monitors read 0.
    assert slave.get_real([slave.table.index["span[3].mid.z"]]) == [0.0]
    assert mon[0, 0] != 0.0


def test_contact_outputs_follow_positions_without_a_step():
    slave = started()
    vx, vz, oz = (contact_vrs(slave, q) for q in ("x", "Fz", "z"))
    slave.set_real(vx[:1], [16.0])
    slave.set_real(vz[:1], [1e5])
    for n in range(20):
        slave.do_step(n * 1e-3, 1e-3)
    at_16 = slave.get_real(oz[:2])
    slave.set_real(vx[1:2], [16.0])  # a second contact moved onto the same point, no step
    after = slave.get_real(oz[:2])
    assert at_16[1] == 0.0  # it was off the bridge
    assert after[1] == pytest.approx(after[0], rel=1e-12)
    assert after[0] == at_16[0] < 0.0


def test_unconnected_slots_do_nothing():
    slave = started()
    slave.set_real(contact_vrs(slave, "Fz"), [1e5] * N_CONTACTS)  # positions left at start
    for n in range(5):
        slave.do_step(n * 1e-3, 1e-3)
    assert not any(slave.get_real(slave._monitors.tolist()))


def test_nan_and_infinite_inputs_are_rejected_by_name():
    slave = started()
    with pytest.raises(FmiInputError, match=r"contact\[3\]\.x must be finite"):
        slave.set_real([contact_vrs(slave, "x")[2]], [float("nan")])
    with pytest.raises(FmiInputError, match=r"contact\[4\]\.Fz must be finite"):
        slave.set_real([contact_vrs(slave, "Fz")[3]], [float("inf")])


@pytest.mark.parametrize("name, value, message", [
    ("EI_y", 0.0, "EI_y must be positive"),
    ("n_spans", 0, "n_spans must be"),
    ("GI_t", -2.0, "GI_t must be positive"),
])
def test_bad_parameters_fail_initialization_naming_them(name, value, message):
    slave = Bridge(instance_name="t")
    slave.enter_initialization_mode()
    set_parameter(slave, name, value)
    with pytest.raises(FmiInputError, match=message):
        slave.exit_initialization_mode()


def test_parameters_are_fixed_after_initialization():
    slave = started()
    with pytest.raises(FmiInputError, match="EI_y is a fixed parameter"):
        slave.set_real([slave.table.index["EI_y"]], [1e11])


def test_fmu_state_rollback_repeats_a_step():
    slave = started()
    slave.set_real(contact_vrs(slave, "x")[:2], [10.0, 40.0])
    slave.set_real(contact_vrs(slave, "Fz")[:2], [1e5, 1e5])
    slave.set_real(contact_vrs(slave, "m")[:2], [2e3, 2e3])
    for n in range(3):
        slave.do_step(n * 1e-3, 1e-3)
    state = slave._get_fmu_state()
    restored = Bridge._fmu_state_from_bytes(Bridge._fmu_state_to_bytes(state))  # JSON round trip
    slave.do_step(3e-3, 1e-3)
    first = slave.get_real(real_vrs(slave))
    slave._set_fmu_state(restored)
    slave.set_real(contact_vrs(slave, "x")[:1], [70.0])  # a trial the master then rolls back
    slave.do_step(3e-3, 1e-3)
    slave._set_fmu_state(restored)
    slave.do_step(3e-3, 1e-3)
    assert slave.get_real(real_vrs(slave)) == first
