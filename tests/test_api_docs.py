"""The examples of ``docs/api.md`` run as written, in order, in one namespace.

Each block holds its own checks (``assert``); the test adds that every block runs without an
error and that the documented entry points are annotated (the packages ship ``py.typed``).
"""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)


def test_api_examples_run(tmp_path, monkeypatch, capsys):
    blocks = _blocks()
    assert len(blocks) >= 5
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for k, block in enumerate(blocks):
        exec(compile(block, f"{DOC.name} block {k + 1}", "exec"), namespace)
    out = capsys.readouterr().out
    assert "train.speed_kmh" in out            # the StudyError names the setting
    assert (tmp_path / "pdem.h5").is_file() and (tmp_path / "pdem.mat").is_file()


@pytest.mark.parametrize("target", [
    "orchestrator.config.study:load_study", "orchestrator.engines.registry:make_engine",
    "orchestrator.coupling.interface:irregularity_sample", "orchestrator.cli.runner:run_once",
    "orchestrator.analysis.stochastic:run_pdem", "orchestrator.analysis.stochastic:run_mcs",
    "orchestrator.analysis.compare:compare_results", "orchestrator.coupling.indices:compute_indices",
    "orchestrator.io.results:read_result", "orchestrator.io.export:read_export",
    "orchestrator.io.export:result_info", "orchestrator.io.export:export_csv",
    "orchestrator.io.export:export_mat", "orchestrator.report.figures:plot_stochastic"])
def test_entry_points_are_annotated(target):
    import importlib

    module, name = target.split(":")
    func = getattr(importlib.import_module(module), name)
    sig = inspect.signature(func)
    missing = [p for p, v in sig.parameters.items()
               if v.annotation is inspect.Parameter.empty and v.kind not in
               (v.VAR_KEYWORD, v.VAR_POSITIONAL)]
    assert not missing, f"{target}: parameters without annotation {missing}"
    assert sig.return_annotation is not inspect.Signature.empty, f"{target}: no return type"


def test_py_typed_is_package_data():
    import orchestrator
    import pdem
    import track

    for pkg in (orchestrator, pdem, track):
        assert (Path(pkg.__file__).parent / "py.typed").is_file()
    text = (DOC.parents[1] / "pyproject.toml").read_text()
    # constraints.txt: the known-good versions `trainbridge info --versions` reads when installed
    assert '"orchestrator" = ["py.typed", "constraints.txt"]' in text
    # tvd.c: the GPDEE's compiled stepper, built from the installed source on first use
    assert '"pdem" = ["py.typed", "tvd.c"]' in text and '"track" = ["py.typed"]' in text
    assert '"orchestrator.config" = ["*.toml"]' in text     # default_study.toml beside study.py
