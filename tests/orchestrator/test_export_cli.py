"""``trainbridge export`` (CSV, MAT), ``info``, ``--version`` and ``--help``.

The exported files are read back with readers the exporter does not use (``csv.DictReader``,
``scipy.io.loadmat``) and compared with the HDF5 datasets read directly with h5py.
"""

from __future__ import annotations

import csv
import re
from importlib import metadata

import h5py
import numpy as np
import pytest

from orchestrator.cli.main import build_parser, main

from .conftest import TINY

CHANNELS = "car1.body.az,bridge.span1.mid.z,car1.body.comfort"


@pytest.fixture(scope="module")
def pdem_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    (d / "tiny.toml").write_text(TINY)
    out = d / "p.h5"
    assert main(["-q", "pdem", "--config", str(d / "tiny.toml"), "--points", "8", "--engine",
                 "monolithic", "--workers", "1", "--channels", CHANNELS, "--out",
                 str(out)]) == 0
    return out


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _read_csv(path):
    rows = _rows(path)
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_csv_export_reads_back(pdem_file, tmp_path):
    out = tmp_path / "csv"
    assert main(["-q", "export", str(pdem_file), "--csv", str(out), "--channels",
                 "car1.body.*", "--positions", "10,20"]) == 0
    with h5py.File(pdem_file, "r") as f:
        t = f["time"][()]
        az = f["channels/car1.body.az/samples"][()]
        cols = _read_csv(out / "car1.body.az_samples.csv")
        np.testing.assert_array_equal(cols["time"], t)
        for q in range(az.shape[0]):
            np.testing.assert_array_equal(cols[f"sample_{q}"], az[q])  # lossless
        mom = _read_csv(out / "moments.csv")
        np.testing.assert_array_equal(mom["car1.body.comfort_std"],
                                      f["channels/car1.body.comfort/std"][()])
        assert "bridge.span1.mid.z_mean" not in mom  # not selected
        # the density at the stored instant nearest to each position
        pdf_cols = _read_csv(out / "car1.body.az_pdf.csv")
        g = f["channels/car1.body.az"]
        xs = g["pdf_front_position"][()]
        for x in (10.0, 20.0):
            k = int(np.argmin(np.abs(xs - x)))
            np.testing.assert_array_equal(pdf_cols[f"pdf_front_{xs[k]:.3f}m"], g["pdf"][k])
        np.testing.assert_array_equal(pdf_cols["car1.body.az"], g["pdf_grid"][()])
        table = _rows(out / "extremes.csv")
        rows = [r for r in table if r["channel"] == "car1.body.comfort"]
        ev = f["channels/car1.body.comfort/extreme"]
        assert [float(r["limit"]) for r in rows] == [1.0, 2.0, 4.0]
        np.testing.assert_array_equal([float(r["exceedance"]) for r in rows],
                                      ev["exceedance"][()])
        assert rows[0]["limit_label"] == "EN 12299 N very comfortable"


def test_mat_export_reads_back(pdem_file, tmp_path):
    from scipy.io import loadmat

    target = tmp_path / "p.mat"
    assert main(["-q", "export", str(pdem_file), "--mat", str(target)]) == 0
    m = loadmat(target, squeeze_me=True, struct_as_record=False)
    with h5py.File(pdem_file, "r") as f:
        np.testing.assert_array_equal(m["time"], f["time"][()])
        az = m["channels"].car1_body_az
        assert az.name == "car1.body.az" and az.unit == "m/s^2"
        np.testing.assert_array_equal(az.samples, f["channels/car1.body.az/samples"][()])
        np.testing.assert_array_equal(az.std, f["channels/car1.body.az/std"][()])
        np.testing.assert_array_equal(az.extreme.limits, [1.0, 1.3, 2.0])
        np.testing.assert_array_equal(az.extreme.exceedance,
                                      f["channels/car1.body.az/extreme/exceedance"][()])
        z = m["channels"].bridge_span1_mid_z
        assert z.pdf.shape == (f["channels/bridge.span1.mid.z/pdf_grid"].size,
                               z.pdf_positions.size)


def test_export_and_info_bad_input(pdem_file, tmp_path, capsys):
    assert main(["export", str(tmp_path / "none.h5"), "--csv", str(tmp_path)]) == 2
    assert main(["export", str(pdem_file), "--csv", str(tmp_path), "--channels",
                 "car9.*"]) == 2
    assert "--channels" in capsys.readouterr().err
    assert main(["export", str(pdem_file), "--mat", str(tmp_path / "x.txt")]) == 2
    assert main(["info", str(tmp_path / "none.h5")]) == 2


def test_info(pdem_file, capsys):
    assert main(["info", str(pdem_file)]) == 0
    text = capsys.readouterr().out
    assert "method pdem (gp), engine monolithic" in text
    assert "250.0 km/h, 1 cars, 1 x 32.0 m spans, irregularity vertical" in text
    assert "samples 8 of 8 done" in text
    with h5py.File(pdem_file, "r") as f:
        n = f["time"].size
    assert re.search(rf"car1\.body\.comfort\s+\[1\]\s+mean {n}, samples 8x{n}, std {n}", text)
    assert "3 channels" in text and "statistics" in text


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"trainbridge {metadata.version('trainbridge')}"


def test_help_states_each_default_once():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        for action in p._actions:
            text = p.formatter_class(name)._get_help_string(action) % vars(action) \
                if action.help else ""
            assert text.lower().count("default") <= 1, (name, action.dest, text)
