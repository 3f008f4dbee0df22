"""The layers between the top-level packages and inside ``orchestrator``, checked with
import-linter (``.importlinter``).

``pdem`` and ``fmus`` never import ``orchestrator``; ``pdem`` imports neither ``fmus`` nor
``track``; ``track`` never imports ``orchestrator``; inside
``orchestrator`` the subpackages form layers (``cli`` → ``analysis`` → ``config`` | ``report`` →
``engines`` → ``fmi`` → ``coupling`` → ``io`` → ``errors``). The first test runs ``lint-imports`` on
the source tree, as CI does; the second plants a violation in a copy of the tree and checks that
the contracts catch it, so the first cannot pass because the contracts check nothing.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("importlinter")

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fmus", "orchestrator", "pdem", "track")


def _lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    """Run ``lint-imports`` with the contracts of ``cwd/.importlinter`` on the packages in ``cwd``."""
    exe = Path(sys.executable).with_name("lint-imports")
    command = str(exe) if exe.exists() else shutil.which("lint-imports")
    assert command, "import-linter is installed but its lint-imports command is not on the path"
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    return subprocess.run([command, "--no-cache", "--no-logo", ".importlinter"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_source_tree_keeps_the_layers():
    run = _lint_imports(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "5 kept, 0 broken" in run.stdout


@pytest.mark.parametrize("module, line, broken", [
    ("pdem/gpdee.py", "from fmus.newmark import Newmark", "pdem never imports fmus"),
    ("fmus/newmark.py", "import orchestrator.errors", "pdem and fmus never import orchestrator"),
    ("pdem/study.py", "from track.psd import psd_for", "pdem never imports track"),
    ("track/psd.py", "from orchestrator.errors import StudyError",
     "track never imports orchestrator"),
    # the three upward arrows the reshaping removed, planted back
    ("orchestrator/fmi/ssp.py", "from orchestrator.engines.registry import ENGINES",
     "orchestrator's internal layers"),
    ("orchestrator/coupling/layout.py", "from orchestrator.config.study import load_study",
     "orchestrator's internal layers"),
    ("orchestrator/io/results.py", "from orchestrator.report.figures import plot_stochastic",
     "orchestrator's internal layers"),
])
def test_a_planted_import_inside_a_function_breaks_a_contract(tmp_path, module, line, broken):
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.md", "*.toml"))
    shutil.copy(ROOT / ".importlinter", tmp_path)
    with open(tmp_path / module, "a", encoding="utf-8") as fh:
        fh.write(f"\n\ndef _planted():\n    {line}  # deferred, as a cycle work-around would be\n")
    run = _lint_imports(tmp_path)
    assert run.returncode == 1, run.stdout + run.stderr
    assert f"{broken} BROKEN" in run.stdout, run.stdout
    assert "4 kept, 1 broken" in run.stdout, run.stdout


def test_importing_pdem_sets_no_environment():
    """``pdem`` is a library: importing it (every module) leaves the BLAS threading to the
    application (``orchestrator`` sets ``OPENBLAS_NUM_THREADS``)."""
    code = ("import os, pdem, pdem.extremes, pdem.gpdee, pdem.points, pdem.streaming, "
            "pdem.study; print('OPENBLAS_NUM_THREADS' in os.environ); "
            "import orchestrator; print(os.environ.get('OPENBLAS_NUM_THREADS'))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    env["PYTHONPATH"] = str(ROOT)
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["False", "1"]
