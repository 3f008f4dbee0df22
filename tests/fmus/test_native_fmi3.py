"""The FMI 3.0 native FMUs (``VehicleNative.fmu``, ``BridgeNative.fmu`` built with ``fmi = 3``)
against their FMI 2.0 builds, and on their own.

The reference for the numbers is the FMI 2.0 native FMU of the same model, itself checked against
the pythonfmu FMUs to 1e-10 of peak (``test_native_vehicle.py``, ``test_native_bridge.py``): the
FMI 3.0 build must give the same outputs through FMPy's ``FMU3Slave`` as the FMI 2.0 build through
``FMU2Slave``, for the same inputs. The interface reference is the pythonfmu3 FMU's model
description. Misuse through raw fmi3 calls is in ``test_hostile_host.py`` (``fmi3_misuse``).
"""

import csv
import ctypes
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from fmus.build import build_all
from fmus.native import compiler_available
from fmus.native_bridge import bridge_build_tools_missing
from fmus.native_fmi3 import build_native_bridge3, build_native_vehicle3
from fmus.vehicle.params import TRACTOR

from .test_native_bridge import random_loads
from .test_native_vehicle import INPUTS as VEHICLE_INPUTS
from .test_native_vehicle import TRAILER_STATIC_LOAD, _libasan, rail_motion

H = 1e-3
NC = 32
BRIDGE_INPUTS = [f"contact[{c}].{q}" for q in ("x", "Fy", "Mx", "Fz", "m", "J")
                 for c in range(1, NC + 1)]

_MISSING = compiler_available() or bridge_build_tools_missing()
pytestmark = pytest.mark.skipif(bool(_MISSING), reason=f"no native build tools: {_MISSING}")


#: Set by :func:`test_fmi3_tier_under_address_and_undefined_sanitizers`: a directory whose
#: ``fmi3`` folder holds sanitizer builds of the FMI 3.0 native FMUs.
SANITIZED_ENV = "TB_TEST_NATIVE_FMI3_DIR"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """``{2: dir, 3: dir}``, each with the pythonfmu and native FMUs of that FMI version, built by
    the library call behind ``trainbridge build --native --fmi N``."""
    if os.environ.get(SANITIZED_ENV):
        root = Path(os.environ[SANITIZED_ENV])
        return {fmi: root / f"fmi{fmi}" for fmi in (2, 3)}
    out = tmp_path_factory.mktemp("native3")
    for fmi in (2, 3):
        build_all(out / f"fmi{fmi}", fmi=fmi, native=True)
    return {fmi: out / f"fmi{fmi}" for fmi in (2, 3)}


class Driver:
    """One instance of an FMI 2.0 or 3.0 FMU through FMPy, with value references by name."""

    def __init__(self, fmu, unzip_dir, name="x"):
        self.md = read_model_description(str(fmu))
        self.fmi = int(self.md.fmiVersion[0])
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        directory = extract(str(fmu), unzipdir=str(unzip_dir))
        kwargs = dict(unzipDirectory=directory, instanceName=name,
                      modelIdentifier=self.md.coSimulation.modelIdentifier)
        if self.fmi == 2:
            self.fmu = FMU2Slave(guid=self.md.guid, **kwargs)
        else:
            self.fmu = FMU3Slave(guid=self.md.instantiationToken, **kwargs)
        self.fmu.instantiate()
        self.fmu.fmiCallLogger = None
        self.t = 0.0

    def start(self, reals=None, integers=None):
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        if integers:
            vrs, vals = [self.vr[n] for n in integers], [int(v) for v in integers.values()]
            (self.fmu.setInteger if self.fmi == 2 else self.fmu.setInt32)(vrs, vals)
        if reals:
            self.set(reals)
        self.fmu.exitInitializationMode()

    def set(self, values):
        vrs, vals = [self.vr[n] for n in values], [float(v) for v in values.values()]
        (self.fmu.setReal if self.fmi == 2 else self.fmu.setFloat64)(vrs, vals)

    def get(self, names):
        vrs = [self.vr[n] for n in names]
        return np.array((self.fmu.getReal if self.fmi == 2 else self.fmu.getFloat64)(vrs))

    def run(self, inputs, input_names, outputs, steps):
        """Outputs after each setting of the inputs and after each step."""
        rows = [self.get(outputs)]
        for row, h in zip(inputs, steps):
            self.set(dict(zip(input_names, row)))
            rows.append(self.get(outputs))
            self.fmu.doStep(self.t, h)
            self.t += h
            rows.append(self.get(outputs))
        return np.array(rows)

    def free(self):
        self.fmu.freeInstance()


def _outputs(fmu):
    return [v.name for v in read_model_description(str(fmu)).modelVariables
            if v.causality == "output"]


def _worst(a, b):
    peak = np.maximum(np.abs(b).max(axis=0), 1e-300)
    return float((np.abs(a - b).max(axis=0) / peak).max())


def _both(built, name, tmp_path, inputs, input_names, steps, reals=None, integers=None):
    """The outputs of the FMI 2.0 and FMI 3.0 builds of ``name`` under the same inputs."""
    outputs = _outputs(built[2] / name)
    runs = []
    for fmi in (2, 3):
        d = Driver(built[fmi] / name, tmp_path / f"{name}{fmi}")
        d.start(reals, integers)
        runs.append(d.run(inputs, input_names, outputs, steps))
        d.free()
    return runs


# ---- interface ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["VehicleNative.fmu", "BridgeNative.fmu"])
def test_fmpy_validation_is_clean(built, name):
    md = read_model_description(str(built[3] / name))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None
    assert validate_fmu(str(built[3] / name)) == []


@pytest.mark.parametrize("native, python", [("VehicleNative.fmu", "Vehicle.fmu"),
                                            ("BridgeNative.fmu", "Bridge.fmu")])
def test_interface_is_the_pythonfmu3_fmus(built, native, python):
    """Variables (with the independent time), units, type definitions and model structure are
    the pythonfmu3 FMU's, byte for byte; the implementation part is the native one."""
    def root(path):
        with zipfile.ZipFile(path) as z:
            return ET.fromstring(z.read("modelDescription.xml"))

    ours, theirs = root(built[3] / native), root(built[3] / python)
    for part in ("UnitDefinitions", "TypeDefinitions", "ModelVariables", "ModelStructure",
                 "LogCategories", "DefaultExperiment"):
        a, b = ours.find(part), theirs.find(part)
        assert (a is None) == (b is None), part
        if a is not None:
            for e in (a, b):
                ET.indent(e)
            assert ET.tostring(a) == ET.tostring(b), part
    cs = ours.find("CoSimulation")
    assert cs.get("modelIdentifier") == native.removesuffix(".fmu")
    assert cs.get("needsExecutionTool") == "false" and cs.get("hasEventMode") == "false"
    assert ours.get("instantiationToken") != theirs.get("instantiationToken")


@pytest.mark.parametrize("name, sources", [
    ("VehicleNative.fmu", ["model.c", "start_values.c", "tb_fmi2.c", "fmi3.c"]),
    ("BridgeNative.fmu", ["model.c", "start_values.c", "tb_fmi2.c", "fmi3.c", "eigen_sygv.cpp"])])
def test_build_description_and_rebuild_from_sources(built, name, sources, tmp_path):
    """buildDescription.xml is valid against FMI 3.0's schema, lists the compiled files, and
    FMPy's source-FMU build rebuilds the binary from sources/ alone."""
    from fmpy.build import build_platform_binary
    from fmpy.model_description import read_build_description

    fmu = built[3] / name
    with zipfile.ZipFile(fmu) as z:
        description = ET.fromstring(z.read("sources/buildDescription.xml"))
        z.extractall(tmp_path / "fmu")
    assert description.get("fmiVersion") == "3.0"
    configs = read_build_description(str(fmu), validate=True)
    assert configs[0].sourceFileSets[0].sourceFiles == sources
    identifier = name.removesuffix(".fmu")
    binary = tmp_path / "fmu" / "binaries" / "x86_64-linux" / f"{identifier}.so"
    binary.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(tmp_path / "fmu", tmp_path / "build")
    assert binary.is_file()


@pytest.mark.parametrize("name", ["VehicleNative.fmu", "BridgeNative.fmu"])
def test_binary_exports_every_fmi3_function_and_nothing_else(built, name, tmp_path):
    """The FMI 2.0 plumbing is compiled in as static functions: the library's dynamic symbols
    are the FMI 3.0 functions, all 75 that the standard's fmi3FunctionTypes.h declares."""
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) is not installed")
    identifier = name.removesuffix(".fmu")
    with zipfile.ZipFile(built[3] / name) as z:
        z.extract(f"binaries/x86_64-linux/{identifier}.so", tmp_path)
    out = subprocess.run([nm, "-D", "--defined-only", str(tmp_path / "binaries" / "x86_64-linux"
                                                          / f"{identifier}.so")],
                         capture_output=True, text=True, check=True).stdout
    symbols = {line.split()[-1] for line in out.splitlines() if line.split()[1] in "TW"}
    header = (Path(__file__).resolve().parents[2] / "fmus" / "fmi_headers"
              / "fmi3FunctionTypes.h").read_text()
    declared = set(re.findall(r"\btypedef\s+[\w*\s]+?\b(fmi3\w+)TYPE\b", header))
    assert len(declared) == 75 and symbols == declared, symbols ^ declared


@pytest.mark.parametrize("name", ["VehicleNative.fmu", "BridgeNative.fmu"])
def test_carried_sources_compile_without_warnings(built, name, tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    with zipfile.ZipFile(built[3] / name) as z:
        z.extractall(tmp_path)
    src = tmp_path / "sources"
    out = subprocess.run([cc, "-std=c99", str(src / "fmi3.c"), "-Wall", "-Wextra", "-Wpedantic",
                          "-Werror", "-fsyntax-only", "-I", str(src)], capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr


# ---- equivalence with the FMI 2.0 build -----------------------------------------------------


@pytest.mark.parametrize("params", [None, {**TRACTOR.as_dict(), "speed": 60.0, "x0": -30.0}],
                         ids=["trailer", "tractor"])
def test_vehicle_fmi3_equals_fmi2_under_random_rail_motion(built, tmp_path, params):
    """Every output, 2000 steps of random rail motion on all 36 inputs, 1e-10 of peak."""
    motion = rail_motion(2000, H, seed=3)
    fmi2, fmi3 = _both(built, "VehicleNative.fmu", tmp_path, motion, VEHICLE_INPUTS,
                       [H] * len(motion), reals=params)
    assert np.abs(fmi2).max() > 0
    assert _worst(fmi3, fmi2) < 1e-10


def test_vehicle_fmi3_equals_fmi2_with_variable_step_size(built, tmp_path):
    steps = [1e-3] * 200 + [5e-4] * 200 + [2e-3] * 100 + [1e-3] * 200
    motion = rail_motion(len(steps), H, seed=4)
    fmi2, fmi3 = _both(built, "VehicleNative.fmu", tmp_path, motion, VEHICLE_INPUTS, steps)
    assert _worst(fmi3, fmi2) < 1e-10


@pytest.mark.parametrize("n_modes", [0, 32], ids=["full_fe", "modal"])
def test_bridge_fmi3_equals_fmi2_under_random_loads(built, tmp_path, n_modes):
    """Every output, 300 steps of random loads with contact masses on all 32 contacts (on and
    off the spans), 1e-10 of peak; full FE and the default 32 modes (one eigen-solver, so no
    spread between the two)."""
    loads = random_loads(300, seed=5)
    fmi2, fmi3 = _both(built, "BridgeNative.fmu", tmp_path, loads, BRIDGE_INPUTS,
                       [H] * len(loads), integers={"n_modes": n_modes})
    assert np.abs(fmi2).max() > 0
    assert _worst(fmi3, fmi2) < 1e-10


def test_fmi3_time_is_the_fmus_time(built, tmp_path):
    """The FMI 3.0 independent variable reads the FMU's time: the start, then each step end."""
    d = Driver(built[3] / "VehicleNative.fmu", tmp_path / "v")
    d.start()
    times = [d.get(["time"])[0]]
    for h in (1e-3, 5e-4, 2e-3):
        d.fmu.doStep(d.t, h)
        d.t += h
        times.append(d.get(["time"])[0])
    d.free()
    assert times == pytest.approx([0.0, 1e-3, 1.5e-3, 3.5e-3], rel=1e-15, abs=0)


# ---- another host ---------------------------------------------------------------------------


def _ecos(tmp_path, fmu):
    import ecospy

    binary = Path(ecospy.__file__).parent / "binaries" / "ecos"
    ecos = tmp_path / "ecos"
    shutil.copy2(binary, ecos)  # the wheel installs it without the executable bit
    ecos.chmod(0o755)
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    out = subprocess.run([str(ecos), "simulate", "--path", str(fmu), "--stepSize", "0.001",
                          "--stopTime", "0.1"], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    files = list(tmp_path.rglob("*.csv"))
    assert files, out.stdout
    with open(files[0]) as fh:
        return list(csv.DictReader(fh))


def test_fmi3_vehicle_runs_in_ecos_without_ld_preload(built, tmp_path):
    """ecos (C++ host, FMI 3.0 through its fmi4c loader) runs the FMI 3.0 native vehicle with no
    Python: the wheel load at rest is the closed form g (m_c/4 + m_t/2 + m_w) (paper Eq. 7)."""
    fmu = tmp_path / "VehicleNative.fmu"
    shutil.copy2(built[3] / "VehicleNative.fmu", fmu)
    rows = _ecos(tmp_path, fmu)
    assert len(rows) >= 100
    key = next(k for k in rows[0] if k.strip().endswith("wheelset[1].Fz[REAL]"))
    assert float(rows[-1][key]) == pytest.approx(TRAILER_STATIC_LOAD, rel=1e-12)


def test_fmi3_bridge_runs_in_ecos_without_ld_preload(built, tmp_path):
    """No inputs from ecos: the bridge initialises (32 modes) and stays at rest."""
    fmu = tmp_path / "BridgeNative.fmu"
    shutil.copy2(built[3] / "BridgeNative.fmu", fmu)
    rows = _ecos(tmp_path, fmu)
    assert len(rows) >= 100
    key = next(k for k in rows[0] if k.strip().endswith("span[1].mid.z[REAL]"))
    assert float(rows[-1][key]) == 0.0


# ---- robustness -----------------------------------------------------------------------------


def test_fmi3_tier_under_address_and_undefined_sanitizers(built, tmp_path, monkeypatch):
    """The equivalence tests of this module and the hostile host's FMI 3.0 misuse case again, on
    -fsanitize=address,undefined builds of both FMI 3.0 native FMUs (an out-of-bounds access, a
    use after free or undefined behaviour aborts the run)."""
    from .hostile_host import FmuKind, run_case

    if os.environ.get(SANITIZED_ENV):
        pytest.skip("already running on the sanitizer build")
    libasan = _libasan()
    if libasan is None:
        pytest.skip("gcc's libasan is not installed")
    shutil.copytree(built[2], tmp_path / "fmi2")
    (tmp_path / "fmi3").mkdir()
    for name in ("Vehicle.fmu", "Bridge.fmu"):
        shutil.copy2(built[3] / name, tmp_path / "fmi3" / name)
    vehicle = build_native_vehicle3(tmp_path / "fmi3", built[3] / "Vehicle.fmu", sanitize=True)
    bridge = build_native_bridge3(tmp_path / "fmi3", built[3] / "Bridge.fmu", sanitize=True)
    for fmu in (vehicle, bridge):
        with zipfile.ZipFile(fmu) as z:
            so = z.extract(f"binaries/x86_64-linux/{fmu.stem}.so", tmp_path / "so")
        dyn = subprocess.run(["readelf", "-d", so], capture_output=True,
                             text=True).stdout if shutil.which("readelf") else ""
        assert not dyn or ("libasan" in dyn and "libubsan" in dyn), dyn
    env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0:abort_on_error=1",
               UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1")
    out = subprocess.run([sys.executable, "-m", "pytest", __file__, "-q", "-p",
                          "no:cacheprovider", "-k", "equals or time_is"],
                         cwd=Path(__file__).resolve().parents[2], capture_output=True, text=True,
                         env={**env, SANITIZED_ENV: str(tmp_path)}, timeout=900)
    report = out.stdout + out.stderr
    assert out.returncode == 0, report[-4000:]
    assert "AddressSanitizer" not in report and "runtime error" not in report, report[-4000:]
    assert re.search(r"\b6 passed", out.stdout), out.stdout[-2000:]
    for key in ("LD_PRELOAD", "ASAN_OPTIONS", "UBSAN_OPTIONS"):
        monkeypatch.setenv(key, env[key])
    for fmu in (vehicle, bridge):
        rc, record, err = run_case(FmuKind(fmu.stem, fmu, 3, needs_resources=False),
                                   "fmi3_misuse", tmp_path / "misuse")
        assert rc == 0 and record is not None, err[-4000:]
        assert "AddressSanitizer" not in err and "runtime error" not in err, err[-4000:]


@pytest.mark.parametrize("name", ["VehicleNative.fmu", "BridgeNative.fmu"])
def test_many_steps_and_states_without_memory_growth(built, tmp_path, name):
    """10⁶ fmi3DoStep calls (vehicle; 2·10⁵ for the 3-span bridge) and 10⁴ FMU state
    save/restore/free cycles through the FMI 3.0 layer: the resident memory grows by < 1 MiB."""
    from .test_native_vehicle import _statm_rss_kib

    d = Driver(built[3] / name, tmp_path / "u")
    d.start()
    fmu = d.fmu
    do_step, instance = fmu.fmi3DoStep, fmu.component
    flags = [ctypes.c_bool() for _ in range(3)]
    last = ctypes.c_double()
    refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]
    n_steps = 1_000_000 if name.startswith("Vehicle") else 200_000

    def run(n, start):
        for k in range(start, start + n):
            do_step(instance, k * H, H, True, *refs)

    run(10_000, 0)
    for s in [fmu.getFMUState() for _ in range(3)]:
        fmu.freeFMUState(s)
    before = _statm_rss_kib()
    run(n_steps, 10_000)
    for _ in range(10_000):
        s = fmu.getFMUState()
        fmu.setFMUState(s)
        fmu.freeFMUState(s)
    after = _statm_rss_kib()
    t = d.get(["time"])[0]
    d.free()
    assert after - before < 1024, f"RSS grew by {after - before} KiB"
    assert t == pytest.approx((n_steps + 10_000) * H, rel=1e-9)
