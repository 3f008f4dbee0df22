"""Result files (layout: docs/interfaces.md), the `run` command end to end, resumable writing."""

import h5py
import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.io.results import ResultFileError, ResultWriter, read_result

STUDY = """
[train]
cars = ["trailer"]
[run]
run_in = 0.0
tail = 0.1
[track]
irregularity = "none"
"""


def test_run_writes_the_documented_layout(tmp_path, capsys, fmu_dir):
    cfg = tmp_path / "study.toml"
    cfg.write_text(STUDY)
    out = tmp_path / "run.h5"
    figs = tmp_path / "figs"
    code = main(["run", "--config", str(cfg), "--fmu-dir", str(fmu_dir), "--coupling", "jacobi",
                 "--out", str(out), "--plot", str(figs)])
    printed = capsys.readouterr().out
    assert code == 0
    assert f"wrote {out}" in printed
    with h5py.File(out, "r") as f:
        assert "[train]" in f.attrs["study"] and 'cars = ["trailer"]' in f.attrs["study"]
        assert f.attrs["engine"] == "cosim" and f.attrs["coupling"] == "jacobi"
        assert f.attrs["version"] and f.attrs["wall_time"] > 0
        n = f["time"].shape[0]
        # one trailer: (96 + 22.325 + 20) m at 240 km/h, plus 0.1 s: 2174.875 -> 2175 steps
        assert n == 2176
        assert f["front_position"][0] == -20.0
        g = f["channels/bridge.span1.mid.z"]
        assert g.attrs["unit"] == "m" and "mid-span" in g.attrs["description"]
        assert g["samples"].shape == (1, n)
        assert f["channels/car1.wheelset1.Fz"].attrs["unit"] == "N"
        assert f["channels/car1.body.az"].attrs["unit"] == "m/s^2"
        assert np.all(np.isfinite(f["channels/car1.body.az/samples"][()]))
        assert f["channels/bridge.span1.mid.z/samples"][0].min() < -1e-4
    for name in ("bridge_deflection", "bridge_acceleration", "carbody_acceleration",
                 "wheel_loads"):
        png = figs / f"{name}.png"
        assert png.stat().st_size > 10_000 and f"wrote {png}" in printed


def _writer(path, study="s = 1", n=3):
    t = np.arange(5) * 0.1
    return ResultWriter(path, study_toml=study, engine="cosim", coupling="gauss-seidel", time=t,
                        front_position=t * 10, channels={"a": ("m", "thing a [m]")},
                        n_samples=n)


def test_writer_resumes_and_refuses_another_study(tmp_path):
    path = tmp_path / "r.h5"
    with _writer(path) as w:
        assert w.pending() == [0, 1, 2]
        w.write_sample(1, {"a": np.ones(5)})
    with _writer(path) as w:  # reopened: sample 1 is done
        assert w.pending() == [0, 2]
        w.write_sample(2, {"a": 2 * np.ones(5)})
        w.write_points(np.zeros((3, 4)), np.full(3, 1 / 3))
        w.write_statistics("a", mean=np.zeros(5), std=np.ones(5))
    data = read_result(path)
    assert list(data["done"]) == [False, True, True]
    assert np.isnan(data["channels"]["a"][0]).all()
    np.testing.assert_array_equal(data["channels"]["a"][2], 2.0)
    with h5py.File(path, "r") as f:
        assert f["points"].shape == (3, 4) and f["probabilities"].shape == (3,)
        assert f["channels/a/mean"].shape == (5,)
    with pytest.raises(ResultFileError, match="different study"):
        _writer(path, study="s = 2")
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        with _writer(tmp_path / "other.h5") as w:
            w.write_sample(0, {"a": np.ones(4)})


@pytest.mark.parametrize("command", ["build", "modes", "run", "export-ssp"])
def test_every_subcommand_has_help_with_an_example(command, capsys):
    assert main([command, "--help"]) == 0
    assert "Example" in capsys.readouterr().out
