"""The native (C) Bridge FMU against the pythonfmu Bridge FMU, and on its own.

The reference for every number here is the other implementation: the pythonfmu ``Bridge.fmu``
(NumPy kernel ``fmus/bridge/kernel.py``), driven through the same FMI calls with the same inputs.
The two share no code: the C model assembles the span from the parameters and takes its modes
from Eigen, the NumPy one from LAPACK through NumPy.

How close the two can be depends on the coordinates. In full finite elements (``n_modes = 0``)
the eigen-solution enters only through the damping constants, and the two agree to about 1e-10
of peak. That is the size of the NumPy kernel's own round-off there: the same kernel, with the
same NumPy and OpenBLAS, moves by 1.05e-10 of a small channel's peak when OpenBLAS runs its
generic x86-64 kernels (``OPENBLAS_CORETYPE=Prescott``) instead of the ones it picks for the CPU
(measured on an AMD EPYC with AVX-512, whose default ``Zen`` kernels differ from ``SkylakeX``'s
by 1.08e-10). The full-FE tolerance is 1e-10 or twice that spread, measured beside the
comparison, whichever is larger. In modal coordinates the mode shapes enter everything, and a span's mode shapes are
ill-conditioned (stiffness entries from ``EI/L³`` to ``EA/L``; eigenvector error ~ ε‖A‖/gap): the
NumPy kernel itself moves by about 2e-9 of peak when only its LAPACK driver changes (``syevd``
through NumPy against SciPy's ``syevr`` and ``sygv``). That spread is measured here, beside each
modal comparison, and is the modal tolerance (twice the larger of the two spreads).

The tier is skipped, with the reason printed, only when the build tools are missing.
"""

import json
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
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from fmus.build import build_bridge
from fmus.native_bridge import NATIVE_BRIDGE_FMU, bridge_build_tools_missing, build_native_bridge

H = 1e-3
NC = 32  # contact slots of the default build
INPUT_NAMES = ("x", "Fy", "Mx", "Fz", "m", "J")
INPUTS = [f"contact[{c}].{q}" for q in INPUT_NAMES for c in range(1, NC + 1)]

_MISSING = bridge_build_tools_missing()
if _MISSING:
    print(f"\nnative bridge tier skipped: {_MISSING}", file=sys.stderr)
pytestmark = pytest.mark.skipif(bool(_MISSING), reason=f"no native build tools: {_MISSING}")

#: Set by :func:`test_fmu_tier_under_address_and_undefined_sanitizers` to run this module on a
#: sanitizer build of the native FMU.
SANITIZED_ENV = "TB_TEST_NATIVE_BRIDGE_FMU"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("native_bridge")
    python = build_bridge(out)
    if os.environ.get(SANITIZED_ENV):
        return python, Path(os.environ[SANITIZED_ENV])
    return python, build_native_bridge(out, python)


@pytest.fixture(scope="module")
def outputs(fmus):
    md = read_model_description(str(fmus[0]))
    return [v.name for v in md.modelVariables if v.causality == "output"]


class Driver:
    """One FMU instance through FMPy's FMU2Slave, with value references by name."""

    def __init__(self, fmu, unzip_dir, name="bridge", callbacks=None):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(fmu), unzipdir=str(unzip_dir))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(loggingOn=False, callbacks=callbacks)
        self.fmu.fmiCallLogger = None

    def start(self, integers=None, reals=None, t0=0.0):
        self.fmu.setupExperiment(startTime=t0)
        if integers:
            self.fmu.setInteger([self.vr[n] for n in integers], [int(v) for v in integers.values()])
        if reals:
            self.set(reals)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, values):
        self.fmu.setReal([self.vr[n] for n in values], [float(v) for v in values.values()])

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def run(self, inputs, outputs, t0=0.0, steps=None):
        """Rows of outputs: after each set of the inputs (feedthrough), then after each step."""
        rows = []
        ivr, ovr = [self.vr[n] for n in INPUTS], [self.vr[n] for n in outputs]
        t = t0
        steps = steps if steps is not None else [H] * len(inputs)
        for row, h in zip(inputs, steps):
            self.fmu.setReal(ivr, list(row))
            rows.append(self.fmu.getReal(ovr))
            self.fmu.doStep(t, h)
            t += h
            rows.append(self.fmu.getReal(ovr))
        return np.array(rows)

    def free(self):
        # fmi2FreeInstance only (see tests/fmus/test_native_vehicle.py: unloading a pythonfmu
        # library while the interpreter keeps its objects crashes later calls)
        self.fmu.fmi2FreeInstance(self.fmu.component)


def random_loads(n, seed=0, mass=True, speed=80.0, h=H):
    """Inputs (n, 6·NC) in :data:`INPUTS` order: contacts moving at ``speed`` from random
    positions on and off the 3 × 32 m bridge, random loads, wheelset masses 2 t and 1 t·m²."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-40.0, 100.0, NC)
    t = np.arange(1, n + 1)[:, None] * h
    x = x0 + speed * t
    fy, mx = rng.normal(0, 1e4, (n, NC)), rng.normal(0, 1e4, (n, NC))
    fz = 1e5 + rng.normal(0, 2e4, (n, NC))
    m = np.full((n, NC), 2000.0 if mass else 0.0)
    j = np.full((n, NC), 1000.0 if mass else 0.0)
    return np.hstack([x, fy, mx, fz, m, j])


def kernel_rows(kernel, inputs):
    """The NumPy kernel's contact motion and monitors after each step of ``inputs``, one row a
    step (what the FMU's outputs hold)."""
    rows = []
    for row in inputs:
        x, fy, mx, fz, m, j = row.reshape(6, NC)
        kernel.set_contacts(x)
        kernel.step(fy, mx, fz, m, j)
        rows.append(np.concatenate([kernel.contact_motion().ravel(), kernel.monitors().ravel()]))
    return np.array(rows)


def kernel_spread(inputs, n_modes=32):
    """Largest change of the NumPy kernel's contact motion and monitors, in units of each
    channel's peak, when its eigen-solution comes from SciPy's LAPACK drivers instead of NumPy's:
    the reference's own uncertainty in modal coordinates."""
    import scipy.linalg

    import fmus.bridge.kernel as km

    def run(eig):
        saved = km.eigh_generalized
        if eig is not None:
            km.eigh_generalized = eig
        try:
            k = km.BridgeKernel(km.BridgeParams(n_modes=n_modes), NC)
        finally:
            km.eigh_generalized = saved
        return kernel_rows(k, inputs)

    ref = run(None)
    peak = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    spread = [np.abs(run(lambda K, M, d=d: scipy.linalg.eigh(K, M, driver=d)) - ref).max(axis=0)
              / peak for d in ("gv", "gvd")]
    return float(np.max(spread))


_KERNEL_RUN = """
import sys
import numpy as np
import fmus.bridge.kernel as km
from tests.fmus.test_native_bridge import NC, kernel_rows
loads, n_modes = np.load(sys.argv[1]), int(sys.argv[2])
np.save(sys.argv[3], kernel_rows(km.BridgeKernel(km.BridgeParams(n_modes=n_modes), NC), loads))
"""


def blas_kernel_spread(inputs, tmp_path, n_modes=0):
    """Largest change of the NumPy kernel's contact motion and monitors, in units of each
    channel's peak, when OpenBLAS runs its generic x86-64 kernels (``Prescott``) instead of
    those it picks for this CPU: the reference's own round-off, in fresh processes (OpenBLAS
    chooses its kernels once, at load). 0 off x86-64, where ``Prescott`` means nothing."""
    import platform

    if platform.machine() not in ("x86_64", "AMD64"):
        return 0.0
    np.save(tmp_path / "loads.npy", inputs)
    runs = []
    for i, coretype in enumerate((None, "Prescott")):
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
        if coretype:
            env["OPENBLAS_CORETYPE"] = coretype
        out = tmp_path / f"kernel{i}.npy"
        subprocess.run([sys.executable, "-c", _KERNEL_RUN, str(tmp_path / "loads.npy"),
                        str(n_modes), str(out)], env=env, check=True,
                       cwd=Path(__file__).resolve().parents[2])
        runs.append(np.load(out))
    peak = np.maximum(np.abs(runs[0]).max(axis=0), 1e-300)
    return float((np.abs(runs[1] - runs[0]).max(axis=0) / peak).max())


def worst(native, python):
    """Largest |native − python| in units of each output channel's peak."""
    peak = np.maximum(np.abs(python).max(axis=0), 1e-300)
    return float((np.abs(native - python).max(axis=0) / peak).max())


# ---- interface ------------------------------------------------------------------------------


def test_native_fmu_passes_fmpy_validation(fmus):
    assert validate_fmu(str(fmus[1])) == []


def test_interface_is_the_pythonfmu_bridges(fmus):
    """Every variable: same name, value reference, type, causality, variability, initial, start,
    description and unit as the pythonfmu Bridge; the same model structure."""
    py, nat = (read_model_description(str(f)) for f in fmus)
    fields = ("name", "valueReference", "type", "causality", "variability", "initial", "start",
              "description", "quantity", "unit", "displayUnit", "min", "max", "nominal")
    rows = [[tuple(getattr(v, f, None) for f in fields) for v in md.modelVariables]
            for md in (py, nat)]
    assert rows[0] == rows[1]
    assert [(u.variable.name, [d.name for d in u.dependencies or []]) for u in py.outputs] == \
        [(u.variable.name, [d.name for d in u.dependencies or []]) for u in nat.outputs]
    assert nat.coSimulation.modelIdentifier == "BridgeNative"
    assert nat.coSimulation.needsExecutionTool is False
    assert nat.coSimulation.canGetAndSetFMUstate and nat.coSimulation.canSerializeFMUstate
    assert nat.guid != py.guid


def test_fmu_carries_sources_and_build_description(fmus, tmp_path):
    """A tool can rebuild it from what it carries: sources/ with the Eigen headers,
    buildDescription.xml valid against FMI 3.0's schema, and FMPy's source-FMU build."""
    from fmpy.build import build_platform_binary
    from fmpy.model_description import read_build_description

    with zipfile.ZipFile(fmus[1]) as z:
        names = set(z.namelist())
        z.extractall(tmp_path / "fmu")
    for f in ("model.c", "fmi2.c", "start_values.c", "tb_fmi2.c", "eigen_sygv.cpp", "model.h",
              "bridge_vars.h", "fmi2Functions.h", "buildDescription.xml", "Eigen/Eigenvalues",
              "Eigen/COPYING"):
        assert f"sources/{f}" in names, f
    configs = read_build_description(str(fmus[1]), validate=True)
    assert configs[0].modelIdentifier == "BridgeNative"
    assert configs[0].sourceFileSets[0].sourceFiles == ["model.c", "start_values.c", "tb_fmi2.c",
                                                        "fmi2.c", "eigen_sygv.cpp"]
    binary = tmp_path / "fmu" / "binaries" / "linux64" / "BridgeNative.so"
    binary.unlink()
    (tmp_path / "build").mkdir()
    # no system Eigen on the include path: FMPy's build sees sources/ only
    build_platform_binary(tmp_path / "fmu", tmp_path / "build")
    assert binary.is_file()


def test_sources_compile_without_warnings(fmus, tmp_path):
    """C99 and C++11, -Wall -Wextra -Wpedantic, warnings as errors, on the carried sources."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    cxx = shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")
    with zipfile.ZipFile(fmus[1]) as z:
        z.extractall(tmp_path)
    src = tmp_path / "sources"
    for command in ([cc, "-std=c99", *[str(src / f) for f in ("model.c", "start_values.c",
                                                               "tb_fmi2.c", "fmi2.c")]],
                    [cxx, "-std=c++11", str(src / "eigen_sygv.cpp")]):
        out = subprocess.run([*command, "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                              "-fsyntax-only", "-I", str(src)], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr


def test_binary_needs_no_python(fmus, tmp_path):
    """The shared library links the C and C++ runtimes only (no libpython, NumPy or SciPy)."""
    with zipfile.ZipFile(fmus[1]) as z:
        z.extract("binaries/linux64/BridgeNative.so", tmp_path)
    so = tmp_path / "binaries" / "linux64" / "BridgeNative.so"
    readelf = shutil.which("readelf")
    if readelf is None:
        pytest.skip("readelf (binutils) is not installed")
    dyn = subprocess.run([readelf, "-d", str(so)], capture_output=True, text=True).stdout
    needed = [line.split("[")[1].rstrip("]") for line in dyn.splitlines() if "(NEEDED)" in line]
    allowed = ("libc.so", "libm.so", "libstdc++.so", "libgcc_s.so", "libasan.so", "libubsan.so")
    assert needed and all(n.startswith(allowed) for n in needed), needed


# ---- equivalence ----------------------------------------------------------------------------


def test_full_fe_equals_pythonfmu_to_1e10_of_peak(fmus, outputs, tmp_path):
    """n_modes = 0: every output, 300 steps of random loads with contact masses on all 32
    contacts (on and off the spans), within 1e-10 of each channel's peak or twice the NumPy
    kernel's own spread under OpenBLAS's generic kernels, whichever is larger (about 1e-10)."""
    loads = random_loads(300, seed=1)
    runs = []
    for i, fmu in enumerate(fmus):
        d = Driver(fmu, tmp_path / str(i))
        d.start({"n_modes": 0})
        runs.append(d.run(loads, outputs))
        d.free()
    assert np.abs(runs[0]).max() > 0
    spread = blas_kernel_spread(loads, tmp_path)
    assert spread < 1e-9  # the reference's round-off: small
    assert worst(runs[1], runs[0]) < max(1e-10, 2 * spread)


@pytest.mark.parametrize("mass", [True, False], ids=["with-contact-mass", "no-contact-mass"])
def test_modal_equals_pythonfmu_within_the_references_own_spread(fmus, outputs, tmp_path, mass):
    """The default 32 modes: every output, 300 steps of random loads, within twice the spread of
    the NumPy kernel under two other LAPACK eigen-drivers (measured here; about 2e-9)."""
    loads = random_loads(300, seed=2, mass=mass)
    runs = []
    for i, fmu in enumerate(fmus):
        d = Driver(fmu, tmp_path / str(i))
        d.start()
        runs.append(d.run(loads, outputs))
        d.free()
    spread = kernel_spread(loads)
    assert 1e-11 < spread < 1e-8  # the reference's uncertainty: small, and not zero
    assert worst(runs[1], runs[0]) < 2 * spread


def test_other_parameters_and_step_sizes_equal_pythonfmu(fmus, outputs, tmp_path):
    """Two spans of 24 m, 10 elements, 12 modes, ζ = 2 %, other levers; steps of 1, 0.5, 2, 1 ms
    (the Newmark constants rebuilt, the state kept)."""
    integers = {"n_spans": 2, "n_elements": 10, "n_modes": 0}
    reals = {"span_length": 24.0, "damping_ratio": 0.02, "e": 1.5, "h4": 2.0, "EI_y": 2.0e11}
    steps = [1e-3] * 50 + [5e-4] * 50 + [2e-3] * 50 + [1e-3] * 50
    loads = random_loads(len(steps), seed=3)
    runs = []
    for i, fmu in enumerate(fmus):
        d = Driver(fmu, tmp_path / str(i))
        d.start(integers, reals)
        runs.append(d.run(loads, outputs, steps=steps))
        d.free()
    assert worst(runs[1], runs[0]) < 1e-10


# ---- errors ---------------------------------------------------------------------------------


def _callbacks(sink):
    """FMI callbacks whose logger calls ``sink(status, message)`` (FMPy's callback types)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    def logger(env, name, status, category, message):
        sink(status, message.decode())

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


def _logged(fmu, tmp_path):
    messages = []
    d = Driver(fmu, tmp_path / "logged", callbacks=_callbacks(lambda s, m: messages.append(m)))
    return d, messages


@pytest.mark.parametrize("name, value, expected", [
    ("n_spans", 0, "n_spans must be an integer >= 1, got 0"),
    ("n_elements", 1, "n_elements must be an integer >= 2, got 1"),
    ("n_modes", 500, "n_modes must be at most 99 (the non-axial modes of a span with "
                     "n_elements=20), got 500"),
    ("span_length", -1.0, "span_length must be positive, got -1 m"),
    ("m", 0.0, "m must be positive, got 0 kg/m"),
    ("damping_ratio", 1.0, "damping_ratio must be in [0, 1), got 1"),
])
def test_bad_parameter_is_fmi2Error_naming_it(fmus, tmp_path, name, value, expected):
    """The kernel's rule and message (BridgeParams), at fmi2ExitInitializationMode; the FMU is
    then in the error state until fmi2Reset, after which it runs."""
    d, messages = _logged(fmus[1], tmp_path)
    d.fmu.setupExperiment(startTime=0.0)
    if isinstance(value, int):
        d.fmu.setInteger([d.vr[name]], [value])
    else:
        d.set({name: value})
    d.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        d.fmu.exitInitializationMode()
    assert any(expected in m for m in messages), (expected, messages)
    with pytest.raises(FMICallException):
        d.fmu.doStep(0.0, H)
    assert any("not allowed in the error state" in m for m in messages)
    d.fmu.reset()
    d.start()
    d.fmu.doStep(0.0, H)
    d.free()


def test_misuse_is_fmi2Error_naming_the_variable_not_a_crash(fmus, tmp_path):
    d, messages = _logged(fmus[1], tmp_path)
    with pytest.raises(FMICallException):
        d.fmu.doStep(0.0, H)  # before initialization
    d.start()
    for call, args, text in [
        (d.fmu.setReal, ([d.vr["contact[1].z"]], [1.0]), "contact[1].z is an output"),
        (d.fmu.setReal, ([d.vr["span_length"]], [30.0]), "span_length is a fixed parameter"),
        (d.fmu.setInteger, ([d.vr["n_modes"]], [10]), "n_modes is a fixed parameter"),
        (d.fmu.setReal, ([d.vr["contact[3].Fz"]], [float("nan")]), "contact[3].Fz must be finite"),
        (d.fmu.setReal, ([d.vr["contact[2].x"]], [float("inf")]), "contact[2].x must be finite"),
        (d.fmu.getReal, ([10_000],), "value reference 10000 does not exist"),
        (d.fmu.getReal, ([d.vr["n_spans"]],), "n_spans is an Integer variable, not Real"),
        (d.fmu.getInteger, ([d.vr["m"]],), "m is a Real variable, not Integer"),
        (d.fmu.getBoolean, ([0],), "no Boolean variables"),
        (d.fmu.doStep, (0.0, 0.0), "communicationStepSize must be positive and finite"),
        (d.fmu.doStep, (0.0, float("nan")), "communicationStepSize must be positive and finite"),
        (d.fmu.doStep, (0.5, H), "currentCommunicationPoint 0.5 s is not the FMU's time 0 s"),
        (d.fmu.enterInitializationMode, (), "not allowed in the stepping state"),
    ]:
        with pytest.raises(FMICallException):
            call(*args)
        assert any(text in m for m in messages), (text, messages)
    # a refused set changes nothing, and the instance keeps running
    assert d.get(["contact[3].Fz"])[0] == 0.0
    assert d.fmu.getInteger([d.vr["n_modes"]]) == [32]
    d.fmu.doStep(0.0, H)
    d.free()


# ---- reset and state ------------------------------------------------------------------------


def test_reset_then_reuse_equals_a_fresh_instance(fmus, outputs, tmp_path):
    loads = random_loads(200, seed=4)
    d = Driver(fmus[1], tmp_path / "u")
    d.start({"n_modes": 20})
    first = d.run(loads, outputs)
    d.fmu.reset()
    d.start()  # the defaults again after the reset
    second = d.run(loads, outputs)
    d.free()
    fresh = Driver(fmus[1], tmp_path / "v")
    fresh.start()
    expected = fresh.run(loads, outputs)
    fresh.free()
    np.testing.assert_array_equal(second, expected)
    assert not np.array_equal(first, second)


@pytest.mark.parametrize("n_modes", [32, 0])
def test_get_set_and_serialized_state_roll_back_exactly(fmus, outputs, tmp_path, n_modes):
    loads = random_loads(300, seed=5)
    d = Driver(fmus[1], tmp_path / "u")
    d.start({"n_modes": n_modes})
    d.run(loads[:150], outputs)
    state = d.fmu.getFMUstate()
    serialized = d.fmu.serializeFMUstate(state)
    after = d.run(loads[150:], outputs, t0=150 * H)
    d.fmu.setFMUstate(state)
    again = d.run(loads[150:], outputs, t0=150 * H)
    np.testing.assert_array_equal(again, after)
    restored = d.fmu.deSerializeFMUstate(serialized)
    d.fmu.setFMUstate(restored)
    third = d.run(loads[150:], outputs, t0=150 * H)
    np.testing.assert_array_equal(third, after)
    d.fmu.freeFMUstate(state)
    d.fmu.freeFMUstate(restored)
    d.free()


# ---- start values from resources/start_values.json -----------------------------------------


def _with_start_values(fmu, target, content):
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item.filename))
        dst.writestr("resources/start_values.json", content)
    return target


def test_start_values_file_sets_the_parameters_at_instantiate(fmus, outputs, tmp_path):
    """A copy with two 24 m spans and 12 modes in resources/start_values.json (as
    ``trainbridge export-ssp`` writes), no parameter set by the host, equals the pythonfmu Bridge
    with the same parameters set by the host; fmi2Reset returns to the file's values."""
    values = {"n_spans": 2, "span_length": 24.0, "n_modes": 0, "damping_ratio": 0.015}
    copy = _with_start_values(fmus[1], tmp_path / "copy.fmu", json.dumps(values))
    loads = random_loads(150, seed=6)
    d = Driver(copy, tmp_path / "c")
    d.start()
    native = d.run(loads, outputs)
    d.fmu.reset()
    assert d.fmu.getInteger([d.vr["n_spans"], d.vr["n_modes"]]) == [2, 0]
    assert d.get(["span_length"])[0] == 24.0
    d.free()
    p = Driver(fmus[0], tmp_path / "p")
    p.start({"n_spans": 2, "n_modes": 0}, {"span_length": 24.0, "damping_ratio": 0.015})
    python = p.run(loads, outputs)
    p.free()
    assert worst(native, python) < 1e-10
    assert np.abs(native[:, outputs.index("span[3].mid.z")]).max() == 0.0  # no third span


@pytest.mark.parametrize("content, expected", [
    ('{"n_spans": 2,', "syntax error"),
    ('{"speed": 2}', "speed is not a parameter of this FMU"),
    ('{"contact[1].x": 2}', "contact[1].x is not a parameter of this FMU"),
    ('{"m": "heavy"}', "the value of m is not a number"),
    ('{"m": 1e999}', "m must be finite"),
])
def test_malformed_start_values_file_fails_instantiate_with_a_message(fmus, tmp_path, content,
                                                                      expected):
    copy = _with_start_values(fmus[1], tmp_path / "bad.fmu", content)
    md = read_model_description(str(copy))
    messages = []
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(copy), unzipdir=str(tmp_path / "u")),
                    modelIdentifier="BridgeNative", instanceName="bad")
    with pytest.raises(Exception):
        fmu.instantiate(callbacks=_callbacks(lambda s, m: messages.append(m)))
    assert any(expected in m for m in messages), (expected, messages)


# ---- no Python at run time ------------------------------------------------------------------


def test_runs_in_fmpy_with_the_project_numpy_and_pythonfmu_blocked(fmus, tmp_path):
    """A static wheel load of 100 kN at mid-span of span 1 for 0.2 s: the deck deflects
    downwards (z < 0) by the order of the static deflection F L³ / (48 EI) = 0.18 mm."""
    script = textwrap.dedent(f"""
        import sys
        for name in ("fmus", "orchestrator", "pdem", "pythonfmu", "scipy"):
            sys.modules[name] = None   # any import of these now fails
        from fmpy import simulate_fmu
        r = simulate_fmu({str(fmus[1])!r}, stop_time=0.2, step_size=1e-3,
                         start_values={{"contact[1].x": 16.0, "contact[1].Fz": 1e5}},
                         output=["span[1].mid.z"])
        print(min(r["span[1].mid.z"]))
    """)
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    static = 1e5 * 32.0**3 / (48 * 377.4e9)
    assert -2.5 * static < float(out.stdout) < -0.5 * static


def test_runs_in_ecos_without_ld_preload(fmus, tmp_path):
    """The C++ host ecos loads the FMU with no LD_PRELOAD and no PYTHONPATH."""
    import csv

    import ecospy

    binary = Path(ecospy.__file__).parent / "binaries" / "ecos"
    ecos = tmp_path / "ecos"
    shutil.copy2(binary, ecos)  # the wheel installs it without the executable bit
    ecos.chmod(0o755)
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    # ecos sets no inputs: the bridge, with 20 modes from the copy's start_values.json, stays at
    # rest; the check is that a host without Python loads, initialises and steps it
    fmu = _with_start_values(fmus[1], tmp_path / NATIVE_BRIDGE_FMU, '{"n_modes": 20}')
    out = subprocess.run([str(ecos), "simulate", "--path", str(fmu), "--stepSize", "0.001",
                          "--stopTime", "0.1"], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    files = list(tmp_path.rglob("*.csv"))
    assert files, out.stdout
    with open(files[0]) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 100
    key = next(k for k in rows[0] if k.strip().endswith("span[1].mid.z[REAL]"))
    assert float(rows[-1][key]) == 0.0  # no load: the bridge stays at rest


# ---- robustness -----------------------------------------------------------------------------


def _statm_rss_kib():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="needs Linux /proc")
def test_a_million_steps_and_ten_thousand_states_without_memory_growth(fmus, tmp_path):
    d = Driver(fmus[1], tmp_path / "u")
    d.start()
    fmu = d.fmu
    do_step, component = fmu.fmi2DoStep, fmu.component
    ivr = [d.vr[n] for n in INPUTS]
    loads = random_loads(1000, seed=7, speed=0.0)

    def run(n_steps, start):
        for n in range(start, start + n_steps):
            if n % 1000 == 0:
                fmu.setReal(ivr, list(loads[(n // 1000) % 1000]))
            do_step(component, n * H, H, 1)

    run(10_000, 0)
    states = [fmu.getFMUstate() for _ in range(3)]
    for s in states:
        fmu.freeFMUstate(s)
    before = _statm_rss_kib()
    run(990_000, 10_000)
    for _ in range(10_000):  # each state holds about 10 kB: a leak would show as 100 MB
        s = fmu.getFMUstate()
        fmu.setFMUstate(s)
        fmu.freeFMUstate(s)
    after = _statm_rss_kib()
    z = d.get(["span[1].mid.z"])[0]
    d.free()
    assert after - before < 1024, f"RSS grew by {after - before} KiB"
    assert math.isfinite(z) and z != 0.0


def _libasan():
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    path = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True,
                          text=True).stdout.strip()
    return path if path and Path(path).is_file() else None


def test_fmu_tier_under_address_and_undefined_sanitizers(fmus, tmp_path):
    """This module's FMPy tests again, on a build with -fsanitize=address,undefined (any
    out-of-bounds access, use after free or undefined behaviour aborts the run)."""
    if os.environ.get(SANITIZED_ENV):
        pytest.skip("already running on the sanitizer build")
    libasan = _libasan()
    if libasan is None:
        pytest.skip("gcc's libasan is not installed")
    fmu = build_native_bridge(tmp_path, fmus[0], sanitize=True)
    env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0:abort_on_error=1",
               UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1", **{SANITIZED_ENV: str(fmu)})
    skip = ["sanitizers", "ecos", "needs_no_python", "carries_sources", "million_steps",
            "compile_without_warnings", "blocked"]
    out = subprocess.run([sys.executable, "-m", "pytest", __file__, "-q", "-p",
                          "no:cacheprovider", "-k", " and ".join(f"not {k}" for k in skip)],
                         cwd=Path(__file__).resolve().parents[2], env=env, capture_output=True,
                         text=True, timeout=900)
    report = out.stdout + out.stderr
    assert out.returncode == 0, report[-4000:]
    assert "AddressSanitizer" not in report and "runtime error" not in report, report[-4000:]
    assert " passed" in out.stdout
