"""The Gaussian closure of the maximum in a study, and ``compare``'s quantiles of the maximum.

Reference the code does not compute itself: a Gaussian Monte Carlo of the same (random-function)
representation run through the engine, ``trainbridge mcs`` with 3000 samples, whose quantiles
carry their own percentile-bootstrap interval (``pdem.extremes.bootstrap_quantiles``, tested
against the asymptotic width in ``tests/pdem/test_extremes.py``).
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from orchestrator.cli.main import main


CHANNELS = "bridge.span1.mid.az,bridge.span1.mid.z,car1.body.az"


@pytest.fixture
def rf_files(gaussian_reference_files):
    """The shared files of ``conftest.gaussian_reference_files``."""
    return gaussian_reference_files


def test_closure_quantiles_agree_with_the_gaussian_mcs(rf_files, capsys):
    d = rf_files
    with h5py.File(d / "pdem.h5", "r") as f:
        n = f["probabilities"].size
        g = f["channels/car1.body.az"]
        assert g["extreme"].attrs["estimator"] == "gaussian-closure"
        assert g["extreme/closure_maxima"].shape == (20000,)
        assert g["extreme/maxima"].shape == (n,)
    capsys.readouterr()
    assert main(["compare", str(d / "pdem.h5"), str(d / "mcs.h5"), "--json",
                 str(d / "cmp.json")]) == 0
    out = capsys.readouterr().out
    assert "maximum over the passage" in out and "gaussian-closure" in out
    summary = json.loads((d / "cmp.json").read_text())
    for name in CHANNELS.split(","):
        row = summary["maxima"][name]
        assert row["estimators"] == ["gaussian-closure", "samples"]
        assert all(row["within"]), (name, row)


def test_without_the_closure_the_points_own_maxima_are_measurably_off(rf_files):
    """The 73 Θ points' own maxima: the one-parameter family misses the Gaussian maximum's
    quantiles by more than the MCS's interval somewhere, so the check above can fail."""
    from orchestrator.analysis.compare import compare_results

    summary = compare_results(rf_files / "pdem_samples.h5", rf_files / "mcs.h5")
    rows = {name: summary["maxima"][name] for name in CHANNELS.split(",")}
    assert all(r["estimators"] == ["samples", "samples"] for r in rows.values())
    worst = max(max(abs(d) / t for d, t in zip(r["deviation"], r["tolerance"]))
                for r in rows.values())
    assert worst > 1.0, rows


def test_closure_refused_for_mcs_and_bad_paths(rf_files, capsys):
    from orchestrator.analysis.stochastic import StochasticSettings, run_mcs
    from orchestrator.config.study import load_study
    from orchestrator.errors import StudyError

    with pytest.raises(StudyError, match="MCS"):
        run_mcs(load_study(rf_files / "rf.toml"), out=rf_files / "bad.h5", n_samples=4,
                settings=StochasticSettings(extreme="gaussian"), progress=False)
    assert not (rf_files / "bad.h5").exists()
    assert main(["-q", "pdem", "--config", str(rf_files / "rf.toml"), "--closure-paths", "5",
                 "--out", str(rf_files / "bad.h5")]) == 2
    assert "--closure-paths" in capsys.readouterr().err
