"""``trainbridge sweep``: speeds, critical speeds, the summary against direct runs, resume."""

import json
import math

import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.config.study import load_study
from orchestrator.errors import StudyError
from orchestrator.analysis.sweep import critical_speeds, parse_speeds, run_sweep

SMALL = {"train.cars": ["tractor"], "run.tail": 0.2, "track.representation": "shf"}


def test_parse_speeds():
    assert parse_speeds("60:420:30") == [60.0 + 30 * k for k in range(13)]  # the paper's 13
    assert parse_speeds("180, 300") == [180.0, 300.0]
    for bad in ("60:420", "420:60:30", "0,100", "fast"):
        with pytest.raises(StudyError, match="^speeds "):  # the parameter; the CLI says --speeds
            parse_speeds(bad)


def test_critical_speeds_from_table1():
    # f1 = (π/2L²)√(EI/m) (Table 1) and d = L_c = 24.775 m: resonance f1·d/i, cancellation
    # 2 f1 L/(2i−1) (Yang, Yau & Wu 2004, ch. 2)
    f1 = math.pi / (2 * 32.0**2) * math.sqrt(377.4e9 / 22197.2)
    crit = critical_speeds(load_study(), 60.0, 440.0)
    assert crit["f1_hz"] == pytest.approx(f1, rel=1e-4)
    assert crit["resonance_kmh"][2] == pytest.approx(3.6 * f1 * 24.775 / 2, rel=1e-4)  # ≈ 282
    assert crit["resonance_kmh"][3] == pytest.approx(3.6 * f1 * 24.775 / 3, rel=1e-4)  # ≈ 188
    assert crit["cancellation_kmh"][3] == pytest.approx(3.6 * 2 * f1 * 32 / 5, rel=1e-4)  # ≈ 291
    assert 1 not in crit["resonance_kmh"]  # 564 km/h is outside [60, 440]


def test_sweep_summary_equals_direct_runs_and_resumes(tmp_path):
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.monolithic import MonolithicEngine
    from pdem.points import gp_points

    study = load_study(None, SMALL)
    kw = dict(out_dir=tmp_path / "runs", speeds_kmh=[180.0, 300.0], cases=["vertical"],
              n_points=5, engine="monolithic", workers=1, progress=False,
              json_path=tmp_path / "sweep.json", figures=tmp_path / "figs")
    outcome = run_sweep(study, **kw)
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["speeds_kmh"] == [180.0, 300.0]
    # the deck acceleration at 300 km/h, recomputed from the GP points without the sweep
    st = study.with_overrides({"train.speed_kmh": 300.0, "track.irregularity": "vertical"})
    model = irregularity_model(st)
    points, probs = gp_points(5, model.n_dim)
    runs = MonolithicEngine(st).run_batch([model.sample(p) for p in points],
                                          channels=["bridge.span1.mid.az"])
    maxima = np.abs(runs["bridge.span1.mid.az"]).max(axis=1)
    mean = probs @ maxima
    std = math.sqrt(probs @ (maxima - mean) ** 2)
    got = data["cases"]["vertical"]["bridge.span1.mid.az"]
    assert got["mean_of_max"][1] == pytest.approx(mean, rel=1e-9)
    assert got["std_of_max"][1] == pytest.approx(std, rel=1e-6)
    assert {p.name for p in outcome.figures} >= {"fig7_car_body_acceleration.png",
                                                 "fig8_car_body_density_midspan.png",
                                                 "sweep_Q_over_P_exceedance.png",
                                                 "sweep_comfort_exceedance.png"}
    # the index summary: the worst wheelset's extreme value, recomputed from the stored maxima
    import h5py

    from pdem.gpdee import extreme_value
    from orchestrator.analysis.sweep import SWEEP_INDICES

    with h5py.File(outcome.files["vertical@300"], "r") as f:
        p = f["probabilities"][()]
        worst = np.max([f[f"channels/{c}/extreme/maxima"][()]
                        for c in SWEEP_INDICES["unloading"]], axis=0)
    row = data["indices"]["vertical"]["unloading"]
    assert row["limits"] == [0.6]
    assert row["exceedance"][1] == [pytest.approx(extreme_value(worst, p, n_grid=201)
                                                  .exceedance(0.6), abs=1e-12)]
    assert set(data["indices"]["vertical"]) == set(SWEEP_INDICES)
    # resume: the study files are complete, nothing is recomputed, the summary is the same
    assert outcome.computed == 10
    again = run_sweep(study, **kw)
    assert again.computed == 0
    assert again.results["cases"] == outcome.results["cases"]


def test_cli_rejects_bad_case_and_speeds(tmp_path, capsys):
    assert main(["sweep", "--cases", "vertical,bumpy", "--out-dir", str(tmp_path)]) == 2
    assert "bumpy" in capsys.readouterr().err
    assert main(["sweep", "--speeds", "400:100:10", "--out-dir", str(tmp_path)]) == 2
    assert "--speeds" in capsys.readouterr().err


class InProcessPool:
    """Stands in for :class:`pdem.study.WorkerPool` (same interface, runs each task here) and
    counts how many pools a command starts and what runs on them."""

    started: list = []

    def __init__(self, workers, mp_context="spawn", preload=()):
        self.workers = workers
        self.tasks = []
        self.closed = False
        InProcessPool.started.append(self)

    def submit(self, fn, *args):
        import concurrent.futures as cf

        self.tasks.append(fn.__name__)
        fut = cf.Future()
        fut.set_result(fn(*args))
        return fut

    def close(self, cancel=False):
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def test_sweep_starts_one_pool_for_all_its_studies(tmp_path, monkeypatch):
    """Two studies with --workers 2: one pool, started once and closed once, runs the samples
    and the GPDEE of both; the summary equals the in-process sweep's."""
    import pdem.study

    monkeypatch.setattr(pdem.study, "WorkerPool", InProcessPool)
    InProcessPool.started = []
    study = load_study(None, SMALL)
    kw = dict(speeds_kmh=[180.0, 300.0], cases=["vertical"], n_points=5, engine="monolithic",
              progress=False)
    pooled = run_sweep(study, out_dir=tmp_path / "pooled", workers=2, **kw)
    [pool] = InProcessPool.started
    assert pool.closed and pool.workers == 2
    assert pool.tasks.count("_pool_task") >= 2  # both studies' samples ran on it
    serial = run_sweep(study, out_dir=tmp_path / "serial", workers=1, **kw)
    assert len(InProcessPool.started) == 1
    # batches of 3 + 2 samples instead of one of 5: equal up to the rounding of the batch
    for name, got in pooled.results["cases"]["vertical"].items():
        ref = serial.results["cases"]["vertical"][name]
        assert got["mean_of_max"] == pytest.approx(ref["mean_of_max"], rel=1e-9)
        assert got["std_of_max"] == pytest.approx(ref["std_of_max"], rel=1e-6)
