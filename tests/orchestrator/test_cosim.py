"""The co-simulation master on the built FMUs: coupling algorithms, failures, reuse.

Reference figures: ``docs/coupling.md`` measured, on a reduced copy of this problem against
the monolithic solve, 0.07 % (Gauss-Seidel, predicted deck motion, mass on the bridge) and 17 %
(Jacobi, zero-order hold) of the peak span-1 mid-span acceleration at 1 ms; the iterative scheme
converges to the monolithic solution, so it is the reference here.
"""

import numpy as np
import pytest

from orchestrator.coupling.algorithms import ConvergenceError, make_algorithm
from orchestrator.engines.cosim import VEHICLE_OUTPUTS, CosimEngine
from orchestrator.coupling.interface import WheelRailInterface, irregularity_sample
from orchestrator.coupling.observers import Recorder
from orchestrator.fmi.slaves import FmiError, NonFiniteValueError
from orchestrator.config.study import load_study

from .conftest import SHORT


def _err(a, b):
    """Largest difference in % of the peak of ``a``."""
    return 100 * np.abs(a - b).max() / np.abs(a).max()


@pytest.fixture(scope="module")
def smooth_runs(fmu_dir):
    study = load_study(overrides=SHORT)
    out = {}
    for name in ("iterative", "gauss-seidel", "jacobi"):
        engine = CosimEngine(study, fmu_dir=fmu_dir, coupling=name)
        try:
            out[name] = engine.run(None)
        finally:
            engine.close()
    return out


def test_iterative_converges(smooth_runs):
    meta = smooth_runs["iterative"].meta
    assert meta["iterations_max"] <= 10  # the study's limit: it converged in every step
    assert meta["iterations_mean"] > 1.5  # it did iterate where the train is on the bridge


def test_gauss_seidel_close_to_iterative(default_smooth_runs):
    """The default coupling against the converged one, on the 8-car default case (smooth rail).

    Measured (% of the iterative peak): span-1 mid-span z 0.0007, az 0.127, car-1 body az 0.090,
    car-8 body az 0.113, dynamic part of wheelset 1's load 0.88. Tolerances: 0.2 % on
    the accelerations (margin 1.6 on the largest), 0.002 % on the deflection (margin 2.9),
    1.5 % on the dynamic wheel load (margin 1.7).
    """
    ref, gs = default_smooth_runs["iterative"], default_smooth_runs["gauss-seidel"]
    assert _err(ref.channels["bridge.span1.mid.z"], gs.channels["bridge.span1.mid.z"]) < 0.002
    for name in ("bridge.span1.mid.az", "bridge.span3.mid.az", "car1.body.az", "car8.body.az"):
        assert _err(ref.channels[name], gs.channels[name]) < 0.2, name
    fz_ref = ref.channels["car1.wheelset1.Fz"]
    fz_gs = gs.channels["car1.wheelset1.Fz"]
    assert _err(fz_ref - fz_ref[0], fz_gs - fz_ref[0]) < 1.5  # dynamic part of the wheel load


def test_jacobi_zero_order_hold_errs_on_acceleration(smooth_runs):
    # docs/coupling.md: Jacobi with zero-order hold errs by ~17 % of peak on the deck acceleration
    ref, jac = smooth_runs["iterative"], smooth_runs["jacobi"]
    assert 5.0 < _err(ref.channels["bridge.span1.mid.az"], jac.channels["bridge.span1.mid.az"])
    assert _err(ref.channels["bridge.span1.mid.z"], jac.channels["bridge.span1.mid.z"]) < 2.0


def test_static_wheel_load_and_deflection_sign(smooth_runs):
    r = smooth_runs["gauss-seidel"]
    # trailer, Table 2: g (M_c/4 + M_t/2 + m_w) = 9.81 (11000 + 1200 + 2400) on the rigid ground
    assert r.channels["car1.wheelset1.Fz"][0] == pytest.approx(9.81 * 14600.0, rel=1e-12)
    z = r.channels["bridge.span1.mid.z"]
    assert z.min() < -1e-4 and abs(z.min()) > 5 * z.max()  # the load pushes the deck down (z up)
    assert abs(z[-1]) < 0.2 * abs(z.min())  # the train has left: free vibration decays


def test_gauss_seidel_with_irregularity_close_to_iterative(fmu_dir):
    study = load_study(overrides={**SHORT, "track.irregularity": "vertical"})
    irr = irregularity_sample(study, seed=3)
    runs = {}
    for name in ("iterative", "gauss-seidel"):
        engine = CosimEngine(study, fmu_dir=fmu_dir, coupling=name)
        try:
            runs[name] = engine.run(irr)
        finally:
            engine.close()
    ref, gs = runs["iterative"], runs["gauss-seidel"]
    # measured 0.019 % (car body) and 0.058 % (deck) of peak; tolerance 0.2 % (margin 3.4)
    assert _err(ref.channels["car1.body.az"], gs.channels["car1.body.az"]) < 0.2
    assert _err(ref.channels["bridge.span1.mid.az"], gs.channels["bridge.span1.mid.az"]) < 0.2
    # the irregularity excites the car body well beyond the smooth-rail response
    assert np.abs(gs.channels["car1.body.az"]).max() > 0.01


def test_instance_reuse_after_reset_is_exact(fmu_dir):
    study = load_study(overrides=SHORT)
    engine = CosimEngine(study, fmu_dir=fmu_dir)
    try:
        first = engine.run(None)
        second = engine.run(None)  # fmi2Reset, parameters set again
    finally:
        engine.close()
    for name in ("bridge.span1.mid.az", "car1.body.az", "car1.wheelset4.Fz"):
        assert np.array_equal(first.channels[name], second.channels[name])


def _algorithm(engine, coupling, **options):
    system = engine.system
    system.initialize(engine.grid)
    interface = WheelRailInterface(engine.layout, engine.grid, None, system.wheelset_mass,
                                   system.wheelset_inertia)
    return make_algorithm(coupling, system, interface, (Recorder(engine.channels),), **options)


def test_nan_from_an_instance_stops_the_run_naming_it(fmu_dir):
    study = load_study(overrides=SHORT)
    engine = CosimEngine(study, fmu_dir=fmu_dir)
    try:
        alg = _algorithm(engine, "gauss-seidel")
        car, port = engine.system.vehicles[0], engine.system.veh_out_ports[0]
        real_get = car.get
        col = VEHICLE_OUTPUTS.index("body.az")

        def get_with_nan(p):
            real_get(p)
            if p is port and car.time >= 0.25:
                p.values[col] = np.nan

        car.get = get_with_nan
        with pytest.raises(NonFiniteValueError) as info:
            alg.run()
        err = info.value
        assert err.instance == "car1" and err.variable == "body.az"
        assert err.time == pytest.approx(0.251)  # t_{n+1} of the step that produced it
        assert "car1" in str(err) and "body.az" in str(err) and "0.251" in str(err)
    finally:
        engine.close()


def test_fmi_error_names_instance_time_and_call(fmu_dir):
    study = load_study(overrides=SHORT)
    engine = CosimEngine(study, fmu_dir=fmu_dir)
    try:
        system = engine.system
        system.initialize(engine.grid)
        car = system.vehicles[0]
        port = car.port(["wheelset[2].z"])
        port.values[0] = np.nan  # the vehicle rejects non-finite inputs with fmi2Error
        with pytest.raises(FmiError) as info:
            car.set(port)
        assert info.value.instance == "car1" and info.value.call == "fmi2SetReal"
        assert info.value.time == 0.0
    finally:
        engine.close()


def test_iterative_non_convergence_is_an_error(fmu_dir):
    study = load_study(overrides=SHORT)
    engine = CosimEngine(study, fmu_dir=fmu_dir)
    try:
        alg = _algorithm(engine, "iterative", max_iterations=2, tolerance=1e-300)
        with pytest.raises(ConvergenceError) as info:
            alg.run()
        # it fails once the wheels are on the bridge (front at x = -20 m at t = 0)
        assert info.value.time * engine.grid.speed - 20.0 > 0.0
        assert "did not converge in step" in str(info.value)
    finally:
        engine.close()


def test_vehicle_positions_match_the_train_layout(fmu_dir):
    study = load_study(overrides={**SHORT, "train.cars": ["tractor", "trailer"]})
    engine = CosimEngine(study, fmu_dir=fmu_dir)
    try:
        engine.system.initialize(engine.grid)  # raises if the FMUs' x disagree with the layout
        x = engine.system.vehicle_positions()
        np.testing.assert_allclose(x[4:], -20.0 - 24.775 - np.array([2.45, 4.95, 19.825, 22.325]))
    finally:
        engine.close()
