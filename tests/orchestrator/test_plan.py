"""The stochastic plan: one run from a point to the GPDEE builds each object once.

The counts are the references: one study validation (the plan's, with the stochastic channels
and the engine set), one irregularity model (and its random-function wrapper), one engine, one
statistics pass per channel, one GPDEE per density channel; the histories the GPDEE needs are
taken from memory (none read back from the file), and no index history is read at all (the
indices get no density by default). A resumed run reads back what it did not compute.
"""

from __future__ import annotations

from collections import Counter

import h5py
import numpy as np
import pytest

import orchestrator.config.study as study_module
import track.irregularity
import track.random_function
from orchestrator.analysis import plan as plan_module
from orchestrator.analysis import statistics
from orchestrator.analysis.plan import StochasticSettings, batch_size, plan_mcs, plan_pdem
from orchestrator.analysis.stochastic import run_pdem
from orchestrator.config.study import load_study
from orchestrator.engines.monolithic import MonolithicEngine
from orchestrator.io.results import ResultWriter

from .conftest import TINY

# 10 wavenumbers on one field: the 21 points of the run below are its 2 N + 1 exact points
RF = TINY.replace('representation = "shf"', 'representation = "random-function"\nwavenumbers = 10')


def _counting(monkeypatch, counts, owner, name, key):
    original = getattr(owner, name)

    def wrapped(*args, **kwargs):
        counts[key] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, wrapped)


@pytest.fixture
def counts(monkeypatch):
    c = Counter()
    _counting(monkeypatch, c, study_module, "study_from_dict", "study")
    _counting(monkeypatch, c, track.irregularity.IrregularityModel, "__init__", "irregularity")
    _counting(monkeypatch, c, track.random_function.RandomFunctionModel, "__init__",
              "random_function")
    _counting(monkeypatch, c, MonolithicEngine, "__init__", "engine")
    _counting(monkeypatch, c, statistics, "channel_statistics", "statistics")
    _counting(monkeypatch, c, statistics, "solve", "gpdee")
    original_read = ResultWriter.read

    def read(self, path):
        if path.endswith("/samples"):
            c["samples_read"] += 1
        return original_read(self, path)

    monkeypatch.setattr(ResultWriter, "read", read)
    return c


def test_one_pdem_run_builds_each_object_once(tmp_path, counts):
    cfg = tmp_path / "rf.toml"
    cfg.write_text(RF)
    study = load_study(cfg)
    counts.clear()  # the study the user loaded is not the run's
    settings = StochasticSettings()
    outcome = run_pdem(study, out=tmp_path / "p.h5", n_points=21, engine="monolithic",
                       settings=settings, progress=False)
    with h5py.File(outcome.path, "r") as f:
        channels = list(f["channels"])
        with_density = [n for n in channels if "pdf" in f[f"channels/{n}"]]
    assert outcome.computed == 21
    n_indices = sum(1 for n in channels if n.split(".")[-1] in (
        "Q_over_P", "unloading", "lateral_force", "sperling_z", "sperling_y", "comfort"))
    assert n_indices == 15 and len(with_density) == len(channels) - n_indices == 4
    assert counts == Counter(study=1, irregularity=1, random_function=1, engine=1,
                             statistics=len(channels), gpdee=len(with_density))


def test_a_resumed_run_reads_back_only_what_it_needs(tmp_path, counts, monkeypatch):
    """After an interruption the histories of the earlier session are on disk only: the
    GPDEE's channels are read back, the indices' still not."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    study = load_study(cfg)
    out = tmp_path / "p.h5"
    reference = tmp_path / "ref.h5"
    run_pdem(study, out=reference, n_points=12, engine="monolithic", progress=False,
             settings=StochasticSettings(batch_size=4))
    original = statistics.write_statistics

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("orchestrator.analysis.running.write_statistics", stop)
    with pytest.raises(KeyboardInterrupt):
        run_pdem(study, out=out, n_points=12, engine="monolithic", progress=False,
                 settings=StochasticSettings(batch_size=4))
    monkeypatch.setattr("orchestrator.analysis.running.write_statistics", original)
    counts.clear()
    outcome = run_pdem(study, out=out, n_points=12, engine="monolithic", progress=False,
                       settings=StochasticSettings(batch_size=4))
    assert outcome.computed == 0 and counts["engine"] == 0  # nothing left to run
    assert counts["samples_read"] == 4  # the four default channels with a density
    with h5py.File(reference, "r") as a, h5py.File(out, "r") as b:
        for name in a["channels"]:
            for key in ("mean", "std", "pdf", "extreme/pdf"):
                if key in a[f"channels/{name}"]:
                    np.testing.assert_array_equal(a[f"channels/{name}/{key}"][()],
                                                  b[f"channels/{name}/{key}"][()])


def test_one_batch_rule_for_the_budget_and_the_run():
    """``min(MAX_BATCH, ceil(n / workers))`` for a batching engine, 1 otherwise, the request
    if given (the rule the budget and the run now share)."""
    assert batch_size(None, True, 301, 2) == 50
    assert batch_size(None, True, 21, 2) == 11
    assert batch_size(None, True, 0, 2) == 1
    assert batch_size(None, False, 301, 2) == 1
    assert batch_size(7, False, 301, 2) == 7


def test_the_plan_holds_the_roles_of_the_channels(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    study = load_study(cfg)
    settings = StochasticSettings(channels=("car1.body.az", "car1.wheelset1.Q_over_P"),
                                  densities=("car1.*",))
    plan = plan_pdem(study, out=tmp_path / "p.h5", n_points=4, engine="monolithic",
                     settings=settings)
    assert plan.channels == ("car1.body.az", "car1.wheelset1.Q_over_P")
    assert plan.index_channels == ("car1.wheelset1.Q_over_P",)
    assert plan.densities == frozenset(plan.channels)  # named: the index gets a density too
    assert plan.in_memory == plan.channels
    assert plan.study.engine.name == "monolithic"
    mcs = plan_mcs(study, out=tmp_path / "m.h5", n_samples=4, engine="monolithic",
                   settings=settings)
    assert mcs.densities == frozenset() and mcs.in_memory == ()
    with pytest.raises(AttributeError):
        plan.method = "mcs"  # frozen
    assert plan_module.DEFAULT_POINTS == 300
