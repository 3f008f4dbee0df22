"""The co-simulation master on FMI 3.0 FMUs (``[engine] fmi = 3``): the same numbers as FMI 2.

Both FMI versions run the same kernels behind adapters that share one variable table, so the
results must agree to 1e-12 of each channel's peak (they are in fact bitwise equal); the FMI 2
runs are the reference, themselves checked against the monolithic solve (test_cosim.py).
"""

import contextlib
import io
import json
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from fmus.build import build_all
from fmus.vehicle.params import TRAILER
from orchestrator.fmi.locate import locate_fmus
from orchestrator.cli.main import main
from orchestrator.engines.cosim import CosimEngine
from orchestrator.fmi.slaves import FmuArchive, Slave3
from orchestrator.config.study import load_study
from orchestrator.errors import StudyError

from .conftest import DEFAULT_SMOOTH, SHORT

ALL_CHANNELS = ["bridge.*", "car*.*"]


@pytest.fixture(scope="module")
def fmu3_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus3")
    build_all(out, fmi=3)
    return out


def _run(overrides, fmu_dir, coupling=None):
    study = load_study(overrides=overrides)
    engine = CosimEngine(study, fmu_dir=fmu_dir, coupling=coupling)
    try:
        return engine.run(None)
    finally:
        engine.close()


def _worst(result, reference):
    assert set(result.channels) == set(reference.channels)
    return max(np.abs(result.channels[c] - reference.channels[c]).max()
               / max(reference.peak(c), 1e-300) for c in reference.channels)


def test_master_drives_fmi3_fmus_through_slave3(fmu3_dir):
    archive = FmuArchive(fmu3_dir / "Vehicle.fmu")
    try:
        assert archive.fmi_version == 3
        slave = archive.instantiate("car1")
        try:
            assert isinstance(slave, Slave3)
            slave.initialize({"speed": 50.0, "x0": 10.0})
            port = slave.port(["wheelset[1].x", "wheelset[1].Fz"])
            slave.do_step(0.0, 1e-3)
            slave.get(port)
            # x = x0 + v t - (offset of wheelset 1 behind the car's front end)
            offset = TRAILER.wheelset_offsets()[0]
            np.testing.assert_allclose(port.values[0], 10.0 + 50.0 * 1e-3 - offset, atol=1e-12)
            assert port.values[1] > 1e5  # the static wheel load, ~143 kN
        finally:
            slave.free()
    finally:
        archive.close()


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi", "iterative"])
def test_one_car_short_study_fmi3_equals_fmi2(fmu_dir, fmu3_dir, coupling):
    """The default one-car short study; ``iterative`` rolls the FMI 3 FMUs back
    (fmi3GetFMUState/SetFMUState)."""
    overrides = {**SHORT, "output.channels": ALL_CHANNELS, "engine.vehicle_fmu": "python"}
    two = _run(overrides, fmu_dir, coupling)
    three = _run({**overrides, "engine.fmi": 3}, fmu3_dir, coupling)
    assert three.meta["fmi"] == 3 and two.meta["fmi"] == 2
    assert three.meta["vehicle_fmu"] == "python"
    assert _worst(three, two) <= 1e-12
    assert max(two.peak(c) for c in two.channels if c.endswith(".Fz")) > 1e5  # loads present


def test_default_eight_car_smooth_run_fmi3_equals_fmi2(fmu3_dir, default_smooth_runs):
    three = _run({**DEFAULT_SMOOTH, "engine.fmi": 3}, fmu3_dir, "gauss-seidel")
    assert len(three.channels["car8.body.az"]) > 5000
    assert _worst(three, default_smooth_runs["gauss-seidel"]) <= 1e-12


def test_result_file_records_fmi_3_and_the_python_vehicle(fmu3_dir, tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n'
                   '[track]\nirregularity = "none"\n[engine]\nfmi = 3\n')
    out = tmp_path / "r.h5"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", "--config", str(cfg), "--fmu-dir", str(fmu3_dir),
                     "--out", str(out)]) == 0
    with h5py.File(out, "r") as f:
        assert int(f.attrs["fmi"]) == 3
        assert f.attrs["vehicle_fmu"] == "python"
        fmus = f.attrs["fmus"]
    # provenance: FMI 3.0 names the GUID instantiationToken
    record = json.loads(fmus)
    assert [r["fmi_version"] for r in record] == ["3.0", "3.0"]
    assert all(r["guid"] for r in record)


@pytest.mark.parametrize("value", [4, "3", 2.0, True])
def test_engine_fmi_other_values_are_exit_2(value, tmp_path, capsys):
    with pytest.raises(StudyError) as info:
        load_study(overrides={"engine.fmi": value})
    assert info.value.setting == "engine.fmi"
    cfg = tmp_path / "s.toml"
    cfg.write_text(f"[engine]\nfmi = {value!r}\n".replace("True", "true").replace("'", '"'))
    assert main(["run", "--config", str(cfg), "--out", str(tmp_path / "r.h5")]) == 2
    assert "engine.fmi" in capsys.readouterr().err


def test_fmu_dir_of_the_other_fmi_version_is_exit_2(fmu_dir, fmu3_dir):
    with pytest.raises(StudyError, match="FMI 2.0, but engine.fmi is 3"):
        locate_fmus(fmu_dir, fmi=3)
    with pytest.raises(StudyError, match="FMI 3.0, but engine.fmi is 2"):
        locate_fmus(fmu3_dir, fmi=2)


def test_build_cache_keeps_fmi2_and_fmi3_apart(tmp_path, monkeypatch):
    monkeypatch.setenv("TRAINBRIDGE_CACHE", str(tmp_path))
    monkeypatch.setattr("fmus.native.compiler_available", lambda: "disabled by the test")
    built = []

    def fake_build(out, n_contacts, fmi=2):
        built.append(fmi)
        paths = tuple(Path(out) / f"{name}.fmu" for name in ("Vehicle", "Bridge"))
        for p in paths:
            with zipfile.ZipFile(p, "w") as z:
                z.writestr("modelDescription.xml", f'<fmiModelDescription fmiVersion="{fmi}.0"/>')
        return paths

    monkeypatch.setattr("fmus.build.build_all", fake_build)
    two = locate_fmus(fmi=2)
    three = locate_fmus(fmi=3)
    assert built == [2, 3]
    assert two[0].parent != three[0].parent and three[0].parent.name.endswith("-fmi3")
    assert locate_fmus(fmi=3) == three and locate_fmus(fmi=2) == two
    assert built == [2, 3]  # both cached, neither rebuilt


def test_fmi3_errors_are_typed_and_name_the_variable(fmu3_dir):
    """A bad parameter and a wrong communication point: FmiError naming the call and the cause
    (fmi3Error through the FMU's guard); the instance can still be freed, and a new one runs."""
    from orchestrator.fmi.slaves import FmiError

    archive = FmuArchive(fmu3_dir / "Vehicle.fmu")
    try:
        bad = archive.instantiate("car1")
        with pytest.raises(FmiError, match="fmi3ExitInitializationMode.*k1z must be positive"):
            bad.initialize({"k1z": -3.0})
        bad.free()
        good = archive.instantiate("car2")
        good.initialize({"speed": 10.0})
        good.do_step(0.0, 1e-3)
        with pytest.raises(FmiError, match="fmi3DoStep.*currentCommunicationPoint 5.0 s"):
            good.do_step(5.0, 1e-3)
        good.free()
    finally:
        archive.close()
