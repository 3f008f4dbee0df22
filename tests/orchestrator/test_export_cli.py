"""``trainbridge export`` (CSV, MAT), ``info``, ``--version``, ``info --versions`` and ``--help``.

The exported files are read back with readers the exporter does not use (``csv.DictReader``,
``scipy.io.loadmat``) and compared with the HDF5 datasets read directly with h5py; the units in
the CSV headers and MAT structs against the channels' ``unit`` attributes, read with h5py.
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
    """Columns by name, the unit of the header dropped (``"time [s]"`` → ``"time"``)."""
    rows = _rows(path)
    return {k.rsplit(" [", 1)[0]: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_csv_export_reads_back(pdem_file, tmp_path):
    out = tmp_path / "csv"
    assert main(["-q", "export", str(pdem_file), "--csv", str(out), "--channels",
                 "car1.body.*", "--positions", "10,20", "--samples"]) == 0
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
        assert [float(r["limit [unit]"]) for r in rows] == [1.0, 2.0, 4.0]
        np.testing.assert_array_equal([float(r["exceedance [1]"]) for r in rows],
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
        assert not hasattr(az, "samples")  # a study's histories only with --samples
        np.testing.assert_array_equal(az.std, f["channels/car1.body.az/std"][()])
        np.testing.assert_array_equal(az.extreme.limits, [1.0, 1.3, 2.0])
        np.testing.assert_array_equal(az.extreme.exceedance,
                                      f["channels/car1.body.az/extreme/exceedance"][()])
        z = m["channels"].bridge_span1_mid_z
        assert z.pdf.shape == (f["channels/bridge.span1.mid.z/pdf_grid"].size,
                               z.pdf_positions.size)


def test_mat_export_carries_units_and_samples_on_request(pdem_file, tmp_path):
    from scipy.io import loadmat

    target = tmp_path / "s.mat"
    assert main(["-q", "export", str(pdem_file), "--mat", str(target), "--samples"]) == 0
    m = loadmat(target, squeeze_me=True, struct_as_record=False)
    assert (m["units"].time, m["units"].front_position) == ("s", "m")
    with h5py.File(pdem_file, "r") as f:
        for name in f["channels"]:
            unit = f[f"channels/{name}"].attrs["unit"]
            ch = getattr(m["channels"], name.replace(".", "_"))
            np.testing.assert_array_equal(ch.samples, f[f"channels/{name}/samples"][()])
            inverse = "1" if unit == "1" else f"1/({unit})" if "/" in unit else f"1/{unit}"
            assert (ch.units.samples, ch.units.mean, ch.units.std) == (unit,) * 3
            assert (ch.extreme.units.grid, ch.extreme.units.limits) == (unit, unit)
            assert (ch.extreme.units.pdf, ch.extreme.units.cdf) == (inverse, "1")
            if hasattr(ch, "pdf"):
                assert (ch.units.pdf_grid, ch.units.pdf, ch.units.pdf_positions) == \
                    (unit, inverse, "m")


def _header_units(path):
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    units = {}
    for cell in header:
        found = re.fullmatch(r"(.+) \[([^\]]+)\]", cell)
        units[found.group(1) if found else cell] = found.group(2) if found else None
    return units


def test_every_csv_column_names_its_unit(pdem_file, tmp_path, capsys):
    """The unit in each numeric header is the channel's ``unit`` attribute (SI), a density's
    its inverse; the axes are in s and m. Without --samples a study's histories are not
    written and their size is said."""
    out = tmp_path / "csv"
    assert main(["export", str(pdem_file), "--csv", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "add --samples" in printed and "MB as CSV" in printed
    assert not list(out.glob("*_samples.csv"))
    assert main(["-q", "export", str(pdem_file), "--csv", str(out), "--samples"]) == 0
    with h5py.File(pdem_file, "r") as f:
        unit = {n: f[f"channels/{n}"].attrs["unit"] for n in f["channels"]}
    inverse = {n: "1" if u == "1" else f"1/({u})" if "/" in u else f"1/{u}"
               for n, u in unit.items()}
    files = sorted(out.glob("*.csv"))
    # moments, extremes, 3 x (samples, extreme) and the densities of the two non-indices
    assert len(files) == 2 + 3 * 2 + 2
    for path in files:
        units = _header_units(path)
        stem = path.stem
        if stem == "extremes":
            assert units == {"channel": None, "unit": None, "limit_label": None,
                             "limit": "unit", "exceedance": "1", "exceedance_samples": "1",
                             "extreme_mean": "unit", "extreme_std": "unit"}
            continue
        if stem == "moments" or stem.endswith("_samples"):
            assert (units.pop("time"), units.pop("front_position")) == ("s", "m")
        if stem == "moments":
            expected = {f"{n}_{k}": unit[n] for n in unit for k in ("mean", "std")}
        elif stem.endswith("_samples"):
            n = stem.removesuffix("_samples")
            expected = {f"sample_{q}": unit[n] for q in range(8)}
        elif stem.endswith("_pdf"):
            n = stem.removesuffix("_pdf")
            expected = {n: unit[n], **{k: inverse[n] for k in units if k != n}}
            assert len(units) == 5  # the grid and the four default positions
        else:
            n = stem.removesuffix("_extreme")
            expected = {"grid": unit[n], "pdf": inverse[n], "cdf": "1"}
        assert units == expected, path.name


def test_a_single_run_exports_its_history_with_units(tmp_path):
    run = tmp_path / "run.h5"
    assert main(["-q", "run", "--engine", "monolithic", "--config", str(tmp_path / "t.toml"),
                 "--out", str(run)]) == 2  # no such study file: a bad input, before the run
    (tmp_path / "t.toml").write_text(TINY)
    assert main(["-q", "run", "--engine", "monolithic", "--config", str(tmp_path / "t.toml"),
                 "--out", str(run)]) == 0
    out = tmp_path / "csv"
    assert main(["-q", "export", str(run), "--csv", str(out), "--channels", "car1.body.az"]) == 0
    units = _header_units(out / "car1.body.az_samples.csv")
    assert units == {"time": "s", "front_position": "m", "sample_0": "m/s^2"}


def test_info_versions_flags_drift(capsys):
    from orchestrator.cli import versions

    assert main(["info", "--versions"]) == 0
    text = capsys.readouterr().out
    assert "numpy" in text and "known good" in text
    good = versions.known_good()
    assert good["numpy"] and good["h5py"]  # the shipped file pins the direct requirements
    # a known-good list one numpy release away from the installed one: flagged as drift
    installed = metadata.version("numpy")
    report = versions.version_report(f"numpy==0.0.1\nh5py=={metadata.version('h5py')}\n")
    rows = {r["name"]: r for r in report["packages"]}
    assert rows["numpy"] == {"name": "numpy", "installed": installed, "known_good": "0.0.1",
                             "status": "differs"}
    assert rows["h5py"]["status"] == "ok"
    assert rows["scipy"]["status"] == "not in the known-good list"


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
