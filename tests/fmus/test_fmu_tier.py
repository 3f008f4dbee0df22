"""The built FMUs, driven by FMPy, by libcosim and by a non-Python host (ecos).

These tests build ``Vehicle.fmu`` and ``Bridge.fmu`` into a temporary folder and check them against
the FMI standard (FMPy's validation), the public variable names of ``docs/interfaces.md``,
closed-form checks (static wheel loads, train positions) and the in-process slaves.
"""

import csv
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu


G = 9.81

TRAILER_STATIC_LOAD = G * (44000 / 4 + 2400 / 2 + 2400)  # g(M_c/4 + M_t/2 + m_w), Table 2 trailer


@pytest.fixture(scope="module")
def vehicle_fmu(fmu_dir):
    return fmu_dir / "Vehicle.fmu"


@pytest.fixture(scope="module")
def bridge_fmu(fmu_dir):
    return fmu_dir / "Bridge.fmu"


def variables(fmu):
    md = read_model_description(str(fmu))
    return {v.name: v for v in md.modelVariables}


@pytest.mark.parametrize("name", ["Vehicle.fmu", "Bridge.fmu"])
def test_fmu_passes_fmpy_validation(fmu_dir, name):
    problems = validate_fmu(str(fmu_dir / name))
    assert problems == []


def test_vehicle_interface_names(vehicle_fmu):
    # docs/interfaces.md, "Vehicle.fmu"
    v = variables(vehicle_fmu)
    params = ["m_c", "J_cx", "J_cy", "J_cz", "m_t", "J_tx", "J_ty", "J_tz", "m_w", "J_wx",
              "k1z", "k1y", "c1z", "c1y", "k2z", "k2y", "c2z", "c2y",
              "s", "d", "d1", "d2", "b", "h1", "h2", "h3", "L_c", "speed", "x0", "g"]
    for p in params:
        assert v[p].causality == "parameter", p
    for k in range(1, 5):
        for q in ["y", "roll", "z", "vy", "vroll", "vz", "ay", "aroll", "az"]:
            assert v[f"wheelset[{k}].{q}"].causality == "input"
        for q in ["x", "Fy", "Mx", "Fz", "Fy_s", "Mx_s", "Fz_s", "m", "J"]:
            assert v[f"wheelset[{k}].{q}"].causality == "output"
    for body in ["body", "bogie[1]", "bogie[2]"]:
        for q in ["y", "roll", "yaw", "z", "pitch", "ay", "aroll", "ayaw", "az", "apitch"]:
            assert v[f"{body}.{q}"].causality == "output"
    # every description states its unit
    assert all(var.description and var.description.rstrip().endswith("]") for var in v.values())


def test_bridge_interface_names(bridge_fmu):
    # docs/interfaces.md, "Bridge.fmu"; Nc = 32 by default
    v = variables(bridge_fmu)
    params = ["n_spans", "span_length", "n_elements", "m", "EI_y", "EI_z", "GI_t", "I_0", "rho",
              "E", "damping_ratio", "e", "h4", "n_modes"]
    for p in params:
        assert v[p].causality == "parameter", p
    for c in (1, 32):
        for q in ["x", "Fy", "Mx", "Fz", "m", "J"]:
            assert v[f"contact[{c}].{q}"].causality == "input"
        for q in ["y", "roll", "z", "vy", "vroll", "vz", "ay", "aroll", "az"]:
            assert v[f"contact[{c}].{q}"].causality == "output"
    assert "contact[33].x" not in v
    for s in (1, 2, 3):
        for q in ["z", "az", "y", "ay", "roll"]:
            assert v[f"span[{s}].mid.{q}"].causality == "output"
    assert all(var.description and var.description.rstrip().endswith("]") for var in v.values())


def test_bridge_contact_count_is_a_build_option(tmp_path):
    from fmus.build import build_bridge

    fmu = build_bridge(tmp_path, n_contacts=40)
    v = variables(fmu)
    assert "contact[40].Fz" in v and "contact[41].Fz" not in v


def harmonic_input(times, amp=1e-3, freq=1.5):
    """Harmonic wheelset motion with exact rates: z = A sin(2πft) on all four wheelsets, a lateral
    y = A sin(2π·0.8t) anti-phase between the bogies (it yaws the body) and a roll
    θ = A sin(2π·3t) [rad] on wheelsets 1 and 3 (cross-level)."""
    names = []
    cols = [times]
    for k in range(1, 5):
        for q, a, f in (("z", amp, freq), ("y", amp if k < 3 else -amp, 0.8),
                        ("roll", amp if k % 2 else 0.0, 3.0)):
            w = 2 * np.pi * f
            names += [f"wheelset[{k}].{q}", f"wheelset[{k}].v{q}", f"wheelset[{k}].a{q}"]
            cols += [a * np.sin(w * times), a * w * np.cos(w * times), -a * w**2 * np.sin(w * times)]
    dtype = [("time", float)] + [(n, float) for n in names]
    return np.array(list(zip(*cols)), dtype=dtype)


def in_process_vehicle(inputs, h, outputs):
    """The same inputs through the in-process slave: FMPy applies the input at t_n before doStep(t_n, h)."""
    from fmus.vehicle.tb_vehicle_slave import Vehicle

    slave = Vehicle(instance_name="reference")
    names = [n for n in inputs.dtype.names if n != "time"]
    index = {v.name: v.value_reference for v in slave.vars.values()}
    vr_in = [index[n] for n in names]
    vr_out = [index[n] for n in outputs]
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    # FMPy sets the inputs at t_0 in initialization mode: the car starts at rest under them
    slave.set_real(vr_in, [float(inputs[name][0]) for name in names])
    slave.exit_initialization_mode()
    rows = [slave.get_real(vr_out)]
    t = inputs["time"]
    for n in range(len(t) - 1):
        slave.set_real(vr_in, [float(inputs[name][n]) for name in names])
        slave.do_step(n * h, h)
        rows.append(slave.get_real(vr_out))
    return np.array(rows)


def test_vehicle_simulate_fmu_with_inputs_equals_in_process_slave(vehicle_fmu):
    h, stop = 1e-3, 0.5
    times = np.arange(0, stop + h / 2, h)
    signal = harmonic_input(times)
    outputs = ["body.z", "body.az", "body.ay", "body.aroll", "body.ayaw", "wheelset[1].Fz",
               "wheelset[1].Fz_s", "wheelset[1].Fy", "wheelset[3].Mx", "wheelset[1].x"]
    res = simulate_fmu(str(vehicle_fmu), start_time=0, stop_time=stop, step_size=h,
                       output_interval=h, input=signal, output=outputs)
    ref = in_process_vehicle(signal, h, outputs)
    n = min(len(res), len(ref))
    for j, name in enumerate(outputs):
        np.testing.assert_allclose(res[name][:n], ref[:n, j], rtol=1e-12, atol=1e-12, err_msg=name)
    # the car moved: the wheel loads and the body's sway, roll and yaw respond to the input
    assert np.ptp(res["wheelset[1].Fz"]) > 100.0
    assert np.ptp(res["wheelset[1].Fy"]) > 100.0 and np.ptp(res["wheelset[3].Mx"]) > 100.0
    assert min(np.ptp(res[n]) for n in ("body.ay", "body.aroll", "body.ayaw")) > 1e-4


def test_vehicle_static_wheel_load_and_position_in_fmpy(vehicle_fmu):
    # rigid, smooth track: static load g(M_c/4 + M_t/2 + m_w) (Eq. 7) and x = x0 + v t - offset
    speed, x0 = 50.0, 10.0
    res = simulate_fmu(str(vehicle_fmu), stop_time=0.2, step_size=1e-3, output_interval=1e-3,
                       start_values={"speed": speed, "x0": x0},
                       output=["wheelset[1].Fz", "wheelset[4].Fz", "wheelset[1].x", "wheelset[4].x"])
    np.testing.assert_allclose(res["wheelset[1].Fz"], TRAILER_STATIC_LOAD, rtol=1e-12)
    np.testing.assert_allclose(res["wheelset[4].Fz"], TRAILER_STATIC_LOAD, rtol=1e-12)
    # first wheelset: (L_c - 2s - 2d)/2 behind the front (24.775, 17.375, 2.5 m; Table 2)
    front_offset = (24.775 - 17.375 - 2.5) / 2
    np.testing.assert_allclose(res["wheelset[1].x"], x0 + speed * res["time"] - front_offset, atol=1e-9)
    np.testing.assert_allclose(res["wheelset[1].x"] - res["wheelset[4].x"], 17.375 + 2.5, atol=1e-9)


def test_bridge_static_load_deflection_in_fmpy(bridge_fmu):
    # A constant 100 kN wheel load parked at mid-span of span 1, applied from t = 0 to a damped
    # bridge: the mid-span deflection oscillates about PL³/48EI (Euler–Bernoulli, simply supported).
    P, L, EI = 1e5, 32.0, 377.4e9
    static = P * L**3 / (48 * EI)
    res = simulate_fmu(str(bridge_fmu), stop_time=4.0, step_size=1e-3, output_interval=1e-3,
                       start_values={"contact[1].x": L / 2, "contact[1].Fz": P,
                                     "damping_ratio": 0.05},
                       output=["span[1].mid.z", "span[2].mid.z"])
    tail = res["span[1].mid.z"][res["time"] > 3.0]
    np.testing.assert_allclose(tail.mean(), -static, rtol=0.01)
    assert np.max(np.abs(res["span[2].mid.z"])) == 0.0


def test_bad_parameter_gives_fmi_error_naming_it(vehicle_fmu):
    from fmpy.fmi1 import FMICallException

    messages = []

    def logger(*args):
        messages.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1]))

    with pytest.raises(FMICallException):
        simulate_fmu(str(vehicle_fmu), stop_time=0.01, step_size=1e-3,
                     start_values={"k1z": -1.0}, logger=logger, debug_logging=True)
    assert any("k1z" in m for m in messages), messages


def test_nan_input_gives_fmi_error_naming_it(vehicle_fmu):
    from fmpy.fmi1 import FMICallException

    messages = []

    def logger(*args):
        messages.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1]))

    signal = np.array([(0.0, np.nan), (0.01, np.nan)], dtype=[("time", float), ("wheelset[2].z", float)])
    with pytest.raises(FMICallException):
        simulate_fmu(str(vehicle_fmu), stop_time=0.01, step_size=1e-3, input=signal,
                     logger=logger, debug_logging=True)
    assert any("wheelset[2].z" in m for m in messages), messages


def test_fmus_are_self_contained(fmu_dir, tmp_path):
    """Run both FMUs where the project cannot be imported (its packages blocked in sys.modules)."""
    script = textwrap.dedent(f"""
        import sys
        for name in ("fmus", "orchestrator", "pdem"):
            sys.modules[name] = None   # any import of the project now fails
        from fmpy import simulate_fmu
        r = simulate_fmu({str(fmu_dir / 'Vehicle.fmu')!r}, stop_time=0.01, step_size=1e-3,
                         output=["wheelset[1].Fz"])
        b = simulate_fmu({str(fmu_dir / 'Bridge.fmu')!r}, stop_time=0.01, step_size=1e-3,
                         start_values={{"contact[1].x": 16.0, "contact[1].Fz": 1e5}},
                         output=["span[1].mid.z"])
        print(r["wheelset[1].Fz"][-1], b["span[1].mid.z"][-1], flush=True)
    """)
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    fz, z = map(float, out.stdout.split())
    assert fz == pytest.approx(TRAILER_STATIC_LOAD, rel=1e-12)
    assert z < 0.0


def test_two_fmus_bundle_private_packages(fmu_dir):
    from fmus.build import HERE

    for name, lib in (("Vehicle.fmu", "tb_vehicle_lib"), ("Bridge.fmu", "tb_bridge_lib")):
        with zipfile.ZipFile(fmu_dir / name) as z:
            names = z.namelist()
        assert f"resources/{lib}/newmark.py" in names
        assert not any(n.startswith("resources/fmus/") for n in names)
        # every kernel module of fmus/<kernel>/ travels with the FMU (params, matrices, solvers…)
        kernel = lib[3:-4]
        modules = [m.name for m in (HERE / kernel).glob("*.py") if m.name != f"tb_{kernel}_slave.py"]
        assert len(modules) >= 4
        for module in modules:
            assert f"resources/{lib}/{kernel}/{module}" in names


#: The raised-wheelset case of the host tests: the trailer (the FMU's start values) at 40 m/s with
#: wheelset 1 lifted by 1 mm and held there from the start; the car starts at rest (x = 0) under
#: it, so the body rises over about 2 s towards a quarter of the lift.
RAISED = {"speed": 40.0, "wheelset[1].z": 1e-3}
BODY = ("body.z", "body.pitch", "body.az", "body.apitch")


def raised_wheelset_slave(n_steps, h, outputs):
    """The raised-wheelset case through the in-process slave, shape (n_steps, len(outputs)).

    Row ``n`` is read after ``n + 1`` steps. The lift is set in initialization mode and never
    changes, so every master feeds it the same way: the one-step input lag of a generic master
    (README, "Behaviour of the FMU") does not arise.
    """
    from fmus.vehicle.tb_vehicle_slave import Vehicle

    slave = Vehicle(instance_name="reference")
    index = {v.name: v.value_reference for v in slave.vars.values()}
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.set_real([index[n] for n in RAISED], list(RAISED.values()))
    slave.exit_initialization_mode()
    vr = [index[n] for n in outputs]
    rows = []
    for n in range(n_steps):
        slave.do_step(n * h, h)
        rows.append(slave.get_real(vr))
    return np.array(rows)


def test_vehicle_in_libcosim(vehicle_fmu):
    """libcosim (an independent FMI master) drives the vehicle with a raised wheelset.

    Reference: the in-process slave fed the same way. Both run the same kernel on the same
    inputs, so they agree to round-off; tolerance 1e-9 of each channel's peak.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    h, n_steps = 1e-3, 2000
    h_ns = 1_000_000  # 1 ms in the integer nanoseconds libcosim counts time in
    execution = CosimExecution.from_step_size(step_size=h_ns)
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(vehicle_fmu), instance_name="car"))
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    execution.add_observer(observer)
    last = CosimObserver.create_last_value()
    execution.add_observer(last)
    for name, value in RAISED.items():
        execution.real_initial_value(index, refs[name], value)
    for name in BODY:
        observer.start_time_series(index, refs[name], CosimVariableType.REAL)
    execution.simulate_until(target_time=n_steps * h_ns)
    ref = raised_wheelset_slave(n_steps, h, BODY)
    for j, name in enumerate(BODY):
        _, steps, values = observer.time_series_real_samples(index, refs[name], 1, n_steps)
        steps, values = np.asarray(steps), np.asarray(values)
        assert steps.size == n_steps and steps[0] == 1 and steps[-1] == n_steps
        peak = np.abs(ref[:, j]).max()
        assert peak > 0.0
        np.testing.assert_allclose(values, ref[steps - 1, j], rtol=0, atol=1e-9 * peak, err_msg=name)
    # the body has risen most of the way to the rigid-car position: a quarter of the lift
    # (one of four wheelsets; small-rotation kinematics), after 2 s of a 0.75 Hz bounce
    assert 0.6 * 0.25e-3 < ref[-1, 0] < 1.4 * 0.25e-3
    x, fz = last.last_real_values(index, [refs["wheelset[1].x"], refs["wheelset[2].Fz"]])
    front_offset = (24.775 - 17.375 - 2.5) / 2
    assert x == pytest.approx(40.0 * 2.0 - front_offset, abs=1e-6)


def test_vehicle_in_ecos_library(vehicle_fmu):
    """ecos's C++ engine (through ``ecospy``) drives the vehicle with a raised wheelset.

    The lift is an SSP-style parameter set applied before initialisation, like libcosim's
    initial value. Reference: the in-process slave, tolerance 1e-9 of each channel's peak.
    """
    from ecospy import EcosSimulation, EcosSimulationStructure

    h, n_steps = 1e-3, 500
    structure = EcosSimulationStructure()
    structure.add_model("car", str(vehicle_fmu))
    structure.add_parameter_set("raised", {f"car::{k}": v for k, v in RAISED.items()})
    sim = EcosSimulation(structure=structure, step_size=h)
    try:
        sim.init(parameter_set="raised")
        got = []
        for _ in range(n_steps):
            sim.step(1)
            got.append([sim.get_real(f"car::{name}") for name in BODY])
        assert sim.get_time() == pytest.approx(n_steps * h, abs=1e-12)
    finally:
        sim.terminate()
        sim.free()
    got = np.array(got)
    ref = raised_wheelset_slave(n_steps, h, BODY)
    for j, name in enumerate(BODY):
        peak = np.abs(ref[:, j]).max()
        assert peak > 0.0
        np.testing.assert_allclose(got[:, j], ref[:, j], rtol=0, atol=1e-9 * peak, err_msg=name)


def _libpython():
    name = sysconfig.get_config_var("LDLIBRARY")
    for d in (sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LIBPL")):
        if d and (Path(d) / name).exists():
            return Path(d) / name
    return None


RAISED_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="raised"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssd:System name="one_car">
    <ssd:Elements>
      <ssd:Component name="car" source="resources/Vehicle.fmu">
        <ssd:Connectors>
          <ssd:Connector name="wheelset[1].z" kind="input"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="raised">
                <ssv:Parameters>
{parameters}
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def test_vehicle_in_ecos_non_python_host(vehicle_fmu, tmp_path):
    """The README's recipe for a non-Python host (LD_PRELOAD libpython, PYTHONPATH to NumPy): the
    ``ecos`` binary runs the raised-wheelset case from an SSP file with a parameter set.

    Reference: the in-process slave. ecos's CSV prints six decimals, so a value is known to
    5e-7 of its unit: the body's motion (over 1 s, peaks 3.4e-4 m, 3.8e-5 rad, 0.010 m/s²) to
    that resolution (it would stay 0 if ``doStep`` did nothing), and the wheel loads, which
    carry the body's and bogies' motion through the suspension, to 1e-9 of the static load
    (5e-7 N is 3.5e-12 of it).
    """
    import ecospy

    binary = Path(ecospy.__file__).parent / "binaries" / "ecos"
    ecos = tmp_path / "ecos"
    shutil.copy2(binary, ecos)  # the wheel installs it without the executable bit
    ecos.chmod(0o755)
    libpython = _libpython()
    assert libpython is not None, "no shared libpython: this Python cannot host pythonfmu FMUs"
    env = dict(os.environ)
    env["LD_PRELOAD"] = str(libpython)
    env["PYTHONPATH"] = sysconfig.get_paths()["purelib"]
    parameters = "\n".join(f'                  <ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/>'
                           "</ssv:Parameter>" for k, v in RAISED.items())
    ssp = tmp_path / "raised.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", RAISED_SSD.format(parameters=parameters))
        z.write(vehicle_fmu, "resources/Vehicle.fmu")
    h, n_steps = 1e-3, 1000
    out = subprocess.run([str(ecos), "simulate", "--path", str(ssp), "--stepSize", str(h),
                          "--stopTime", str(n_steps * h), "--parameterSet", "raised"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    files = list(tmp_path.rglob("*.csv"))
    assert files, out.stdout
    with open(files[0]) as fh:
        rows = list(csv.DictReader(fh, skipinitialspace=True))

    def column(name):  # ecos: "instance::name[REAL]"
        key = next(k for k in rows[0] if k.strip() == f"car::{name}[REAL]")
        return np.array([float(r[key]) for r in rows])

    time = np.array([float(r[next(k for k in rows[0] if k.strip() == "time")]) for r in rows])
    steps = np.rint(time / h).astype(int)
    assert time[-1] == pytest.approx((n_steps - 1) * h, abs=1e-9)  # rows at t_0 .. t_{n-1}
    loads = [f"wheelset[{k}].Fz" for k in range(1, 5)]
    ref = raised_wheelset_slave(n_steps, h, BODY + tuple(loads))
    later = steps >= 1  # row at t_n holds the outputs after n steps
    for j, name in enumerate(BODY + tuple(loads)):
        got, want = column(name)[later], ref[steps[later] - 1, j]
        if name in BODY:
            assert np.abs(want).max() > 50 * 5e-7, name  # resolved: 50 units of the last digit
            np.testing.assert_allclose(got, want, rtol=0, atol=5e-7 * 1.001, err_msg=name)
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * TRAILER_STATIC_LOAD,
                                       err_msg=name)
    # the raised wheelset's load moved (by up to 1315 N), far beyond the 1e-9 comparison (1.4e-4 N)
    assert np.abs(column("wheelset[1].Fz") - TRAILER_STATIC_LOAD).max() > 100.0
