"""The built FMUs against the FMI 2.0 standard: model-description metadata, statuses, hosts.

The model description is parsed as XML (not through the project's variable list) and checked
against the FMI 2.0.4 rules (§2.2.2 units, §2.2.7 ``initial``, §2.2.8 ModelStructure) and against
an SI table written out here. Statuses are checked through FMPy's raw ``fmi2*`` functions in a
child process, so that a crash of the host is seen as such (exit by a signal) and not as a
failed assertion.
"""

import json
import os
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest


# SI base-unit exponents (kg, m, s, rad) of every unit the FMUs use, written out independently of
# fmus/slave_support.py (BIPM SI brochure, 9th ed., Table 4: N = kg m s^-2, Pa = N/m^2).
SI = {
    "1": {}, "m": {"m": 1}, "rad": {"rad": 1}, "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N.m2": {"kg": 1, "m": 3, "s": -2}, "Pa": {"kg": 1, "m": -1, "s": -2}, "m4": {"m": 4},
    "kg/m": {"kg": 1, "m": -1}, "kg/m3": {"kg": 1, "m": -3},
}


def description(fmu):
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def variables(root):
    """name → (1-based index, ScalarVariable element)."""
    return {v.get("name"): (i + 1, v) for i, v in enumerate(root.find("ModelVariables"))}


@pytest.mark.parametrize("name", ["Vehicle.fmu", "Bridge.fmu"])
def test_every_real_variable_has_an_si_unit(fmu_dir, name):
    root = description(fmu_dir / name)
    units = {}
    for unit in root.find("UnitDefinitions"):
        base = unit.find("BaseUnit")
        units[unit.get("name")] = {k: int(v) for k, v in base.attrib.items() if k != "factor"}
        assert float(base.get("factor", "1")) == 1.0 and float(base.get("offset", "0")) == 0.0
    for unit, exponents in units.items():
        assert exponents == SI[unit], unit
    reals = 0
    for var_name, (_, var) in variables(root).items():
        typed = var[0]
        if typed.tag == "Real":
            reals += 1
            assert typed.get("unit") in units, var_name
            # the unit stated in the description's brackets is the declared one
            bracket = var.get("description").rsplit("[", 1)[1].rstrip("]").replace(" ", ".")
            assert bracket == typed.get("unit"), var_name
        else:
            assert typed.tag == "Integer", var_name
    assert reals > 100


def test_display_units_for_deflections_and_wheel_loads(fmu_dir):
    for name, mm, kn in (("Vehicle.fmu", "body.z", "wheelset[1].Fz"),
                         ("Bridge.fmu", "span[1].mid.z", "contact[1].Fz")):
        root = description(fmu_dir / name)
        factors = {(u.get("name"), d.get("name")): float(d.get("factor"))
                   for u in root.find("UnitDefinitions") for d in u.findall("DisplayUnit")}
        assert factors[("m", "mm")] == 1000.0 and factors[("N", "kN")] == 1e-3
        var = variables(root)
        assert var[mm][1][0].get("displayUnit") == "mm"
        assert var[kn][1][0].get("displayUnit") == "kN"


def test_vehicle_outputs_are_calculated_initial_unknowns_without_feedthrough(fmu_dir):
    root = description(fmu_dir / "Vehicle.fmu")
    var = variables(root)
    outputs = {i for i, v in var.values() if v.get("causality") == "output"}
    assert len(outputs) == 78  # 4 wheelsets × 12 (x, Fy, Mx, Fz and their _s, m, J, Fz_left,
    # Fz_right, contact) + 3 bodies × 10
    for i, v in var.values():
        if i in outputs:
            # their values at t = 0 depend on parameters (x0, masses): FMI 2.0 Table 2.2.7
            assert v.get("initial") == "calculated" and "start" not in v[0].attrib, v.get("name")
    structure = root.find("ModelStructure")
    listed = {int(u.get("index")): u.get("dependencies") for u in structure.find("Outputs")}
    assert set(listed) == outputs
    assert set(listed.values()) == {""}  # the inputs act through the next step only
    initial = [int(u.get("index")) for u in structure.find("InitialUnknowns")]
    assert initial == sorted(outputs)  # ascending, exactly the calculated outputs (§2.2.8)


def test_bridge_structure_integers_and_feedthrough(fmu_dir):
    root = description(fmu_dir / "Bridge.fmu")
    var = variables(root)
    for name, default in (("n_spans", 3), ("n_elements", 20), ("n_modes", 32)):
        typed = var[name][1][0]
        assert typed.tag == "Integer" and typed.get("start") == str(default)
    structure = root.find("ModelStructure")
    assert structure.find("InitialUnknowns") is None  # the bridge starts at rest: all exact 0
    by_index = {i: n for n, (i, _) in var.items()}
    deps = {by_index[int(u.get("index"))]: u.get("dependencies")
            for u in structure.find("Outputs")}
    assert deps["contact[5].az"] == str(var["contact[5].x"][0])
    assert deps["contact[32].y"] == str(var["contact[32].x"][0])
    assert deps["span[2].mid.z"] == ""


@pytest.mark.parametrize("name", ["Vehicle.fmu", "Bridge.fmu"])
def test_default_experiment_step_is_the_studies_step(fmu_dir, name):
    exp = description(fmu_dir / name).find("DefaultExperiment")
    assert float(exp.get("stepSize")) == 1e-3 and float(exp.get("startTime")) == 0.0


# ---------------------------------------------------------------------------------- statuses

_DRIVER = textwrap.dedent("""
    import ctypes, json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, calloc, free)
    fmu, calls = sys.argv[1], json.loads(sys.argv[2])
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, text: messages.append((status, text.decode())))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="probe")
    slave.instantiate(callbacks=callbacks)
    f, c = slave._functions, slave.component
    out = []
    for call, *args in calls:
        del messages[:]
        if call in ("fmi2SetReal", "fmi2SetInteger"):
            names, values = args
            refs = [vr.get(n, 9999) for n in names]
            kind = ctypes.c_double if call == "fmi2SetReal" else ctypes.c_int
            status = f[call](c, (ctypes.c_uint * len(refs))(*refs), len(refs),
                             (kind * len(values))(*values))
        elif call == "fmi2SetupExperiment":
            status = f[call](c, 0, 0.0, 0.0, 0, 0.0)
        elif call == "fmi2DoStep":
            status = f[call](c, float(args[0]), float(args[1]), 1)
        else:
            status = f[call](c)
        out.append([call, status, " | ".join(m for _, m in messages)])
    slave.fmi2FreeInstance(c)
    print(json.dumps(out), flush=True)
""")

OK, ERROR = 0, 3
NAN = float("nan")


def drive(fmu, calls, tmp_path):
    """Run ``calls`` on one instance in a child process; ``[(call, status, messages)]``."""
    done = subprocess.run([sys.executable, "-c", _DRIVER, str(fmu), json.dumps(calls)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"host exited with {done.returncode}: {done.stderr[-2000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_vehicle_errors_are_fmi2error_naming_the_cause_and_never_crash(fmu_dir, tmp_path):
    init = [["fmi2SetupExperiment"], ["fmi2EnterInitializationMode"]]
    calls = (
        [["fmi2DoStep", 0.0, 1e-3]]                                   # before initialisation
        + init + [["fmi2SetReal", ["k1z"], [-3.0]], ["fmi2ExitInitializationMode"]]
        + [["fmi2DoStep", 0.0, 1e-3], ["fmi2Terminate"], ["fmi2Reset"]]  # after the error
        + init + [["fmi2ExitInitializationMode"]]
        + [["fmi2SetReal", ["wheelset[2].z"], [NAN]],
           ["fmi2SetReal", ["body.az"], [1.0]],
           ["fmi2SetReal", ["k1z"], [1e6]],
           ["fmi2SetReal", ["no such variable"], [0.0]],
           ["fmi2SetInteger", ["speed"], [3]],
           ["fmi2DoStep", 0.0, NAN], ["fmi2DoStep", 0.0, 0.0], ["fmi2DoStep", 0.0, -1e-3],
           ["fmi2DoStep", 5.0, 1e-3],
           ["fmi2DoStep", 0.0, 1e-3], ["fmi2DoStep", 1e-3, 1e-3],
           ["fmi2Terminate"], ["fmi2DoStep", 2e-3, 1e-3], ["fmi2Terminate"]]
    )
    expected = [
        (ERROR, "fmi2DoStep is not allowed in the instantiated state"),
        (OK, ""), (OK, ""), (OK, ""),
        (ERROR, "k1z must be positive, got -3.0 N/m"),
        (ERROR, "fmi2DoStep is not allowed in the error state"),
        (ERROR, "fmi2Terminate is not allowed in the error state"),
        (OK, ""), (OK, ""), (OK, ""), (OK, ""),
        (ERROR, "wheelset[2].z must be finite, got nan"),
        (ERROR, "body.az is an output and cannot be set"),
        (ERROR, "k1z is a fixed parameter and cannot be set after initialization"),
        (ERROR, "value reference 9999 does not exist"),
        (ERROR, "speed is a Real variable, not Integer"),
        (ERROR, "communicationStepSize must be positive and finite, got nan s"),
        (ERROR, "communicationStepSize must be positive and finite, got 0.0 s"),
        (ERROR, "communicationStepSize must be positive and finite, got -0.001 s"),
        (ERROR, "currentCommunicationPoint 5.0 s is not the FMU's time 0.0 s"),
        (OK, ""), (OK, ""), (OK, ""),
        (ERROR, "fmi2DoStep is not allowed in the terminated state"),
        (ERROR, "fmi2Terminate is not allowed in the terminated state"),
    ]
    result = drive(fmu_dir / "Vehicle.fmu", calls, tmp_path)
    assert len(result) == len(expected)
    for (call, status, text), (want, fragment) in zip(result, expected):
        assert status == want, (call, status, text)
        assert fragment in text, (call, text)


def test_bridge_integer_parameters_and_errors(fmu_dir, tmp_path):
    calls = [["fmi2SetupExperiment"], ["fmi2EnterInitializationMode"],
             ["fmi2SetReal", ["n_spans"], [2.0]],
             ["fmi2SetInteger", ["n_modes"], [-1]], ["fmi2ExitInitializationMode"],
             ["fmi2Reset"], ["fmi2SetupExperiment"], ["fmi2EnterInitializationMode"],
             ["fmi2SetInteger", ["n_spans", "n_modes"], [2, 8]],
             ["fmi2ExitInitializationMode"],
             ["fmi2SetInteger", ["n_spans"], [3]],
             ["fmi2SetReal", ["contact[3].Fz"], [float("inf")]],
             ["fmi2DoStep", 0.0, 1e-3], ["fmi2Terminate"]]
    expected = [OK, OK, ERROR, OK, ERROR, OK, OK, OK, OK, OK, ERROR, ERROR, OK, OK]
    result = drive(fmu_dir / "Bridge.fmu", calls, tmp_path)
    assert [r[1] for r in result] == expected, result
    assert "n_spans is an Integer variable, not Real" in result[2][2]
    assert "n_modes must be" in result[4][2]
    assert "n_spans is a fixed parameter" in result[10][2]
    assert "contact[3].Fz must be finite, got inf" in result[11][2]


def test_fmu_starts_from_the_start_values_of_its_own_description(fmu_dir, tmp_path):
    """An FMU copy whose description says speed = 40 m/s runs at 40 m/s in a host that sets no
    start value (FMI 2.0 §2.2.7: the start value is the FMU's initial value)."""
    from fmpy import simulate_fmu

    from orchestrator.fmi.ssp import fmu_with_start_values

    copy = tmp_path / "Vehicle.fmu"
    copy.write_bytes(fmu_with_start_values(fmu_dir / "Vehicle.fmu", {"speed": 40.0, "x0": 5.0}))
    res = simulate_fmu(str(copy), stop_time=0.1, step_size=1e-3, output=["wheelset[1].x"])
    front_offset = (24.775 - 17.375 - 2.5) / 2  # Table 2 trailer: (L_c - 2s - 2d)/2
    assert res["wheelset[1].x"][-1] == pytest.approx(5.0 + 40.0 * 0.1 - front_offset, abs=1e-9)


# ---------------------------------------------------------------------------------- hosts

def _ecos(tmp_path):
    import ecospy

    ecos = tmp_path / "ecos"
    shutil.copy2(Path(ecospy.__file__).parent / "binaries" / "ecos", ecos)
    ecos.chmod(0o755)
    return ecos


def test_non_python_host_without_ld_preload(fmu_dir, tmp_path):
    """ecos (C++) runs the FMU with no LD_PRELOAD: the FMU's guard loads libpython itself."""
    import sysconfig

    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    env["PYTHONPATH"] = sysconfig.get_paths()["purelib"]
    fmu = tmp_path / "Vehicle.fmu"
    shutil.copy2(fmu_dir / "Vehicle.fmu", fmu)
    done = subprocess.run([str(_ecos(tmp_path)), "simulate", "--path", str(fmu), "--stepSize",
                           "0.001", "--stopTime", "0.05"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "Vehicle.csv").is_file()


def test_missing_libpython_is_an_error_message_not_a_crash(fmu_dir, tmp_path):
    """A guard that finds no libpython (built with only missing ones to try) fails
    fmi2Instantiate with a message saying what to do; the non-Python host is not crashed."""
    from fmus.build import compile_guard

    fmu = tmp_path / "Vehicle.fmu"
    with zipfile.ZipFile(fmu_dir / "Vehicle.fmu") as src:
        guid = ET.fromstring(src.read("modelDescription.xml")).get("guid")
    guard = compile_guard(tmp_path / "Vehicle.so", 2, guid, soname="libpython-not-installed.so")
    with zipfile.ZipFile(fmu_dir / "Vehicle.fmu") as src, zipfile.ZipFile(fmu, "w") as dst:
        for item in src.infolist():
            if item.filename != "binaries/linux64/Vehicle.so":
                dst.writestr(item, src.read(item))
        dst.write(guard, "binaries/linux64/Vehicle.so")
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "TRAINBRIDGE_LIBPYTHON")}
    env["TRAINBRIDGE_LIBPYTHON"] = "/nonexistent/libpython.so"
    done = subprocess.run([str(_ecos(tmp_path)), "simulate", "--path", str(fmu), "--stepSize",
                           "0.001", "--stopTime", "0.01", "--logLevel", "debug"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300)
    # ecos 0.7 logs the instantiation failure (at debug level) and then goes on without the
    # instance: what matters here is that the process is not killed by a signal
    assert 0 <= done.returncode < 128, (done.returncode, done.stdout + done.stderr)
    text = done.stdout + done.stderr
    assert "fmi2Error" in text and "no libpython" in text and "LD_PRELOAD" in text, text[-3000:]


@pytest.mark.parametrize("name", ["Vehicle", "Bridge"])
def test_missing_numpy_is_named_in_the_hosts_log(fmu_dir, tmp_path, name):
    """A host Python without NumPy: fmi2Instantiate fails and the log names NumPy, the FMUs' one
    dependency (FMPy itself needs NumPy, so the module is blocked after FMPy has loaded)."""
    script = textwrap.dedent(f"""
        import sys
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                               fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               calloc, free)
        fmu = {str(fmu_dir / f'{name}.fmu')!r}
        md = read_model_description(fmu)
        unzipped = extract(fmu)
        sys.modules["numpy"] = None   # from here on, this interpreter has no NumPy
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(
            lambda env, name, status, category, text: print(status, text.decode()))
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                          modelIdentifier={name!r}, instanceName="probe")
        try:
            slave.instantiate(callbacks=callbacks)
        except Exception as exc:
            print("instantiate failed:", exc)
    """)
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "instantiate failed" in done.stdout
    assert f"{name}.fmu needs NumPy" in done.stdout, done.stdout[-2000:]
    assert "pip install numpy" in done.stdout, done.stdout[-2000:]


# Installed as ``sitecustomize`` on PYTHONPATH, so that SciPy is blocked before anything runs.
_NO_SCIPY = """
import sys


class _NoScipy:
    def find_spec(self, name, path=None, target=None):
        if name == "scipy" or name.startswith("scipy."):
            raise ImportError(f"{name} is blocked in this interpreter", name=name)
        return None


sys.meta_path.insert(0, _NoScipy())
"""

# Both FMUs through FMPy: the car under harmonic wheelset motion, and one wheel load with its
# mass crossing span 1 at 60 m/s (the Woodbury solve of the contact mass runs every step).
_RUN_BOTH = textwrap.dedent("""
    import sys
    import numpy as np
    from fmpy import simulate_fmu
    vehicle, bridge, out = sys.argv[1:4]
    h, stop = 1e-3, 0.5
    t = np.arange(0.0, stop + h / 2, h)
    names, cols = [], [t]
    for k in range(1, 5):
        for q, a, f in (("z", 1e-3, 1.5), ("y", 1e-3 if k < 3 else -1e-3, 0.8), ("roll", 1e-3, 3.0)):
            w = 2 * np.pi * f
            names += [f"wheelset[{k}].{q}", f"wheelset[{k}].v{q}", f"wheelset[{k}].a{q}"]
            cols += [a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)]
    signal = np.array(list(zip(*cols)), dtype=[("time", float)] + [(n, float) for n in names])
    car_out = ["body.z", "body.az", "body.ay", "body.aroll", "wheelset[1].Fz", "wheelset[2].Fy"]
    car = simulate_fmu(vehicle, stop_time=stop, step_size=h, output_interval=h, input=signal,
                       output=car_out)
    load = np.array(list(zip(t, 2.0 + 60.0 * t, np.full(t.size, 1.4e5), np.full(t.size, 3e3))),
                    dtype=[("time", float), ("contact[1].x", float), ("contact[1].Fz", float),
                           ("contact[1].Fy", float)])
    deck_out = ["span[1].mid.z", "span[1].mid.az", "span[1].mid.y", "span[1].mid.roll",
                "contact[1].z", "contact[1].y"]
    deck = simulate_fmu(bridge, stop_time=stop, step_size=h, output_interval=h, input=load,
                        start_values={"contact[1].m": 2400.0, "contact[1].J": 1200.0},
                        output=deck_out)
    try:
        import scipy  # noqa: F401
        scipy_importable = True
    except ImportError:
        scipy_importable = False
    np.savez(out, scipy_importable=scipy_importable, scipy_loaded="scipy" in sys.modules,
             **{"car/" + n: car[n] for n in car_out}, **{"deck/" + n: deck[n] for n in deck_out})
""")


def test_both_fmus_run_in_a_host_python_without_scipy(fmu_dir, tmp_path):
    """Both FMUs need NumPy only: with SciPy blocked from import (a ``sys.meta_path`` finder in
    ``sitecustomize``), a run of each gives the same numbers as in a Python with SciPy."""
    blocker = tmp_path / "no_scipy"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text(_NO_SCIPY)
    runs = {}
    for label, extra in (("normal", None), ("no_scipy", str(blocker))):
        env = dict(os.environ)
        if extra:
            env["PYTHONPATH"] = os.pathsep.join(p for p in (extra, env.get("PYTHONPATH")) if p)
        out = tmp_path / f"{label}.npz"
        done = subprocess.run([sys.executable, "-c", _RUN_BOTH, str(fmu_dir / "Vehicle.fmu"),
                               str(fmu_dir / "Bridge.fmu"), str(out)], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{label}: {done.stderr[-3000:]}"
        with np.load(out) as data:
            runs[label] = {k: data[k] for k in data.files}
    normal, blocked = runs["normal"], runs["no_scipy"]
    assert not blocked["scipy_importable"] and not blocked["scipy_loaded"]
    assert normal["scipy_importable"]  # the comparison run is a Python that has SciPy
    channels = [k for k in normal if "/" in k]
    for key in channels:
        peak = np.max(np.abs(normal[key]))
        assert peak > 0.0, key  # every compared channel responds
        # the bridge's contact solve is LAPACK's Cholesky (SciPy's dposv) with SciPy and NumPy's
        # LU without it (fmus/linalg.py, solve_spd): round-off apart, measured 1.1e-12 of the
        # peak (deck acceleration) over these 500 steps; bound 1e-10 (a wrong or missing solve
        # differs at the percent level)
        np.testing.assert_allclose(blocked[key], normal[key], rtol=0, atol=1e-10 * peak,
                                   err_msg=key)
