"""The generic study driver (pdem.study) on analytic toy models.

The reference is the random-frequency free vibration of ``docs/pdem.md`` (benchmark 1):
``x = x0 cos(ω t)``, ``ω = ω1 + (ω2 − ω1) u``, ``u ~ U(0, 1)``, with the exact moments

    E[x] = x0 (sin ω2 t − sin ω1 t) / ((ω2 − ω1) t)
    E[x²] = x0²/2 + x0² (sin 2ω2 t − sin 2ω1 t) / (4 (ω2 − ω1) t)

The points are the midpoint rule ``u_q = (q − ½)/n`` with equal probabilities, whose quadrature
error is at most ``(b − a)³ max|f''| / (24 n²)`` on ``[0, 1]``: with ``f = cos((ω1 + Δ u) t)``,
``|f''| ≤ Δ² t²`` — the tolerance below.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pdem.study import (
    DriverConfig,
    SampleFailureError,
    WorkerPool,
    run_samples,
    weighted_moments,
)

W1, W2, X0 = 5 * math.pi / 4, 7 * math.pi / 4, 1.0
TIMES = np.linspace(0.0, 2.0, 201)


def exact_moments(t):
    t = np.asarray(t, dtype=float)
    d = W2 - W1
    with np.errstate(invalid="ignore", divide="ignore"):
        m1 = X0 * (np.sin(W2 * t) - np.sin(W1 * t)) / (d * t)
        m2 = X0**2 / 2 + X0**2 * (np.sin(2 * W2 * t) - np.sin(2 * W1 * t)) / (4 * d * t)
    m1 = np.where(t == 0, X0, m1)
    m2 = np.where(t == 0, X0**2, m2)
    return m1, np.sqrt(np.maximum(m2 - m1**2, 0.0))


def midpoints(n):
    u = (np.arange(1, n + 1) - 0.5) / n
    return np.column_stack([u, np.arange(n) / n]), np.full(n, 1.0 / n)


class Oscillator:
    """``x0 cos(ω t)`` and its rate; point = (u, tag) with the tag unused by the physics."""

    def __init__(self, log: str | None = None, fail_tag: float | None = None,
                 transient_tag: float | None = None, interrupt_after: int | None = None,
                 counter: list | None = None):
        self.log = log
        self.fail_tag = fail_tag
        self.transient_tag = transient_tag
        self.interrupt_after = interrupt_after
        self.counter = counter
        self.closed = False

    def __call__(self, point):
        u, tag = point
        if self.log is not None:
            with open(self.log, "a") as f:
                f.write(f"{float(tag)!r}\n")
        if self.counter is not None:
            self.counter.append(tag)
            if self.interrupt_after is not None and len(self.counter) > self.interrupt_after:
                raise KeyboardInterrupt
        if self.fail_tag is not None and tag == self.fail_tag:
            raise FloatingPointError(f"model diverged at t = 0.5 s for tag {tag}")
        if self.transient_tag is not None and tag == self.transient_tag and self.log:
            calls = Path(self.log).read_text().split().count(repr(float(tag)))
            if calls == 1:
                raise RuntimeError("transient failure")
        w = W1 + (W2 - W1) * u
        return {"x": X0 * np.cos(w * TIMES), "v": -X0 * w * np.sin(w * TIMES)}

    def close(self):
        self.closed = True


class BatchOscillator(Oscillator):
    """The same model with a vectorised ``run_batch``."""

    def run_batch(self, points):
        w = W1 + (W2 - W1) * np.asarray(points)[:, :1]
        if self.counter is not None:
            self.counter.append(len(points))
        return {"x": X0 * np.cos(w * TIMES), "v": -X0 * w * np.sin(w * TIMES)}


class Factory:
    """Picklable factory (sent to worker processes)."""

    def __init__(self, cls=Oscillator, **options):
        self.cls = cls
        self.options = options

    def __call__(self):
        return self.cls(**self.options)


def collect(factory, points, indices, config):
    store = {}
    report = run_samples(factory, points, indices, lambda i, out: store.__setitem__(i, out),
                         config)
    return store, report


def as_array(store, name, n):
    return np.stack([store[i][name] for i in range(n)])


def test_in_process_moments_match_exact():
    n = 64
    pts, prob = midpoints(n)
    store, report = collect(Factory(), pts, range(n), DriverConfig(progress=False))
    assert report.ok and sorted(report.completed) == list(range(n))
    mean, std = weighted_moments(as_array(store, "x", n), prob)
    m_ex, s_ex = exact_moments(TIMES)
    tol = (W2 - W1) ** 2 * TIMES**2 / (24 * n**2) * X0
    assert np.all(np.abs(mean - m_ex) <= tol + 1e-14)
    # std from E[x²] − E[x]²: the x² integrand has |f''| ≤ 2 Δ² t², the mean's error enters twice
    tol_std = (2 * tol * X0 + 2 * X0 * tol) / np.maximum(2 * s_ex, 1e-3)
    assert np.all(np.abs(std - s_ex)[1:] <= tol_std[1:] + 1e-12)


@pytest.mark.parametrize("batch_size", [1, 5])
def test_pool_and_dask_equal_in_process(batch_size):
    """Process pool (2 spawn workers) and a dask LocalCluster give bit-identical samples."""
    distributed = pytest.importorskip("distributed")
    n = 24
    pts, _ = midpoints(n)
    cls = BatchOscillator if batch_size > 1 else Oscillator
    ref, _ = collect(Factory(cls), pts, range(n),
                     DriverConfig(progress=False, batch_size=batch_size))
    pool, rep_pool = collect(Factory(cls), pts, range(n),
                             DriverConfig(workers=2, progress=False, batch_size=batch_size))
    assert rep_pool.executor == "pool" and rep_pool.ok
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        dask, rep_dask = collect(Factory(cls), pts, range(n),
                                 DriverConfig(scheduler=client, progress=False,
                                              batch_size=batch_size))
    assert rep_dask.executor == "dask" and rep_dask.ok
    for store in (pool, dask):
        assert sorted(store) == list(range(n))
        for name in ("x", "v"):
            np.testing.assert_array_equal(as_array(store, name, n), as_array(ref, name, n))


def test_model_built_once_per_worker(tmp_path):
    """Every sample of a worker reuses the model its initializer built."""
    pts, _ = midpoints(12)
    counts = []
    store, report = collect(Factory(counter=counts), pts, range(12),
                            DriverConfig(progress=False))
    assert report.ok and len(counts) == 12  # one model: the factory's counter saw every call

    built = tmp_path / "built.txt"
    store, report = collect(BuildLogFactory(str(built)), pts, range(12),
                            DriverConfig(workers=2, progress=False))
    assert report.ok
    # one model per worker process: no process built twice (a worker that got no sample
    # because the other took all 12 first, as on a loaded machine, built none)
    pids = built.read_text().split()
    assert 1 <= len(pids) <= 2 and len(set(pids)) == len(pids)


class BuildLogFactory:
    def __init__(self, path, tag=""):
        self.path = path
        self.tag = tag

    def __call__(self):
        import os

        with open(self.path, "a") as f:
            f.write(f"{os.getpid()}{self.tag}\n")
        return Oscillator()


def test_one_pool_serves_many_studies_each_worker_builds_each_model_once(tmp_path):
    """Two studies (two factories) on one WorkerPool: the same two processes run both, each
    builds each study's model at most once, and the samples equal the in-process ones."""
    n = 12
    pts, _ = midpoints(n)
    ref, _ = collect(Factory(), pts, range(n), DriverConfig(progress=False))
    built = tmp_path / "built.txt"
    with WorkerPool(2) as pool:
        for tag in ("-a", "-b"):
            store, report = collect(BuildLogFactory(str(built), tag), pts, range(n),
                                    DriverConfig(pool=pool, progress=False))
            assert report.ok and report.executor == "pool"
            for name in ("x", "v"):
                np.testing.assert_array_equal(as_array(store, name, n), as_array(ref, name, n))
    lines = built.read_text().split()
    assert len(lines) == len(set(lines))  # no (process, study) pair built twice
    assert len({line[:-2] for line in lines}) <= 2  # the pool's two processes, not four
    assert {line[-2:] for line in lines} == {"-a", "-b"}


def test_batched_model_uses_run_batch():
    n = 10
    pts, _ = midpoints(n)
    calls = []
    ref, _ = collect(Factory(), pts, range(n), DriverConfig(progress=False))
    store, report = collect(Factory(BatchOscillator, counter=calls), pts, range(n),
                            DriverConfig(progress=False, batch_size=4))
    assert report.ok and calls == [4, 4, 2]  # three run_batch calls, no single-sample calls
    np.testing.assert_allclose(as_array(store, "x", n), as_array(ref, "x", n), rtol=0,
                               atol=1e-15)


@pytest.mark.parametrize("workers", [1, 2])
def test_failure_retried_once_reported_and_others_sunk(tmp_path, workers):
    n = 8
    pts, _ = midpoints(n)
    log = tmp_path / f"calls{workers}.txt"
    bad = pts[3, 1]
    store, report = collect(Factory(log=str(log), fail_tag=bad), pts, range(n),
                            DriverConfig(workers=workers, progress=False))
    assert [f.index for f in report.failures] == [3]
    assert report.failures[0].attempts == 2
    assert "FloatingPointError" in report.failures[0].error and "t = 0.5 s" in \
        report.failures[0].error
    assert sorted(store) == [0, 1, 2, 4, 5, 6, 7]
    calls = [float(c) for c in log.read_text().split()]
    assert calls.count(bad) == 2  # tried, then retried once
    assert all(calls.count(pts[i, 1]) == 1 for i in range(n) if i != 3)
    with pytest.raises(SampleFailureError, match=r"1 sample\(s\) failed: 3"):
        report.raise_for_failures()


def test_failure_inside_a_batch_is_isolated():
    n = 6
    pts, _ = midpoints(n)
    store, report = collect(FailingBatchFactory(pts[2, 1]), pts, range(n),
                            DriverConfig(progress=False, batch_size=3))
    assert [f.index for f in report.failures] == [2]
    assert sorted(store) == [0, 1, 3, 4, 5]


class FailingBatch(BatchOscillator):
    def run_batch(self, points):
        if np.any(np.asarray(points)[:, 1] == self.fail_tag):
            raise ValueError("non-finite value in the batch")
        return super().run_batch(points)


class FailingBatchFactory:
    def __init__(self, tag):
        self.tag = tag

    def __call__(self):
        return FailingBatch(fail_tag=self.tag)


def test_transient_failure_succeeds_on_retry(tmp_path):
    n = 4
    pts, _ = midpoints(n)
    log = tmp_path / "calls.txt"
    store, report = collect(Factory(log=str(log), transient_tag=pts[1, 1]), pts, range(n),
                            DriverConfig(progress=False))
    assert report.ok and sorted(store) == list(range(n))
    assert [float(c) for c in log.read_text().split()].count(pts[1, 1]) == 2


def test_interrupt_then_resume_computes_only_the_rest():
    """A model interrupted (Ctrl-C) at call k: what was sunk stays; the rerun does the rest."""
    n, k = 10, 4
    pts, _ = midpoints(n)
    store: dict = {}
    calls: list = []
    with pytest.raises(KeyboardInterrupt):
        run_samples(Factory(counter=calls, interrupt_after=k), pts, range(n),
                    lambda i, out: store.__setitem__(i, out), DriverConfig(progress=False))
    assert sorted(store) == list(range(k))
    pending = [i for i in range(n) if i not in store]
    calls2: list = []
    report = run_samples(Factory(counter=calls2), pts, pending,
                         lambda i, out: store.__setitem__(i, out),
                         DriverConfig(progress=False), total=n)
    assert report.ok and len(calls2) == n - k
    assert calls2 == [pts[i, 1] for i in pending]
    ref, _ = collect(Factory(), pts, range(n), DriverConfig(progress=False))
    np.testing.assert_array_equal(as_array(store, "x", n), as_array(ref, "x", n))


def test_bad_input_is_named():
    pts, _ = midpoints(3)
    with pytest.raises(IndexError, match="sample indices"):
        run_samples(Factory(), pts, [0, 5], lambda i, o: None, DriverConfig(progress=False))
    with pytest.raises(ValueError, match="workers"):
        DriverConfig(workers=0)
    with pytest.raises(ValueError, match="fork is unsafe"):
        DriverConfig(mp_context="fork")
    with pytest.raises(ValueError, match="sum to one"):
        weighted_moments(np.zeros((2, 3)), [0.5, 0.6])
