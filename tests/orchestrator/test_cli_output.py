"""What the command line tells a user besides its results: the engines behind a comparison,
progress only on a terminal, no log line repeating a printed one, and the refusal of a point
count that would lose the random-function representation's exact moments.

References: the engines are the files' ``engine`` attributes read with h5py; the gap quoted is
the one measured between PDEM studies on the two engines (docs/validation.md); the point count
2 N + 1 is the representation's own (``exact_points``, docs/pdem.md).
"""

from __future__ import annotations

import logging
import shutil

import h5py
import pytest

from orchestrator.cli.main import main

from .conftest import TINY

RF = TINY.replace('representation = "shf"\n', 'representation = "random-function"\n'
                  "wavenumbers = 4\n")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_output")
    (d / "tiny.toml").write_text(TINY)
    (d / "rf.toml").write_text(RF)
    common = ["--config", str(d / "tiny.toml"), "--engine", "monolithic", "--workers", "1"]
    assert main(["-q", "pdem", *common, "--points", "8", "--out", str(d / "pdem.h5")]) == 0
    assert main(["-q", "mcs", *common, "--samples", "8", "--out", str(d / "mcs.h5")]) == 0
    return d


def test_compare_names_the_engines_and_their_gap(files, tmp_path, capsys):
    assert main(["compare", str(files / "pdem.h5"), str(files / "mcs.h5")]) == 0
    out = capsys.readouterr().out
    assert "(monolithic engine) against" in out and "note:" not in out
    # the same file as if it had run on the co-simulation
    cosim = tmp_path / "pdem_cosim.h5"
    shutil.copy2(files / "pdem.h5", cosim)
    with h5py.File(cosim, "r+") as f:
        f.attrs["engine"] = "cosim"
    assert main(["compare", str(cosim), str(files / "mcs.h5"), "--json",
                 str(tmp_path / "c.json")]) == 0
    out = capsys.readouterr().out
    note = next(line for line in out.splitlines() if line.startswith("note:"))
    assert "cosim engine" in note and "monolithic engine" in note
    # the gap measured between PDEM studies on the two engines (docs/validation.md)
    assert "0.13%" in note and "0.01%" in note


def test_no_progress_bar_and_no_echo_off_a_terminal(files, tmp_path, capsys, caplog):
    """Under pytest stderr is not a terminal: tqdm (disable=None) draws nothing, and the
    library logs nothing at INFO that the command prints itself."""
    caplog.set_level(logging.INFO)
    out = tmp_path / "p.h5"
    assert main(["pdem", "--config", str(files / "tiny.toml"), "--points", "8", "--engine",
                 "monolithic", "--workers", "1", "--channels", "car1.body.az,car1.body.comfort",
                 "--out", str(out), "--figures",
                 str(tmp_path / "figs")]) == 0
    assert main(["export", str(out), "--csv", str(tmp_path / "csv")]) == 0
    assert main(["export", str(out), "--mat", str(tmp_path / "p.mat")]) == 0
    captured = capsys.readouterr()
    assert "sample/s" not in captured.err and "%|" not in captured.err
    assert "wrote" in captured.out
    echoed = [r.getMessage() for r in caplog.records
              if r.levelno >= logging.INFO and r.getMessage().startswith("wrote")]
    assert echoed == []


def test_too_few_random_function_points_are_refused(files, tmp_path, capsys):
    """N = 4 wavenumbers: 2 N + 1 = 9 points reproduce the moments, 8 do not (exit 2, the
    reason named, nothing written); 9 and more run."""
    common = ["-q", "pdem", "--config", str(files / "rf.toml"), "--engine", "monolithic",
              "--workers", "1"]
    assert main([*common, "--points", "8", "--out", str(tmp_path / "a.h5")]) == 2
    err = capsys.readouterr().err
    assert "--points must be at least 2 N + 1 = 9" in err and "got 8" in err
    assert "track.wavenumbers" in err and "--point-set" in err
    assert not (tmp_path / "a.h5").exists()
    assert main([*common, "--points", "9", "--out", str(tmp_path / "b.h5")]) == 0
    assert main([*common, "--points", "12", "--out", str(tmp_path / "c.h5")]) == 0
    with h5py.File(tmp_path / "c.h5", "r") as f:
        assert f["points"].shape[0] == 12 and f.attrs["point_set"] == "theta"


def test_every_help_text_prints(capsys):
    """``trainbridge --help`` and every subcommand's ``--help`` exit 0 with their text: argparse
    expands ``%`` in help strings, so a bare ``95 %`` once made the top-level help crash."""
    import argparse

    from orchestrator.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for argv in (["--help"], *([name, "--help"] for name in sub.choices)):
        assert main(argv) == 0, argv
        assert "usage: trainbridge" in capsys.readouterr().out, argv
