"""A real dask cluster on 127.0.0.1: ``dask scheduler`` and two ``dask worker`` processes.

The processes are started with the command-line tool that ships with distributed, as a user
would start them on cluster nodes, on free ports, and stopped by their own process ids. The
co-simulation engine runs on the workers (each builds its FMU instances once and keeps them),
and the result file must be bit-identical to the in-process run's: the samples are computed by
the same code on the same inputs, and the driver hands them to the running statistics in index
order whatever worker finished first (``pdem.study.run_samples``). One test kills a worker in
the middle of a study: the scheduler reschedules its tasks on the other, and nothing is lost.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from orchestrator.analysis import running, stochastic
from orchestrator.cli.main import main


distributed = pytest.importorskip("distributed")

#: The CLI that ships with distributed, from the interpreter running the tests.
DASK = str(Path(sys.executable).with_name("dask"))
KEYS = ("samples", "mean", "std", "pdf", "pdf_grid", "extreme/maxima", "extreme/pdf",
        "extreme/exceedance")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """``dask scheduler`` plus ``n`` ``dask worker --no-nanny`` processes (one thread each)."""

    def __init__(self, directory: Path, n_workers: int = 2):
        self.directory = directory
        self.procs: list[subprocess.Popen] = []
        port = _free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        # --idle-timeout: should this test process die, the scheduler stops by itself, and
        # the workers with it (--death-timeout)
        self._start("scheduler", [DASK, "scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--no-dashboard", "--idle-timeout", "600"])
        self.workers = [self._start(f"worker{i}", [
            DASK, "worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
            "--name", f"w{i}", "--local-directory", str(directory / f"w{i}"),
            "--death-timeout", "60"]) for i in range(n_workers)]
        with distributed.Client(self.address, timeout=60) as client:
            client.wait_for_workers(n_workers, timeout=120)

    def _start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.directory / f"{name}.log", "w")
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        log.close()
        self.procs.append(proc)
        return proc

    def stop(self) -> None:
        """Stop every process this cluster started, by its own id (workers first)."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=20)


def args(study_file, fmu_dir, out, n, *where):
    return ["-q", "pdem", "--config", str(study_file), "--points", str(n), "--engine", "cosim",
            "--fmu-dir", str(fmu_dir), "--batch-size", "1", "--out", str(out), *where]


def assert_same_file(a_path, b_path):
    with h5py.File(a_path, "r") as a, h5py.File(b_path, "r") as b:
        assert b["done"][()].all()
        np.testing.assert_array_equal(b["points"][()], a["points"][()])
        for name in stochastic.DEFAULT_CHANNELS:
            for key in KEYS:
                np.testing.assert_array_equal(b[f"channels/{name}/{key}"][()],
                                              a[f"channels/{name}/{key}"][()], err_msg=key)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("cluster"))
    try:
        yield c
    finally:
        c.stop()


def test_cluster_run_is_bit_identical_to_in_process(cluster, study_file, fmu_dir, tmp_path):
    n = 8
    local, remote = tmp_path / "local.h5", tmp_path / "remote.h5"
    assert main(args(study_file, fmu_dir, local, n, "--workers", "1")) == 0
    assert main(args(study_file, fmu_dir, remote, n, "--scheduler", cluster.address)) == 0
    assert_same_file(local, remote)


def test_worker_killed_mid_study_loses_nothing(cluster, study_file, fmu_dir, tmp_path,
                                               monkeypatch):
    """The first worker is killed (SIGKILL, its own pid) when the third sample arrives; the
    scheduler moves its tasks to the other worker and the study completes, equal to the
    in-process run."""
    n = 10
    local, remote = tmp_path / "local.h5", tmp_path / "remote.h5"
    assert main(args(study_file, fmu_dir, local, n, "--workers", "1")) == 0
    victim = cluster.workers[0]
    original = running.RunningStatistics.__call__
    seen: list[int] = []
    lost: list[int] = []
    observer = distributed.Client(cluster.address, timeout=60)
    address = next(a for a, w in observer.scheduler_info()["workers"].items()
                   if w["name"] == "w0")

    def kill_on_third(self, index, outputs):
        seen.append(index)
        if len(seen) == 3:
            lost.append(len(observer.processing()[address]))  # its tasks in flight
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=20)
        return original(self, index, outputs)

    monkeypatch.setattr(running.RunningStatistics, "__call__", kill_on_third)
    t0 = time.perf_counter()
    try:
        assert main(args(study_file, fmu_dir, remote, n, "--scheduler", cluster.address)) == 0
    finally:
        observer.close()
    assert victim.returncode == -signal.SIGKILL and time.perf_counter() - t0 < 300
    assert lost[0] >= 1  # the worker died holding work, which the other one redid
    assert sorted(seen) == list(range(n))
    assert_same_file(local, remote)
