"""Process lifecycle of the generic driver: dead workers, dead parents, temporary files, Ctrl-C.

Orphans and leaks, the spurious "sample failed" on Ctrl-C, and the fault injection "kill one
worker: the run finishes or reports the lost samples by id".
The models are toy ones (no FMU), so every failure here is the driver's.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

from pdem.study import DriverConfig, run_samples

TIMES = np.linspace(0.0, 1.0, 11)


class SelfKilling:
    """Sample ``once`` SIGKILLs its worker process the first time it runs, sample ``always``
    every time. Like an FMU archive left unclosed, the model also extracts something into a
    temporary folder that it never removes."""

    def __init__(self, once: int, always: int, marker: str):
        self.once, self.always, self.marker = once, always, marker
        folder = tempfile.mkdtemp(prefix="tb_leaky_")
        Path(folder, "payload.bin").write_bytes(b"x" * 1000)

    def __call__(self, point):
        index = int(point[0])
        if index == self.always or (index == self.once and not os.path.exists(self.marker)):
            Path(self.marker).write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return {"x": index + TIMES}


class Factory:
    def __init__(self, cls, **options):
        self.cls, self.options = cls, options

    def __call__(self):
        return self.cls(**self.options)


def _points(n):
    return np.column_stack([np.arange(n, dtype=float), np.zeros(n)])


def test_killed_workers_are_replaced_lost_samples_named_temp_folders_removed(tmp_path,
                                                                             monkeypatch):
    """Before: RuntimeError "a worker process died" stopped the run with samples missing, and
    each worker left its extraction folder (``tb_*``, 1.7 MB) in the temporary folder."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    marker = tmp_path / "killed"
    store = {}
    report = run_samples(Factory(SelfKilling, once=3, always=5, marker=str(marker)),
                         _points(8), range(8), lambda i, out: store.__setitem__(i, out),
                         DriverConfig(workers=2, progress=False))
    assert marker.exists()
    assert [f.index for f in report.failures] == [5]
    assert "worker process died" in report.failures[0].error
    assert sorted(store) == [0, 1, 2, 3, 4, 6, 7]  # sample 3 was lost once, then recomputed
    for i in store:  # every sample is its own index + t: nothing mixed up by the restarts
        np.testing.assert_array_equal(store[i]["x"], i + TIMES)
    assert list(tmp.iterdir()) == []


MASTER = textwrap.dedent("""
    import os, sys, time
    import numpy as np
    sys.path.insert(0, {root!r})
    from pdem.study import DriverConfig, run_samples
    from tests.pdem.test_study_lifecycle import Sleeper
    run_samples(Sleeper({pids!r}), np.zeros((50, 2)), range(50), lambda i, out: None,
                DriverConfig(workers=2, progress=False))
""")


class Sleeper:
    """A model that records its worker's pid and then takes its time."""

    def __init__(self, pids: str):
        self.pids = pids

    def __call__(self):
        with open(self.pids, "a") as f:
            f.write(f"{os.getpid()}\n")
        return lambda point: time.sleep(0.5) or {"x": TIMES}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for this purpose (its parent, killed, cannot reap it)
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_workers_leave_within_seconds_of_the_parent_s_death(tmp_path):
    """Before: after SIGKILL of the master the workers lived on for at least 390 s."""
    pids = tmp_path / "pids"
    root = str(Path(__file__).resolve().parents[2])
    master = subprocess.Popen([sys.executable, "-c", MASTER.format(root=root, pids=str(pids))],
                              cwd=root)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if pids.exists() and len(pids.read_text().split()) == 2:
                break
            time.sleep(0.1)
        workers = [int(p) for p in pids.read_text().split()]
        assert len(workers) == 2
        master.send_signal(signal.SIGKILL)
        master.wait(10)
        killed = time.monotonic()
        while any(_alive(p) for p in workers) and time.monotonic() - killed < 5:
            time.sleep(0.1)
        left = [p for p in workers if _alive(p)]
        assert not left, f"workers {left} outlived their parent by 5 s"
    finally:
        master.kill()
        for p in [int(p) for p in pids.read_text().split()] if pids.exists() else []:
            if _alive(p):
                os.kill(p, signal.SIGKILL)


class FmuLike:
    """Ctrl-C arrives while the model runs; like pythonfmu, the model turns the interrupt into an
    error status ("fmi2SetReal returned Fatal") instead of letting it through."""

    def __init__(self, at: int):
        self.at = at

    def __call__(self, point):
        if int(point[0]) == self.at:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(1.0)
            except KeyboardInterrupt:
                raise RuntimeError("fmi2SetReal returned Fatal") from None
        return {"x": TIMES}


def test_ctrl_c_inside_a_model_is_an_interrupt_not_a_failed_sample(caplog):
    """Before: "sample 3 failed ... fmi2SetReal returned Fatal" was logged and retried."""
    store = {}
    caplog.set_level(logging.WARNING)
    try:
        run_samples(Factory(FmuLike, at=3), _points(8), range(8),
                    lambda i, out: store.__setitem__(i, out), DriverConfig(progress=False))
    except KeyboardInterrupt:
        pass
    else:
        raise AssertionError("the interrupt was swallowed")
    assert sorted(store) == [0, 1, 2]
    assert not [r for r in caplog.records if "failed" in r.getMessage()]
