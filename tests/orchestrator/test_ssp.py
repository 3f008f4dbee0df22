"""The SSP export gives the same numbers in libcosim and in ecos as `--coupling jacobi`.

libcosim's and ecos's fixed-step algorithms step every slave from the values transferred at the
end of the previous step (zero-order hold); orchestrator's ``jacobi`` mirrors that ordering, so
the three must agree to round-off: the bound is 1e-9 of peak (measured: about 1e-12). The ecos
command line (a C++ host, no option besides the step) writes its CSV with six decimals, so its run
is checked to the CSV's precision (5e-7 absolute).

Each check runs on an export with pythonfmu vehicles and on one with native (C) vehicles, each
against the jacobi run of the same vehicles: the hosts set no start values, so the cars reach the
study's parameters only through the start values the FMU copies carry.
"""

import csv
import os
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.native import compiler_available
from orchestrator.cli.main import main
from orchestrator.config.study import load_study

from .conftest import SHORT
from .ssp_host import ecos_series, jacobi_reference

PROBES = {"bridge.span1.mid.z": ("bridge", "span[1].mid.z"),
          "car1.body.az": ("car1", "body.az"),
          "bridge.span1.mid.az": ("bridge", "span[1].mid.az")}


_NO_COMPILER = compiler_available()


@pytest.fixture(scope="module", params=[
    "python", pytest.param("native", marks=pytest.mark.skipif(
        bool(_NO_COMPILER), reason=f"no native build tools: {_NO_COMPILER}"))])
def exported(request, tmp_path_factory, fmu_dir):
    """``(ssp path, jacobi result, n_steps, h)`` of the one-car short study, with the vehicle
    FMU ``request.param`` (``engine.vehicle_fmu``: ``"python"`` or ``"native"``)."""
    kind = request.param
    fmus = request.getfixturevalue("native_fmu_dir") if kind == "native" else fmu_dir
    tmp = tmp_path_factory.mktemp(f"ssp_{kind}")
    cfg = tmp / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n'
                   f'[engine]\nvehicle_fmu = "{kind}"\n')
    ssp = tmp / "train_bridge.ssp"
    assert main(["export-ssp", "--config", str(cfg), "--fmu-dir", str(fmus),
                 "--out", str(ssp)]) == 0
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(z.open("resources/car1.fmu")) as car:
        identifier = "VehicleNative" if kind == "native" else "Vehicle"
        assert f'modelIdentifier="{identifier}"' in car.read("modelDescription.xml").decode()
    study = load_study(overrides={**SHORT, "engine.vehicle_fmu": kind})
    ref, n_steps, h = jacobi_reference(study, fmus)
    assert ref.meta["vehicle_fmu"] == kind
    return ssp, ref, n_steps, h


def relative_error(channel, values, ref):
    mine = ref.channels[channel][: len(values)]
    return np.abs(np.asarray(values) - mine).max() / np.abs(ref.channels[channel]).max()


def test_archive_layout_and_parameter_bindings(exported):
    ssp = exported[0]
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
        starts = z.open("resources/car1.fmu")
        with zipfile.ZipFile(starts) as car:
            assert "resources/start_values.json" in car.namelist()
    assert {"SystemStructure.ssd", "resources/car1.fmu", "resources/bridge.fmu"} <= names
    assert '<ssv:ParameterSet version="1.0" name="trainbridge">' in ssd
    assert '<ssv:Parameter name="n_spans"><ssv:Integer value="3"/></ssv:Parameter>' in ssd
    assert '<ssd:Connector name="speed" kind="parameter"><ssc:Real unit="m/s"/></ssd:Connector>' in ssd
    assert '<ssc:Unit name="N"><ssc:BaseUnit kg="1" m="1" s="-2"/></ssc:Unit>' in ssd


def test_libcosim_runs_the_export_like_jacobi(exported):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    ssp, ref, n_steps, _ = exported
    execution = CosimExecution.from_ssp_file(str(ssp))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()}
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    execution.add_observer(observer)
    for slave, var in PROBES.values():
        observer.start_time_series(index[slave], refs[slave][var], CosimVariableType.REAL)
    execution.simulate_until(n_steps * 1_000_000)  # libcosim counts integer nanoseconds
    for channel, (slave, var) in PROBES.items():
        _, steps, values = observer.time_series_real_samples(
            index[slave], refs[slave][var], 0, n_steps + 1)
        steps, values = np.asarray(steps), np.asarray(values)
        assert steps.size > 0.99 * n_steps
        err = np.abs(values - ref.channels[channel][steps]).max() / np.abs(
            ref.channels[channel]).max()
        assert err < 1e-9, f"{channel}: libcosim vs jacobi differ by {err:.3g} of peak"


def test_ecos_library_runs_the_export_like_jacobi(exported):
    """ecos (through its C API, full double precision) with no parameter set named."""
    ssp, ref, n_steps, h = exported
    for channel, values in ecos_series(ssp, n_steps, h, PROBES).items():
        assert len(values) == len(ref.channels[channel])
        err = relative_error(channel, values, ref)
        assert err < 1e-9, f"{channel}: ecos vs jacobi differ by {err:.3g} of peak"


def test_ecos_command_line_runs_the_export_with_no_option(exported, tmp_path):
    """`ecos simulate --path system.ssp`: no --parameterSet, no LD_PRELOAD."""
    import ecospy

    ssp, ref, n_steps, h = exported
    ecos = tmp_path / "ecos"
    shutil.copy2(Path(ecospy.__file__).parent / "binaries" / "ecos", ecos)
    ecos.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    env["PYTHONPATH"] = sysconfig.get_paths()["purelib"]
    local = tmp_path / "system.ssp"
    shutil.copy2(ssp, local)
    done = subprocess.run([str(ecos), "simulate", "--path", str(local), "--stepSize", repr(h),
                           "--stopTime", repr(n_steps * h)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    with open(tmp_path / "system.csv") as fh:
        rows = list(csv.reader(fh))
    header = [c.strip() for c in rows[0]]
    for channel, (slave, var) in PROBES.items():
        col = header.index(f"{slave}::{var}[REAL]")
        values = [float(r[col]) for r in rows[1:]]
        assert len(values) >= n_steps
        mine = ref.channels[channel][: len(values)]
        assert np.abs(mine).max() > 1e-4  # the train moved: the parameters reached ecos
        # the CSV prints six decimals: each value within 5e-7 of the unrounded one
        err = np.abs(np.asarray(values) - mine).max()
        assert err <= 5e-7 * (1 + 1e-9), f"{channel}: ecos CLI vs jacobi differ by {err:.3g}"


def test_libcosim_runs_the_8_car_default_export_like_jacobi(tmp_path, capsys, fmu_dir, default_smooth_runs):
    """The 8-car default case (smooth rail, 5977 steps). Measured, relative to the peak: 7.1e-13
    (span-1 mid-span z), 2.2e-11 (az), 1.7e-12 and 3.3e-12 (car 1 and car 8 body az). Tolerance
    1e-9 (margin 46 on the largest): far above the round-off of a few thousand steps, far below any
    difference in the coupling order (Gauss–Seidel differs by 1e-3)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    cfg = tmp_path / "study.toml"
    cfg.write_text('[track]\nirregularity = "none"\n')  # the 8-car default, smooth rail
    ssp = tmp_path / "train_bridge.ssp"
    assert main(["export-ssp", "--config", str(cfg), "--fmu-dir", str(fmu_dir),
                 "--out", str(ssp)]) == 0
    assert f"wrote {ssp}" in capsys.readouterr().out
    with zipfile.ZipFile(ssp) as z:
        assert {"SystemStructure.ssd", "resources/car8.fmu", "resources/bridge.fmu"} <= \
            set(z.namelist())

    ref = default_smooth_runs["jacobi"]
    n_steps = ref.time.size - 1

    execution = CosimExecution.from_ssp_file(str(ssp))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()}
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    execution.add_observer(observer)
    assert sorted(index) == ["bridge"] + [f"car{i}" for i in range(1, 9)]
    probes = {"bridge.span1.mid.z": ("bridge", "span[1].mid.z"),
              "bridge.span1.mid.az": ("bridge", "span[1].mid.az"),
              "car1.body.az": ("car1", "body.az"),
              "car8.body.az": ("car8", "body.az")}
    for slave, var in probes.values():
        observer.start_time_series(index[slave], refs[slave][var], CosimVariableType.REAL)
    execution.simulate_until(n_steps * 1_000_000)  # libcosim counts integer nanoseconds
    for channel, (slave, var) in probes.items():
        _, steps, values = observer.time_series_real_samples(
            index[slave], refs[slave][var], 0, n_steps + 1)
        steps, values = np.asarray(steps), np.asarray(values)
        assert steps.size == n_steps  # every step observed (steps 1..n)
        mine = ref.channels[channel][steps]
        err = np.abs(values - mine).max() / np.abs(ref.channels[channel]).max()
        assert err < 1e-9, f"{channel}: libcosim vs jacobi differ by {err:.3g} of peak"
