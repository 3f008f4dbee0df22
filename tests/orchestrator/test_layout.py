"""Train layout, time grid and wheel-rail interface against hand-computed values."""

import numpy as np
import pytest

from orchestrator.coupling.interface import WheelRailInterface
from orchestrator.coupling.layout import time_grid, train_layout
from orchestrator.config.study import load_study
from track.irregularity import HarmonicIrregularity

# ICE-3 geometry (Table 2): L_c = 24.775 m, s = 17.375/2 m, d = 1.25 m. Car body centre 12.3875 m
# behind the car front; wheelsets at 12.3875 -+ 8.6875 -+ 1.25 m behind it.
W1, W2, W3, W4 = 2.45, 4.95, 19.825, 22.325


def test_wheelset_offsets_by_hand():
    layout = train_layout(load_study().train.cars)
    assert layout.n_cars == 8 and layout.n_contacts == 32
    np.testing.assert_allclose(layout.wheelset_offsets[0], [W1, W2, W3, W4], atol=1e-12)
    # car i front at (i-1) L_c behind the train front
    np.testing.assert_allclose(layout.car_front_offsets, 24.775 * np.arange(8), atol=1e-12)
    np.testing.assert_allclose(layout.wheelset_offsets[7], 7 * 24.775 + np.array([W1, W2, W3, W4]),
                               atol=1e-12)
    # contact c = 4(i-1) + k: contact 6 is car 2, wheelset 2
    assert layout.contact_offsets[6 - 1] == pytest.approx(24.775 + W2)
    assert layout.length_to_last_wheelset == pytest.approx(7 * 24.775 + W4)


def test_unequal_car_lengths_stack_fronts():
    s = load_study(overrides={"train.cars": ["tractor", "trailer", "trailer"],
                              "train.overrides": {"1": {"L_c": 30.0}}})
    layout = train_layout(s.train.cars)
    np.testing.assert_allclose(layout.car_front_offsets, [0.0, 30.0, 54.775])
    # car 1: body centre 15 m behind its front
    np.testing.assert_allclose(layout.wheelset_offsets[0], [15 - 9.9375, 15 - 7.4375,
                                                            15 + 7.4375, 15 + 9.9375])


def test_time_grid_integer_steps_and_extent():
    s = load_study()
    grid = time_grid(s)
    # front starts at -L0 - run_in = -20 - 20 m; the last wheelset (195.75 m behind the front)
    # leaves x = 96 m after (96 + 195.75 + 40) / (240 / 3.6) = 4.97625 s; plus the 1 s tail:
    # 5976.25 steps of 1 ms -> 5977 steps.
    assert grid.x_start == -40.0
    assert grid.n_steps == 5977 and grid.n_instants == 5978
    n = np.arange(grid.n_instants)
    assert np.array_equal(grid.times, n * 1e-3)  # t_n = n h exactly, never accumulated
    assert grid.t(4000) == 4000 * 1e-3
    np.testing.assert_allclose(grid.front_positions, -40.0 + (240 / 3.6) * n * 1e-3, rtol=0,
                               atol=1e-12)
    last = grid.front_positions[-1] - train_layout(s.train.cars).length_to_last_wheelset
    assert 96.0 + (240 / 3.6) * 1.0 <= last < 96.0 + (240 / 3.6) * (1.0 + 1e-3)


def test_interface_precomputes_irregularity_and_signs():
    s = load_study(overrides={"train.cars": ["trailer"], "run.tail": 0.0})
    layout = train_layout(s.train.cars)
    grid = time_grid(s, layout)
    a, om, ph = np.zeros((3, 1)), np.ones((3, 1)), np.zeros((3, 1))
    a[:, 0] = [1e-3, 2e-4, 3e-3]           # y [m], theta [rad], z [m]
    om[:, 0] = [0.5, 0.7, 0.9]             # rad/m
    irr = HarmonicIrregularity(a, om, ph)  # r = A cos(Om x), no modulation
    m, j = np.full(4, 2400.0), np.full(4, 1200.0)
    itf = WheelRailInterface(layout, grid, irr, m, j)
    n, c = 1234, 2
    x = grid.front_positions[n] - layout.contact_offsets[c]
    assert itf.positions[n, c] == pytest.approx(x)
    v = grid.speed
    for row in range(3):
        A, O = a[row, 0], om[row, 0]
        assert itf.motion[n, row, c] == pytest.approx(A * np.cos(O * x))
        assert itf.motion[n, 3 + row, c] == pytest.approx(-v * A * O * np.sin(O * x))
        assert itf.motion[n, 6 + row, c] == pytest.approx(-v * v * A * O * O * np.cos(O * x))
    acc = itf.motion[n, 6:9, c]
    # docs/design.md: Fy -= m v^2 r_y'', Mx -= J v^2 r_theta'', Fz += m v^2 r_z''
    np.testing.assert_allclose(itf.loads[n, :, c], [-2400 * acc[0], -1200 * acc[1], 2400 * acc[2]])


def test_smooth_rail_has_no_irregularity_arrays():
    s = load_study(overrides={"train.cars": ["trailer"]})
    layout = train_layout(s.train.cars)
    itf = WheelRailInterface(layout, time_grid(s, layout), None)
    assert itf.motion is None and itf.loads is None
    assert itf.positions.shape[1] == 4


def test_channel_addresses_name_what_the_fmus_and_the_kernel_have(fmu_dir):
    """Every channel's address builds its public name back, names an output the built FMUs
    really have (read from their modelDescription.xml, not from our tables), and, for a body,
    a DOF of the vehicle kernel."""
    from fmpy import read_model_description

    from fmus.vehicle.matrices import DOF_NAMES
    from orchestrator.coupling.observers import channel_catalogue

    outputs = {name: {v.name for v in read_model_description(str(fmu_dir / name))
                      .modelVariables if v.causality == "output"}
               for name in ("Vehicle.fmu", "Bridge.fmu")}
    catalogue = channel_catalogue(2, 3)
    assert len(catalogue) == 3 * 5 + 2 * (3 * 10 + 4 * 3)
    for name, spec in catalogue.items():
        a = spec.address
        assert a.name == name and spec.variable == a.variable and spec.source == a.instance
        fmu = "Bridge.fmu" if a.subsystem == "bridge" else "Vehicle.fmu"
        assert a.variable in outputs[fmu], (name, a.variable)
        if a.subsystem in ("body", "bogie"):
            assert a.dof in DOF_NAMES
