"""The native (C) Vehicle FMU against the pythonfmu Vehicle FMU, and on its own.

The reference for every number here is the other implementation: the pythonfmu ``Vehicle.fmu``
(NumPy kernel ``fmus/vehicle/kernel.py``), driven through the same FMI calls with the same
inputs, and the closed-form static wheel load ``g (m_c/4 + m_t/2 + m_w)`` (paper Eq. 7). The two
implementations share no code: the C model assembles its own matrices from the parameters.

The tier is skipped, with the reason printed, only when no C compiler or CMake exists.
"""

import ctypes
import math
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from fmus.build import build_vehicle
from fmus.native import NATIVE_VEHICLE_FMU, build_native_vehicle, compiler_available
from fmus.vehicle.params import TRACTOR

G = 9.81
TRAILER_STATIC_LOAD = G * (44000 / 4 + 2400 / 2 + 2400)  # paper Eq. 7, Table 2 trailer
H = 1e-3

INPUTS = [f"wheelset[{k}].{s}" for k in range(1, 5)
          for s in ("y", "roll", "z", "vy", "vroll", "vz", "ay", "aroll", "az")]

_MISSING = compiler_available()
if _MISSING:
    print(f"\nnative vehicle tier skipped: {_MISSING}", file=sys.stderr)
pytestmark = pytest.mark.skipif(bool(_MISSING), reason=f"no native build tools: {_MISSING}")


#: Set by :func:`test_fmu_tier_under_address_and_undefined_sanitizers` to run this module on a
#: sanitizer build of the native FMU.
SANITIZED_ENV = "TB_TEST_NATIVE_VEHICLE_FMU"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("native")
    python = build_vehicle(out)
    if os.environ.get(SANITIZED_ENV):
        return python, Path(os.environ[SANITIZED_ENV])
    native = build_native_vehicle(out, python)
    return python, native


@pytest.fixture(scope="module")
def outputs(fmus):
    md = read_model_description(str(fmus[0]))
    return [v.name for v in md.modelVariables if v.causality == "output"]


class Driver:
    """One FMU instance through FMPy's FMU2Slave, with value references by name."""

    def __init__(self, fmu, unzip_dir, name="car", logger=None):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        from fmpy import extract

        self.dir = extract(str(fmu), unzipdir=str(unzip_dir))
        self.messages = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(loggingOn=False, callbacks=None)
        self.fmu.fmiCallLogger = None

    def start(self, params=None, inputs=None):
        self.fmu.setupExperiment(startTime=0.0)
        if params:
            self.set(params)
        self.fmu.enterInitializationMode()
        if inputs is not None:
            self.fmu.setReal([self.vr[n] for n in INPUTS], list(inputs))
        self.fmu.exitInitializationMode()

    def set(self, values):
        self.fmu.setReal([self.vr[n] for n in values], [float(v) for v in values.values()])

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def run(self, inputs, outputs, h=H, t0=0.0, steps=None):
        """Rows of outputs: at the start, then after each step (inputs at the step ends)."""
        rows = [self.get(outputs)]
        vrs = [self.vr[n] for n in INPUTS]
        t = t0
        steps = steps if steps is not None else [h] * len(inputs)
        for row, hi in zip(inputs, steps):
            self.fmu.setReal(vrs, list(row))
            self.fmu.doStep(t, hi)
            t += hi
            rows.append(self.get(outputs))
        return np.array(rows)

    def free(self):
        # fmi2FreeInstance only: unloading a pythonfmu library (FMPy's freeInstance also
        # dlcloses it) while the host interpreter keeps objects it made crashes later calls
        # (orchestrator/fmi/slaves.py does the same).
        self.fmu.fmi2FreeInstance(self.fmu.component)


def rail_motion(n, h, seed=0):
    """Random harmonic motion of all 12 wheelset DOFs with exact rates, shape (n, 36) (INPUTS)."""
    rng = np.random.default_rng(seed)
    t = (np.arange(n) + 1)[:, None] * h
    amp = rng.normal(scale=1e-3, size=12)
    w = 2 * math.pi * rng.uniform(0.5, 25.0, size=12)
    u, v, a = amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)
    out = np.empty((n, 36))
    for k in range(4):
        for j in range(3):
            out[:, 9 * k + j] = u[:, 3 * k + j]
            out[:, 9 * k + 3 + j] = v[:, 3 * k + j]
            out[:, 9 * k + 6 + j] = a[:, 3 * k + j]
    return out


def assert_same(native, python, names, rtol=1e-10):
    """Each output channel equal to ``rtol`` of its peak (plus 1e-300 for all-zero channels)."""
    for j, name in enumerate(names):
        peak = np.abs(python[:, j]).max()
        np.testing.assert_allclose(native[:, j], python[:, j], rtol=0,
                                   atol=rtol * peak + 1e-300, err_msg=name)


def tractor(speed=60.0, x0=-30.0):
    p = TRACTOR.as_dict()
    p.update(speed=speed, x0=x0)
    return p


# ---- interface ------------------------------------------------------------------------------


def test_native_fmu_passes_fmpy_validation(fmus):
    assert validate_fmu(str(fmus[1])) == []


def test_interface_is_the_pythonfmu_vehicles(fmus):
    """Every variable: same name, value reference, causality, variability, initial, start,
    description (and unit, once declared) as the pythonfmu Vehicle."""
    py, nat = (read_model_description(str(f)) for f in fmus)
    fields = ("name", "valueReference", "type", "causality", "variability", "initial", "start",
              "description", "quantity", "unit", "displayUnit", "min", "max", "nominal")
    rows = [[tuple(getattr(v, f, None) for f in fields)
             + (getattr(v.declaredType, "name", None),) for v in md.modelVariables]
            for md in (py, nat)]
    assert rows[0] == rows[1]
    assert nat.coSimulation.modelIdentifier == "VehicleNative"
    assert nat.coSimulation.needsExecutionTool is False
    assert nat.coSimulation.canGetAndSetFMUstate and nat.coSimulation.canSerializeFMUstate
    assert nat.guid != py.guid


def test_fmu_carries_sources_and_rebuilds(fmus, tmp_path):
    """A tool can rebuild it: sources/ with the standard's FMI 2.0 headers, the SourceFiles list
    of modelDescription.xml (FMI 2.0.4 §4.3.1; no FMI 3.0 buildDescription.xml in an FMI 2.0
    FMU), and FMPy's source-FMU build compiles it again."""
    from fmpy import read_model_description
    from fmpy.build import build_platform_binary

    from fmus.native import FMI_HEADER_DIR

    with zipfile.ZipFile(fmus[1]) as z:
        names = set(z.namelist())
        z.extractall(tmp_path / "fmu")
    for f in ("model.c", "fmi2.c", "model.h", "vehicle_vars.h", "fmi2Functions.h",
              "fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "tb_fmi2.c", "tb_fmi2.h",
              "tb_fmi2_calls.h", "start_values.c", "start_values.h"):
        assert f"sources/{f}" in names, f
    assert "sources/buildDescription.xml" not in names
    for f in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
        assert (tmp_path / "fmu" / "sources" / f).read_bytes() == (FMI_HEADER_DIR / f).read_bytes()
    configs = read_model_description(str(fmus[1])).buildConfigurations
    assert configs[0].modelIdentifier == "VehicleNative"
    assert configs[0].sourceFileSets[0].sourceFiles == ["model.c", "start_values.c", "tb_fmi2.c",
                                                        "fmi2.c"]
    binary = tmp_path / "fmu" / "binaries" / "linux64" / "VehicleNative.so"
    binary.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(tmp_path / "fmu", tmp_path / "build")
    assert binary.is_file()


def test_function_prefix_renames_every_fmi_function(fmus, tmp_path):
    """Compiled statically with -DFMI2_FUNCTION_PREFIX=VehicleNative_ (FMI 2.0.4 §2.1.1), every
    FMI function carries the prefix and none is left unprefixed."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) is not installed")
    with zipfile.ZipFile(fmus[1]) as z:
        z.extractall(tmp_path)
    src = tmp_path / "sources"
    obj = tmp_path / "fmi2.o"
    subprocess.run([cc, "-std=c99", "-c", "-DFMI2_FUNCTION_PREFIX=VehicleNative_", "-I", str(src),
                    "-o", str(obj), str(src / "fmi2.c")], check=True)
    defined = [line.split()[-1] for line in subprocess.run(
        [nm, "--defined-only", str(obj)], capture_output=True, text=True).stdout.splitlines()
        if " T " in line]
    assert "VehicleNative_fmi2DoStep" in defined and "VehicleNative_fmi2Instantiate" in defined
    assert not [name for name in defined if name.startswith("fmi2")], defined


def test_binary_exports_the_fmi_functions_only(fmus, tmp_path):
    """The shared library's dynamic symbols are the FMI 2.0 functions (the model's vehicle_*
    functions are internal)."""
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) is not installed")
    with zipfile.ZipFile(fmus[1]) as z:
        z.extract("binaries/linux64/VehicleNative.so", tmp_path)
    out = subprocess.run([nm, "-D", "--defined-only", str(tmp_path / "binaries" / "linux64" /
                                                           "VehicleNative.so")],
                         capture_output=True, text=True).stdout
    names = [line.split()[-1] for line in out.splitlines() if line.split()[-2] in ("T", "W")]
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2FreeInstance", "fmi2GetReal"} <= set(names)
    assert all(name.startswith("fmi2") for name in names), names


def test_sources_compile_without_warnings(fmus, tmp_path):
    """C99, -Wall -Wextra -Wpedantic, warnings as errors, on the sources the FMU carries."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    with zipfile.ZipFile(fmus[1]) as z:
        z.extractall(tmp_path)
    src = tmp_path / "sources"
    out = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                          "-fsyntax-only", "-I", str(src),
                          *[str(src / f) for f in ("model.c", "start_values.c", "tb_fmi2.c",
                                                   "fmi2.c")]], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_binary_needs_no_python(fmus, tmp_path):
    """The shared library links the C library only (no libpython, NumPy or SciPy)."""
    with zipfile.ZipFile(fmus[1]) as z:
        z.extract("binaries/linux64/VehicleNative.so", tmp_path)
    so = tmp_path / "binaries" / "linux64" / "VehicleNative.so"
    readelf = shutil.which("readelf")
    if readelf is None:
        pytest.skip("readelf (binutils) is not installed")
    dyn = subprocess.run([readelf, "-d", str(so)], capture_output=True, text=True).stdout
    needed = [line.split("[")[1].rstrip("]") for line in dyn.splitlines() if "(NEEDED)" in line]
    assert needed and all(n.startswith(("libc.so", "libm.so")) for n in needed), needed


# ---- equivalence ----------------------------------------------------------------------------


@pytest.mark.parametrize("params", [None, "tractor"], ids=["trailer-defaults", "tractor"])
def test_native_equals_pythonfmu_under_rail_motion(fmus, outputs, tmp_path, params):
    """All outputs, 2000 steps of random harmonic motion on all 36 inputs, 1e-10 of peak."""
    values = tractor() if params else None
    motion = rail_motion(2000, H)
    results = []
    for i, fmu in enumerate(fmus):
        d = Driver(fmu, tmp_path / f"u{i}")
        d.start(values, inputs=np.zeros(36))
        results.append(d.run(motion, outputs))
        d.free()
    python, native = results
    assert_same(native, python, outputs)
    fz = outputs.index("wheelset[1].Fz")
    assert np.ptp(python[:, fz]) > 1e3  # the car responded


def test_native_equals_pythonfmu_with_variable_step_size(fmus, outputs, tmp_path):
    """Step sizes 1, 0.5, 2 ms and back (the Newmark constants are rebuilt each change)."""
    steps = [1e-3] * 200 + [5e-4] * 200 + [2e-3] * 100 + [1e-3] * 200
    times = np.cumsum(steps)
    rng = np.random.default_rng(3)
    amp, w = rng.normal(scale=1e-3, size=12), 2 * math.pi * rng.uniform(0.5, 10.0, size=12)
    motion = np.empty((len(steps), 36))
    for k in range(4):
        for j in range(3):
            c = 3 * k + j
            motion[:, 9 * k + j] = amp[c] * np.sin(w[c] * times)
            motion[:, 9 * k + 3 + j] = amp[c] * w[c] * np.cos(w[c] * times)
            motion[:, 9 * k + 6 + j] = -amp[c] * w[c] ** 2 * np.sin(w[c] * times)
    results = []
    for i, fmu in enumerate(fmus):
        d = Driver(fmu, tmp_path / f"u{i}")
        d.start(tractor(), inputs=np.zeros(36))
        results.append(d.run(motion, outputs, steps=steps))
        d.free()
    assert_same(results[1], results[0], outputs)


#: A static compression of each wheel [m], about the tractor's on Zhai's G for R = 0.46 m.
DELTA0 = 9.4e-5


#: Under Hertz contact the car body's and bogies' displacements (small channels: the body yaw
#: peaks at 6e-6 rad) carry the round-off of the 23-DOF step's inverse, amplified over thousands
#: of sub-steps: two valid inverses in the NumPy kernel itself (``np.linalg.inv`` against
#: Gauss-Jordan elimination, or against LAPACK's LU solve with one step of refinement) move them
#: by up to 4.5e-10 of peak on the run below (measured). Forces, accelerations and wheel loads
#: stay within 4e-11 of peak; they keep the 1e-10.
HERTZ_DISPLACEMENT_RTOL = 1e-9


def assert_same_hertz(native, python, names):
    moving = [j for j, n in enumerate(names) if n.split(".")[0] in ("body", "bogie[1]", "bogie[2]")
              and not n.split(".")[1].startswith("a")]
    rest = [j for j in range(len(names)) if j not in moving]
    assert_same(native[:, rest], python[:, rest], [names[j] for j in rest])
    assert_same(native[:, moving], python[:, moving], [names[j] for j in moving],
                rtol=HERTZ_DISPLACEMENT_RTOL)


def _hertz_runs(fmus, outputs, tmp_path, motion, params, steps=None):
    results = []
    for i, fmu in enumerate(fmus):
        d = Driver(fmu, tmp_path / f"u{i}")
        d.start(dict(params, delta0=DELTA0), inputs=np.zeros(36))
        results.append(d.run(motion, outputs, steps=steps))
        d.free()
    return results


@pytest.mark.parametrize("params", [{}, "tractor"], ids=["trailer-defaults", "tractor"])
def test_hertz_native_equals_pythonfmu_under_rail_motion(fmus, outputs, tmp_path, params):
    """Hertz contact (delta0 > 0): all outputs, 2000 steps of 1 ms (4 sub-steps each) of random
    rail motion on all 36 inputs, 1e-10 of peak; the motion lifts wheels, so both branches of
    the force law and the chord iteration at lift-off and re-contact are compared."""
    values = tractor() if params else {}
    # twice the random motion lifts a wheel in 75 of the 2000 steps; much more (seed 2, or 2.5
    # times) makes the wheelsets rattle, a motion so sensitive that the two NumPy inverses above
    # end O(1) apart: no implementation can be compared there
    motion = 2.0 * rail_motion(2000, H, seed=7)
    python, native = _hertz_runs(fmus, outputs, tmp_path, motion, values)
    assert_same_hertz(native, python, outputs)
    contact = [outputs.index(f"wheelset[{k}].contact") for k in range(1, 5)]
    assert python[:, contact].min() == 0.0 and python[:, contact].max() == 1.0  # lifts, lands
    lifted = (python[:, contact] == 0.0).any(axis=1)
    assert 20 < lifted.sum() < 200  # lifts and lands again, many times (trailer 75, tractor 49)
    m = outputs.index("wheelset[1].m")
    assert np.all(native[:, m] == 0.0)  # the carrier holds no wheelset mass under Hertz


def test_hertz_native_equals_pythonfmu_in_contact_with_variable_step_size(fmus, outputs,
                                                                         tmp_path):
    """Small rail motion (the wheels stay on the rail) with step sizes 1, 0.5, 2, 0.25 ms: 4,
    2, 7 and 1 sub-steps per step, the constants rebuilt at each change; 1e-10 of peak. (Much
    smaller steps amplify the displacements' round-off into the accelerations by a0 = 4/h²:
    at 0.1 ms the body's roll acceleration differs by 1.5e-10 of peak.)"""
    steps = [1e-3] * 200 + [5e-4] * 200 + [2e-3] * 100 + [2.5e-4] * 300
    times = np.cumsum(steps)
    rng = np.random.default_rng(11)
    amp, w = rng.normal(scale=2e-5, size=12), 2 * math.pi * rng.uniform(0.5, 30.0, size=12)
    motion = np.empty((len(steps), 36))
    for k in range(4):
        for j in range(3):
            c = 3 * k + j
            motion[:, 9 * k + j] = amp[c] * np.sin(w[c] * times)
            motion[:, 9 * k + 3 + j] = amp[c] * w[c] * np.cos(w[c] * times)
            motion[:, 9 * k + 6 + j] = -amp[c] * w[c] ** 2 * np.sin(w[c] * times)
    python, native = _hertz_runs(fmus, outputs, tmp_path, motion, tractor(), steps=steps)
    assert_same_hertz(native, python, outputs)
    contact = [outputs.index(f"wheelset[{k}].contact") for k in range(1, 5)]
    assert python[:, contact].min() == 1.0  # stays on the rail
    fz = outputs.index("wheelset[1].Fz")
    assert np.ptp(python[:, fz]) > 1e3  # the car responded


def test_hertz_static_wheel_loads_and_state_rollback(fmus, outputs, tmp_path):
    """Closed form: at rest on a smooth rail each wheel carries P0 = g (m_c/4 + m_t/2 + m_w)/2
    (paper Eq. 7, halved), the wheelset Fz twice that; a saved state (in memory and serialized)
    replays the same steps exactly under Hertz contact."""
    d = Driver(fmus[1], tmp_path / "u")
    d.start({"delta0": DELTA0}, inputs=np.zeros(36))
    rows = d.run(np.zeros((50, 36)), outputs)
    for k in range(1, 5):
        for side in ("left", "right"):
            np.testing.assert_allclose(rows[:, outputs.index(f"wheelset[{k}].Fz_{side}")],
                                       TRAILER_STATIC_LOAD / 2, rtol=1e-12)
        np.testing.assert_allclose(rows[:, outputs.index(f"wheelset[{k}].Fz")],
                                   TRAILER_STATIC_LOAD, rtol=1e-12)
    motion = rail_motion(300, H, seed=9)
    d.run(motion[:100], outputs, t0=0.05)
    state = d.fmu.getFMUstate()
    blob = d.fmu.serializeFMUstate(state)
    first = d.run(motion[100:], outputs, t0=0.15)
    d.fmu.setFMUstate(state)
    again = d.run(motion[100:], outputs, t0=0.15)
    d.fmu.setFMUstate(d.fmu.deSerializeFMUstate(blob))
    third = d.run(motion[100:], outputs, t0=0.15)
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(third, first)
    d.fmu.freeFMUstate(state)
    d.free()


def test_initialization_outputs_equal_pythonfmu(fmus, outputs, tmp_path):
    """Outputs read in initialization mode after setting parameters and a non-zero initial rail
    motion: the car at rest on it (static loads, positions), as the pythonfmu slave."""
    init = rail_motion(1, H, seed=5)[0]
    results = []
    for i, fmu in enumerate(fmus):
        d = Driver(fmu, tmp_path / f"u{i}")
        d.fmu.setupExperiment(startTime=0.0)
        d.fmu.enterInitializationMode()
        d.set(tractor(speed=10.0, x0=5.0))
        d.fmu.setReal([d.vr[n] for n in INPUTS], list(init))
        results.append(d.get(outputs)[None, :])
        d.free()
    assert_same(results[1], results[0], outputs, rtol=1e-12)


def test_static_wheel_load_and_positions(fmus, tmp_path):
    """Closed form: Fz = g (m_c/4 + m_t/2 + m_w) on a rigid track; x = x0 + v t − offset."""
    d = Driver(fmus[1], tmp_path / "u")
    d.start({"speed": 50.0, "x0": 10.0})
    rows = d.run(np.zeros((200, 36)), ["wheelset[1].Fz", "wheelset[4].Fz_s", "wheelset[1].x",
                                       "wheelset[4].x", "wheelset[2].m", "wheelset[3].J"])
    d.free()
    np.testing.assert_allclose(rows[:, 0], TRAILER_STATIC_LOAD, rtol=1e-12)
    np.testing.assert_allclose(rows[:, 1], TRAILER_STATIC_LOAD, rtol=1e-12)
    t = np.arange(201) * H
    front_offset = (24.775 - 17.375 - 2.5) / 2  # Table 2: (L_c − 2s − 2d)/2
    np.testing.assert_allclose(rows[:, 2], 10.0 + 50.0 * t - front_offset, atol=1e-9)
    np.testing.assert_allclose(rows[:, 2] - rows[:, 3], 17.375 + 2.5, atol=1e-9)
    assert rows[0, 4] == 2400.0 and rows[0, 5] == 1200.0


# ---- statuses -------------------------------------------------------------------------------


def _logged_driver(fmu, unzip):
    """A :class:`Driver` whose FMU logs into the returned list (FMPy's callback types)."""
    messages = []
    d = _unzipped_driver(fmu, unzip)
    d.fmu.instantiate(callbacks=_callbacks(lambda status, text: messages.append(text)))
    return d, messages


def _callbacks(sink):
    """FMI callbacks whose logger calls ``sink(status, message)`` (FMPy's callback types)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    def log(env, name, status, category, message):
        sink(status, message.decode())

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


def _unzipped_driver(fmu, unzip):
    """A :class:`Driver` on ``fmu`` extracted into ``unzip``, not instantiated yet."""
    from fmpy import extract

    d = Driver.__new__(Driver)
    d.md = read_model_description(str(fmu))
    d.vr = {v.name: v.valueReference for v in d.md.modelVariables}
    d.dir = extract(str(fmu), unzipdir=str(unzip))
    d.fmu = FMU2Slave(guid=d.md.guid, unzipDirectory=d.dir,
                      modelIdentifier=d.md.coSimulation.modelIdentifier, instanceName="car")
    return d


@pytest.mark.parametrize("name, value, expected", [
    ("k1z", -1.0, "k1z must be positive"),
    ("c2y", -5.0, "c2y must be non-negative"),
    ("speed", -1.0, "speed must be non-negative"),
    ("d", 10.0, "d must be smaller than s"),
    ("delta0", -1e-5, "delta0 must be in [0, 0.01) m"),
    ("delta0", 0.02, "delta0 must be in [0, 0.01) m"),
])
def test_bad_parameter_is_fmi2Error_naming_it(fmus, tmp_path, name, value, expected):
    d, messages = _logged_driver(fmus[1], tmp_path)
    d.fmu.setupExperiment(startTime=0.0)
    d.set({name: value})
    d.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as exc:
        d.fmu.exitInitializationMode()
    assert exc.value.status == 3  # fmi2Error
    assert any(expected in m for m in messages), messages
    d.free()


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_input_is_fmi2Error_naming_it(fmus, tmp_path, value):
    d, messages = _logged_driver(fmus[1], tmp_path)
    d.start()
    with pytest.raises(FMICallException) as exc:
        d.fmu.setReal([d.vr["wheelset[2].vz"]], [value])
    assert exc.value.status == 3
    assert any("wheelset[2].vz must be finite" in m for m in messages), messages
    # the refused call changed nothing, and the instance still steps
    d.fmu.doStep(0.0, H)
    assert d.get(["wheelset[2].Fz"])[0] == pytest.approx(TRAILER_STATIC_LOAD, rel=1e-12)
    d.free()


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_size_is_fmi2Error_naming_it(fmus, tmp_path, h):
    d, messages = _logged_driver(fmus[1], tmp_path)
    d.start()
    with pytest.raises(FMICallException) as exc:
        d.fmu.doStep(0.0, h)
    assert exc.value.status == 3
    assert any("communicationStepSize" in m for m in messages), messages
    d.fmu.doStep(0.0, H)  # still usable
    d.free()


def test_misuse_is_fmi2Error_not_a_crash(fmus, tmp_path):
    d, messages = _logged_driver(fmus[1], tmp_path)
    with pytest.raises(FMICallException):
        d.fmu.doStep(0.0, H)  # before initialization
    d.start()
    for call, args, text in [
        (d.fmu.setReal, ([d.vr["wheelset[1].Fz"]], [1.0]), "wheelset[1].Fz is an output"),
        (d.fmu.setReal, ([d.vr["m_c"]], [5e4]), "m_c is a fixed parameter"),
        (d.fmu.getReal, ([10_000],), "value reference 10000 does not exist"),
        (d.fmu.getInteger, ([0],), "Real variables only"),
    ]:
        with pytest.raises(FMICallException):
            call(*args)
        assert any(text in m for m in messages), (text, messages)
    d.free()


# ---- reset and state ------------------------------------------------------------------------


def test_reset_then_reuse_equals_a_fresh_instance(fmus, outputs, tmp_path):
    motion = rail_motion(300, H, seed=1)
    d = Driver(fmus[1], tmp_path / "u")
    d.start(tractor(), inputs=np.zeros(36))
    first = d.run(motion, outputs)
    d.fmu.reset()
    d.start({"speed": 20.0}, inputs=np.zeros(36))  # trailer defaults again after the reset
    second = d.run(motion, outputs)
    d.free()
    fresh = Driver(fmus[1], tmp_path / "v")
    fresh.start({"speed": 20.0}, inputs=np.zeros(36))
    expected = fresh.run(motion, outputs)
    fresh.free()
    np.testing.assert_array_equal(second, expected)
    assert not np.array_equal(first, second)


def test_get_set_and_serialized_state_roll_back_exactly(fmus, outputs, tmp_path):
    motion = rail_motion(400, H, seed=2)
    d = Driver(fmus[1], tmp_path / "u")
    d.start(tractor(), inputs=np.zeros(36))
    d.run(motion[:200], outputs)
    state = d.fmu.getFMUstate()
    serialized = d.fmu.serializeFMUstate(state)
    after = d.run(motion[200:], outputs, t0=200 * H)
    d.fmu.setFMUstate(state)
    again = d.run(motion[200:], outputs, t0=200 * H)
    np.testing.assert_array_equal(again, after)
    restored = d.fmu.deSerializeFMUstate(serialized)
    d.fmu.setFMUstate(restored)
    third = d.run(motion[200:], outputs, t0=200 * H)
    np.testing.assert_array_equal(third, after)
    d.fmu.freeFMUstate(state)
    d.fmu.freeFMUstate(restored)
    d.free()


# ---- start values from resources/start_values.json -----------------------------------------

#: An extraction folder whose file URI needs percent-encoding (space, comma, %, non-ASCII).
AWKWARD_DIR = "unzipped, 100% ü"


def _speed(d):
    return d.get(["speed"])[0]


def test_start_values_file_sets_the_parameters_at_instantiate(fmus, outputs, tmp_path):
    """A copy made by ``trainbridge export-ssp`` (tractor parameters, speed and x0 in its
    resources/start_values.json), run with no parameter set by the host, equals the pythonfmu
    Vehicle with the same parameters set by the host; fmi2Reset returns to the file's values."""
    from orchestrator.fmi.ssp import fmu_with_start_values

    params = tractor(speed=40.0, x0=5.0)
    copy = tmp_path / "car1.fmu"
    copy.write_bytes(fmu_with_start_values(fmus[1], params))
    motion = rail_motion(500, H, seed=6)
    d = Driver(copy, tmp_path / AWKWARD_DIR)  # file:///…/unzipped,%20100%25%20%C3%BC/…
    d.start(inputs=np.zeros(36))
    native = d.run(motion, outputs)
    d.fmu.reset()
    d.start(inputs=np.zeros(36))
    again = d.run(motion, outputs)
    d.free()
    ref = Driver(fmus[0], tmp_path / "python")
    ref.start(params, inputs=np.zeros(36))
    python = ref.run(motion, outputs)
    ref.free()
    assert_same(native, python, outputs)
    np.testing.assert_array_equal(again, native)
    x = outputs.index("wheelset[1].x")
    front_offset = (tractor()["L_c"] - 2 * tractor()["s"] - 2 * tractor()["d"]) / 2
    assert native[-1, x] == pytest.approx(5.0 + 40.0 * 500 * H - front_offset, abs=1e-9)


def _instantiate_at(d, location, records):
    """``fmi2Instantiate`` with the resource location ``location`` (a str); the component or
    None."""
    from ctypes import byref

    from fmpy.fmi2 import fmi2CoSimulation

    d.fmu.callbacks = _callbacks(lambda status, text: records.append((status, text)))
    d.fmu.component = d.fmu.fmi2Instantiate(b"car", fmi2CoSimulation, d.md.guid.encode(),
                                            location.encode(), byref(d.fmu.callbacks),
                                            False, False)
    return d.fmu.component


@pytest.mark.parametrize("form", ["file://localhost", "file:", "trailing slash"])
def test_start_values_file_is_found_from_every_form_of_file_uri(fmus, tmp_path, form):
    """FMI 2.0 §2.1: file:///path, file:/path and file://localhost/path, percent-encoded."""
    d = _unzipped_driver(fmus[1], tmp_path / AWKWARD_DIR)
    resources = Path(d.dir, "resources")
    resources.mkdir(exist_ok=True)
    (resources / "start_values.json").write_text('{"speed": 33.5}')
    path = resources.as_uri()[len("file://"):]  # percent-encoded, starts with "/"
    location = {"file://localhost": "file://localhost" + path, "file:": "file:" + path,
                "trailing slash": resources.as_uri() + "/"}[form]
    records = []
    assert _instantiate_at(d, location, records), records
    assert _speed(d) == 33.5
    d.free()


def test_resource_location_that_is_no_local_file_is_a_warning(fmus, tmp_path):
    """No file to read there: the model description's start values, and a logged warning."""
    d = _unzipped_driver(fmus[1], tmp_path / "u")
    records = []
    assert _instantiate_at(d, "http://example.org/car/resources", records)
    assert any(status == 1 and "is not a local file URI" in text for status, text in records)
    default = next(v.start for v in d.md.modelVariables if v.name == "speed")
    assert _speed(d) == float(default)
    d.free()


@pytest.mark.parametrize("location, expected", [
    ("file:/bad%zzescape/resources", "bad percent-encoding"),
    ("file:/truncated%4", "bad percent-encoding"),
    ("file:/nul%00byte", "bad percent-encoding"),
    ("file:relative/resources", "is not an absolute file URI"),
    ("file:/" + "a" * 5000, "fmuResourceLocation is longer than 4096 bytes"),
])
def test_malformed_resource_location_fails_instantiate(fmus, tmp_path, location, expected):
    d = _unzipped_driver(fmus[1], tmp_path / "u")
    records = []
    assert _instantiate_at(d, location, records) is None
    assert any(status == 3 and expected in text for status, text in records), records


@pytest.mark.parametrize("content, expected", [
    (b'{"speed": 40,}', "syntax error at byte 13"),
    (b'{"speed": 4', "syntax error at byte 11"),
    (b'{"speed": 40} x', "syntax error at byte 14"),
    (b'{"speed": 0x10}', "syntax error at byte 11"),
    (b"[40]", "syntax error at byte 0"),
    (b"", "syntax error at byte 0"),
    (b'{"speed": "fast"}', "the value of speed is not a number"),
    (b'{"speed": NaN}', "the value of speed is not a number"),
    (b'{"k1z": 1e999}', "k1z must be finite, got inf"),
    (b'{"wheelset[1].Fz": 1.0}', "wheelset[1].Fz is not a parameter of this FMU"),
    (b'{"no_such": 1.0}', "no_such is not a parameter of this FMU"),
    (b'{"speed": 40}\x00', "contains a NUL byte"),
    (b"{" + b" " * 70_000 + b"}", "is larger than 65536 bytes"),
    (None, "cannot read"),  # start_values.json is a directory
])
def test_malformed_start_values_file_fails_instantiate_with_a_message(fmus, tmp_path, content,
                                                                     expected):
    """Not a flat JSON object of finite numbers naming parameters: fmi2Instantiate returns NULL
    after logging why (an error the host sees), and the library stays usable."""
    d = _unzipped_driver(fmus[1], tmp_path / "u")
    resources = Path(d.dir, "resources")
    resources.mkdir(exist_ok=True)
    target = resources / "start_values.json"
    if content is None:
        target.mkdir()
    else:
        target.write_bytes(content)
    records = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        d.fmu.instantiate(callbacks=_callbacks(lambda status, text: records.append((status, text))))
    assert any(status == 3 and expected in text for status, text in records), records
    if content is None:
        target.rmdir()
    target.write_text('{"speed": 40}')  # the same library, a good file: instantiates
    d.fmu.instantiate(callbacks=_callbacks(lambda status, text: records.append((status, text))))
    assert _speed(d) == 40.0
    d.free()


# ---- no Python at run time ------------------------------------------------------------------


def test_runs_in_fmpy_with_the_project_and_pythonfmu_blocked(fmus, tmp_path):
    script = textwrap.dedent(f"""
        import sys
        for name in ("fmus", "orchestrator", "pdem", "pythonfmu", "scipy"):
            sys.modules[name] = None   # any import of these now fails
        from fmpy import simulate_fmu
        r = simulate_fmu({str(fmus[1])!r}, stop_time=0.05, step_size=1e-3,
                         output=["wheelset[1].Fz"])
        print(r["wheelset[1].Fz"][-1])
    """)
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert float(out.stdout) == pytest.approx(TRAILER_STATIC_LOAD, rel=1e-12)


def test_runs_in_ecos_without_ld_preload(fmus, tmp_path):
    """The C++ host ecos loads the FMU with no LD_PRELOAD and no PYTHONPATH."""
    import ecospy

    binary = Path(ecospy.__file__).parent / "binaries" / "ecos"
    ecos = tmp_path / "ecos"
    shutil.copy2(binary, ecos)  # the wheel installs it without the executable bit
    ecos.chmod(0o755)
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    fmu = tmp_path / NATIVE_VEHICLE_FMU
    shutil.copy2(fmus[1], fmu)
    out = subprocess.run([str(ecos), "simulate", "--path", str(fmu), "--stepSize", "0.001",
                          "--stopTime", "0.1"], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    files = list(tmp_path.rglob("*.csv"))
    assert files, out.stdout
    import csv

    with open(files[0]) as fh:
        rows = list(csv.DictReader(fh))
    key = next(k for k in rows[0] if k.strip().endswith("wheelset[1].Fz[REAL]"))
    assert float(rows[-1][key]) == pytest.approx(TRAILER_STATIC_LOAD, rel=1e-12)


# ---- robustness -----------------------------------------------------------------------------


def _statm_rss_kib():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="needs Linux /proc")
def test_a_million_steps_and_ten_thousand_states_without_memory_growth(fmus, tmp_path):
    d = Driver(fmus[1], tmp_path / "u")
    d.start(tractor(), inputs=np.zeros(36))
    fmu = d.fmu
    do_step, component = fmu.fmi2DoStep, fmu.component
    vrs = [d.vr[n] for n in INPUTS]
    motion = rail_motion(1000, H, seed=4)

    def run(n_steps, start):
        for n in range(start, start + n_steps):
            if n % 1000 == 0:
                fmu.setReal(vrs, list(motion[(n // 1000) % 1000]))
            do_step(component, n * H, H, 1)

    run(10_000, 0)
    states = [fmu.getFMUstate() for _ in range(3)]
    for s in states:
        fmu.freeFMUstate(s)
    before = _statm_rss_kib()
    run(990_000, 10_000)
    for _ in range(10_000):  # each state holds about 40 kB: a leak would show as 400 MB
        s = fmu.getFMUstate()
        fmu.setFMUstate(s)
        fmu.freeFMUstate(s)
    after = _statm_rss_kib()
    fz = d.get(["wheelset[1].Fz"])[0]
    d.free()
    assert after - before < 1024, f"RSS grew by {after - before} KiB"
    assert math.isfinite(fz) and fz > 0.0


def _libasan():
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    path = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True,
                          text=True).stdout.strip()
    return path if path and Path(path).is_file() else None


def test_fmu_tier_under_address_and_undefined_sanitizers(fmus, tmp_path):
    """This module's FMPy tests again, on a build with -fsanitize=address,undefined (any
    out-of-bounds access, use after free or undefined behaviour aborts the run), the rigid and
    the Hertz contact model's."""
    if os.environ.get(SANITIZED_ENV):
        pytest.skip("already running on the sanitizer build")
    libasan = _libasan()
    if libasan is None:
        pytest.skip("gcc's libasan is not installed")
    fmu = build_native_vehicle(tmp_path, fmus[0], sanitize=True)
    with zipfile.ZipFile(fmu) as z:
        z.extract("binaries/linux64/VehicleNative.so", tmp_path)
    dyn = subprocess.run(["readelf", "-d", str(tmp_path / "binaries/linux64/VehicleNative.so")],
                         capture_output=True, text=True).stdout if shutil.which("readelf") else ""
    assert not dyn or ("libasan" in dyn and "libubsan" in dyn), dyn
    env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0:abort_on_error=1",
               UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1", **{SANITIZED_ENV: str(fmu)})
    skip = ["sanitizers", "ecos", "needs_no_python", "carries_sources", "million_steps"]
    out = subprocess.run([sys.executable, "-m", "pytest", __file__, "-v", "-p",
                          "no:cacheprovider", "-k", " and ".join(f"not {k}" for k in skip)],
                         cwd=Path(__file__).resolve().parents[2], env=env, capture_output=True,
                         text=True, timeout=600)
    report = out.stdout + out.stderr
    assert out.returncode == 0, report[-4000:]
    assert "AddressSanitizer" not in report and "runtime error" not in report, report[-4000:]
    assert " passed" in out.stdout
    for name in ("test_hertz_native_equals_pythonfmu_under_rail_motion[trailer-defaults]",
                 "test_hertz_native_equals_pythonfmu_in_contact_with_variable_step_size",
                 "test_hertz_static_wheel_loads_and_state_rollback"):  # the Hertz path too
        assert f"{name} PASSED" in out.stdout, name
