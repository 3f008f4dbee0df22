"""The kernels' names are the FMUs' interface: a master may build every FMI address from them.

The vehicle's wheelset inputs and the bridge's contact outputs are connected by name, so the two
kernels must list the same motion quantities in the same order; and every variable of the two
adapters must be one the kernels' constants spell (``docs/interfaces.md`` lists them).
"""

import numpy as np

from fmus.bridge import kernel as bridge
from fmus.bridge.tb_bridge_slave import N_CONTACTS, N_SPANS_MONITORED, Bridge
from fmus.vehicle import matrices as vehicle
from fmus.vehicle.params import TRACTOR, VehicleParams
from fmus.vehicle.tb_vehicle_slave import Vehicle


def _names(slave, causality):
    return [v.name for v in slave.table.variables if v.kind == causality]


def test_wheelset_inputs_are_the_bridge_contact_outputs():
    # docs/interfaces.md: contact[c].{y, roll, z, vy, vroll, vz, ay, aroll, az} feed
    # wheelset[k].<same name>
    assert vehicle.WHEELSET_MOTION_NAMES == bridge.CONTACT_MOTION_NAMES
    assert vehicle.WHEELSET_MOTION_NAMES == ("y", "roll", "z", "vy", "vroll", "vz",
                                             "ay", "aroll", "az")


def test_bridge_variables_are_built_from_the_kernel_names():
    slave = Bridge(instance_name="names")
    contacts = range(1, N_CONTACTS + 1)
    assert _names(slave, "input") == [f"contact[{c}].{q}" for q in bridge.CONTACT_INPUT_NAMES
                                      for c in contacts]
    assert _names(slave, "output") == (
        [f"contact[{c}].{q}" for q in bridge.CONTACT_MOTION_NAMES for c in contacts]
        + [f"span[{s}].mid.{q}" for s in range(1, N_SPANS_MONITORED + 1)
           for q in bridge.MONITOR_NAMES])


def test_an_unused_slot_starts_off_the_bridge():
    slave = Bridge(instance_name="off")
    x = slave.table.values[[slave.table.index[f"contact[{c}].x"] for c in (1, N_CONTACTS)]]
    assert np.all(x == bridge.OFF_BRIDGE_X)
    # off the bridge is before its start, whatever the bridge's length
    assert bridge.OFF_BRIDGE_X < 0.0


def test_vehicle_variables_are_built_from_the_kernel_names():
    slave = Vehicle(instance_name="names")
    wheelsets = range(1, vehicle.N_WHEELSETS + 1)
    assert sorted(_names(slave, "input")) == sorted(
        f"wheelset[{k}].{q}" for k in wheelsets for q in vehicle.WHEELSET_MOTION_NAMES)
    outputs = set(_names(slave, "output"))
    expected = {f"{b}.{q}" for b in vehicle.BODY_NAMES for q in vehicle.BODY_OUTPUT_NAMES}
    expected |= {f"wheelset[{k}].{f}{s}" for k in wheelsets
                 for f in vehicle.WHEEL_FORCE_NAMES for s in ("", "_s")}
    expected |= {f"wheelset[{k}].{q}" for k in wheelsets for q in ("x", "m", "J")}
    expected |= {f"wheelset[{k}].{q}" for k in wheelsets for q in vehicle.WHEEL_CONTACT_NAMES}
    assert outputs == expected
    assert set(vehicle.DOF_NAMES) == {f"{b}.{q}" for b in vehicle.BODY_NAMES
                                      for q in vehicle.BODY_DOF_NAMES}
    assert len(vehicle.DOF_NAMES) == vehicle.N_FREE == 15
    assert len(vehicle.WHEELSET_DOF_NAMES) == len(vehicle.FORCE_NAMES) == vehicle.N_WHEELSET == 12


def test_wheelset_offsets_by_hand():
    # Table 2: s = 17.375/2, d = 1.25, L_c = 24.775 m; the front wheelset is L_c/2 − (s + d)
    # behind the car's front end, the rear one L_c/2 + s + d.
    s, d, half = 17.375 / 2, 1.25, 24.775 / 2
    np.testing.assert_allclose(TRACTOR.wheelset_offsets(),
                               [half - s - d, half - s + d, half + s - d, half + s + d],
                               rtol=1e-12)
    longer = TRACTOR.replace(L_c=30.0)
    assert isinstance(longer, VehicleParams)
    np.testing.assert_allclose(longer.wheelset_offsets() - TRACTOR.wheelset_offsets(),
                               (30.0 - 24.775) / 2, rtol=1e-12)


def test_wheelset_offsets_behind_the_train_front():
    # The third car of a train of 24.775 m cars: its front is 2 × 24.775 m behind the train's.
    front = 2 * 24.775
    np.testing.assert_allclose(TRACTOR.wheelset_offsets(front), front + TRACTOR.wheelset_offsets(),
                               rtol=1e-15)
    # evaluated as (front + L_c/2) − x_k, the centre first: the sum a train layout forms
    s, d = TRACTOR.s, TRACTOR.d
    by_centre = (front + 0.5 * TRACTOR.L_c) + np.array([-s - d, -s + d, s - d, s + d])
    assert np.array_equal(TRACTOR.wheelset_offsets(front), by_centre)


def test_a_kernel_names_the_bad_parameter_as_an_attribute():
    """The study maps a refusal to its setting by ``ParameterError.parameter`` (no message
    parsing): one parameter of each kernel, and the cross-parameter checks, which name the
    parameter the message is about."""
    import pytest

    from fmus.errors import ParameterError

    cases = [(lambda: TRACTOR.replace(k1z=-3.0), "k1z", "must be positive, got -3.0 N/m"),
             (lambda: TRACTOR.replace(d=TRACTOR.s), "d", "must be smaller than s"),
             (lambda: TRACTOR.replace(L_c=1.0), "L_c", "must be at least 2 (s + d)"),
             (lambda: bridge.BridgeParams(n_elements=1), "n_elements", "must be an integer >= 2"),
             (lambda: bridge.BridgeParams(damping_ratio=1.0), "damping_ratio", "must be in [0, 1)")]
    for make, parameter, requirement in cases:
        with pytest.raises(ParameterError) as info:
            make()
        assert info.value.parameter == parameter
        assert info.value.requirement.startswith(requirement)
        assert str(info.value) == f"{parameter} {info.value.requirement}"
