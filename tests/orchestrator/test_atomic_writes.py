"""`trainbridge export-ssp` and `trainbridge build` publish their files by one rename: a failure
part-way leaves the previous file untouched and no partial file behind."""

import zipfile

import pytest

from orchestrator.cli.main import main
from orchestrator.config.study import load_study
from orchestrator.fmi import ssp


def test_failed_export_leaves_the_previous_archive(tmp_path, fmu_dir, monkeypatch):
    out = tmp_path / "train_bridge.ssp"
    out.write_bytes(b"previous archive")
    study = load_study(overrides={"train.cars": ["trailer"]})

    def broken(fmu, starts):
        raise OSError("disk full")

    monkeypatch.setattr(ssp, "fmu_with_start_values", broken)
    with pytest.raises(OSError, match="disk full"):
        ssp.export_ssp(study, out, fmu_dir=fmu_dir)
    assert out.read_bytes() == b"previous archive"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["train_bridge.ssp"]


def test_export_replaces_the_archive_whole(tmp_path, fmu_dir):
    out = tmp_path / "train_bridge.ssp"
    out.write_bytes(b"previous archive")
    cfg = tmp_path / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n')
    assert main(["export-ssp", "--config", str(cfg), "--fmu-dir", str(fmu_dir),
                 "--out", str(out)]) == 0
    with zipfile.ZipFile(out) as z:
        assert "SystemStructure.ssd" in z.namelist() and z.testzip() is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml", "train_bridge.ssp"]


def test_failed_build_leaves_the_previous_fmu(tmp_path, monkeypatch):
    """The guard's compilation fails after pythonfmu wrote its FMU: the previous Vehicle.fmu is
    kept and the temporary folder is gone."""
    from fmus import build

    (tmp_path / "Vehicle.fmu").write_bytes(b"previous fmu")

    def broken(dest, fmi, guid, soname=None):
        raise RuntimeError("compiler crashed")

    monkeypatch.setattr(build, "compile_guard", broken)
    with pytest.raises(RuntimeError, match="compiler crashed"):
        build.build_vehicle(tmp_path)
    assert (tmp_path / "Vehicle.fmu").read_bytes() == b"previous fmu"
    assert [p.name for p in tmp_path.iterdir()] == ["Vehicle.fmu"]
