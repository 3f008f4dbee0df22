"""The exit-corruption reproducer as a test: each FMU kind's error path, stdout piped, in a loop.

pythonfmu 0.7 and pythonfmu3 0.3 reset their interpreter state from an ELF destructor after the
static destructor of that state ran: a read of freed memory at every exit (valgrind below) and,
in some exits, heap corruption (exit code -6, "corrupted double-linked list"). The FMU's guard
releases the state from an exit handler that runs first (``fmus/fmi_guard.h``). CI runs a few
loops per kind; the full 200-run loop is the slow test (and ``benchmarks/exit_loop.py``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest

from .hostile_host import __file__ as HOST, run_case

CI_RUNS = 8
FULL_RUNS = 200


@pytest.fixture(scope="module")
def kinds(fmu_kinds):
    return list(fmu_kinds.values())


def _aborts(kind, runs, tmp_path):
    codes = []
    for _ in range(runs):
        rc, record, err = run_case(kind, "error_path", tmp_path)
        codes.append(rc)
        assert rc != 0 or record is not None, err[-2000:]
    return [c for c in codes if c != 0]


def test_error_path_exits_cleanly_every_time(kinds, tmp_path):
    """CI_RUNS error-path runs per kind: every child exits with code 0."""
    for kind in kinds:
        assert _aborts(kind, CI_RUNS, tmp_path) == [], kind.name


@pytest.mark.slow
def test_error_path_exits_cleanly_200_times(kinds, tmp_path):
    """The reproducer's full count: 0 aborts in 200 runs per kind."""
    failures = {kind.name: _aborts(kind, FULL_RUNS, tmp_path) for kind in kinds}
    assert all(not codes for codes in failures.values()), failures


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("name", ["Bridge3", "Vehicle2"])
def test_no_read_of_freed_memory_at_exit(kinds, name, tmp_path):
    """Valgrind on the error path: no invalid read or write in pythonfmu's binary at exit (the
    unguarded binary reads its freed interpreter state from finalizePythonInterpreter)."""
    kind = next(k for k in kinds if k.name == name)
    root = tmp_path / "fmu"
    with zipfile.ZipFile(kind.fmu) as z:
        z.extractall(root)
    model_identifier, guid = kind.description()
    done = subprocess.run(["valgrind", "--error-exitcode=0", sys.executable, HOST, str(kind.fmi),
                           str(root), model_identifier, guid, "error_path"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "finalizePythonInterpreter" not in done.stderr, done.stderr[-4000:]
    assert "_pythonfmu.so" not in "\n".join(
        line for line in done.stderr.splitlines() if "Invalid" in line or " at 0x" in line)
