"""Every invalid model parameter is refused by the study, before the run, with exit code 2 and
the setting named: the study asks the models (``VehicleParams``, ``BridgeParams``) rather than
repeating their ranges.

The cases are found by asking each kernel which values it rejects (0, −1, a fraction, 1 for every
parameter), so every range check of both kernels is swept, including ones added later.
"""

from __future__ import annotations

import dataclasses

import pytest

from fmus.bridge.kernel import BridgeParams
from fmus.vehicle.params import TRAILER, VehicleParams
from orchestrator.cli.main import main

PROBES = (0.0, -1.0, 0.5, 1.0)


def _rejected(cls, base: dict, name: str, value: float) -> bool:
    try:
        cls(**{**base, name: value})
    except ValueError:
        return True
    return False


def _vehicle_cases():
    base = TRAILER.as_dict()
    cases = [(name, value) for name in VehicleParams.names() for value in PROBES
             if _rejected(VehicleParams, base, name, value)]
    # the two geometric checks: bogie wheelsets overlapping (d >= s), a car shorter than its bogies
    cases += [("d", base["s"]), ("L_c", base["s"] + base["d"])]
    return cases


def _bridge_cases():
    base = {f.name: getattr(BridgeParams(), f.name) for f in dataclasses.fields(BridgeParams)}
    return [(name, value) for name in base for value in PROBES
            if _rejected(BridgeParams, base, name, value)]


VEHICLE_CASES = _vehicle_cases()
BRIDGE_CASES = _bridge_cases()


def test_the_sweep_covers_every_parameter_with_a_range():
    """Not vacuous: every vehicle parameter but the three signed heights ``h1``, ``h2``, ``h3`` has a lower
    bound (positive or non-negative), and so has every bridge parameter but the two levers ``e``
    and ``h4``; ``n_elements = 1`` is one."""
    assert {n for n, _ in VEHICLE_CASES} == set(VehicleParams.names()) - {"h1", "h2", "h3"}
    assert {n for n, _ in BRIDGE_CASES} == {f.name for f in dataclasses.fields(BridgeParams)} \
        - {"e", "h4"}
    assert ("n_elements", 1.0) in BRIDGE_CASES


def _run(tmp_path, capsys, text: str) -> tuple[int, str]:
    study = tmp_path / "bad.toml"
    study.write_text(text)
    code = main(["-q", "run", "--config", str(study), "--out", str(tmp_path / "r.h5")])
    return code, capsys.readouterr().err


def test_one_element_per_span_is_refused_before_the_run(tmp_path, capsys):
    """BridgeParams needs two elements; the study once accepted one and the run failed with
    exit 1."""
    code, err = _run(tmp_path, capsys, "[bridge]\nn_elements = 1\n")
    assert code == 2 and "bridge.n_elements" in err and ">= 2" in err
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("name, value", BRIDGE_CASES)
def test_every_bridge_range_check_exits_2_naming_the_setting(tmp_path, capsys, name, value):
    text = f"[bridge]\n{name} = {int(value) if value.is_integer() else value}\n"
    code, err = _run(tmp_path, capsys, text)
    assert code == 2, err
    assert f"bridge.{name}" in err
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("name, value", VEHICLE_CASES)
def test_every_vehicle_range_check_exits_2_naming_the_setting(tmp_path, capsys, name, value):
    text = f'[train]\ncars = ["trailer"]\n[train.overrides.1]\n{name} = {value}\n'
    code, err = _run(tmp_path, capsys, text)
    assert code == 2, err
    # a cross-check of two parameters (d < s, 2 (s + d) <= L_c) names the one it states
    named = {"s": ("s", "d"), "d": ("d",), "L_c": ("L_c",)}.get(name, (name,))
    assert any(f"train.overrides.1.{n} " in err for n in named), err
    assert not (tmp_path / "r.h5").exists()


def test_library_errors_name_parameters_and_the_cli_names_flags(tmp_path, capsys):
    """``run_pdem`` says ``points``; ``trainbridge pdem`` says ``--points`` (one translation,
    read from the parser: ``orchestrator.cli.main.as_flags``)."""
    from orchestrator.analysis.stochastic import run_pdem
    from orchestrator.config.study import load_study
    from orchestrator.errors import StudyError

    with pytest.raises(StudyError) as info:
        run_pdem(load_study(), out=tmp_path / "p.h5", n_points=1)
    assert info.value.setting == "points" and "--" not in str(info.value)
    code = main(["-q", "pdem", "--points", "1", "--out", str(tmp_path / "p.h5")])
    assert code == 2 and "--points must be an integer >= 2" in capsys.readouterr().err


def test_no_module_outside_the_cli_spells_a_flag():
    """A string literal that starts with ``--`` outside the parser modules of
    ``orchestrator/cli/`` (plot line styles ``"--"`` aside) would be a flag name the library
    knows; the CLI's own library helpers (``cli/runner.py``) name parameters too."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "orchestrator"
    flag = re.compile(r"""["']--[a-z]""")
    parsers = {"main.py", "core.py", "stochastic.py", "sweep.py", "export.py", "tails.py",
               "__init__.py"}
    hits = [f"{p.relative_to(root)}:{i}" for p in root.rglob("*.py")
            if "cli" not in p.parts or p.name not in parsers
            for i, line in enumerate(p.read_text().splitlines(), 1) if flag.search(line)]
    assert not hits, hits


def test_the_cli_helpers_name_parameters_and_the_command_names_flags(tmp_path, capsys):
    """``build_fmus`` (a helper of the CLI, callable as a library) says ``fmi`` and
    ``n_contacts``; ``trainbridge build`` says ``--contacts`` (the parser's translation)."""
    from orchestrator.cli.runner import build_fmus
    from orchestrator.errors import StudyError

    with pytest.raises(StudyError) as info:
        build_fmus(out=tmp_path, n_contacts=4, fmi=4)
    assert info.value.setting == "fmi" and "--" not in str(info.value)
    with pytest.raises(StudyError) as info:
        build_fmus(out=tmp_path, n_contacts=0)
    assert info.value.setting == "n_contacts" and "--" not in str(info.value)
    code = main(["build", "--contacts", "0", "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert code == 2 and "--contacts" in err and "n_contacts" not in err
    assert not (tmp_path / "b").exists()


def test_the_cli_defaults_are_the_library_defaults():
    """``trainbridge pdem`` / ``mcs`` with no option build exactly the library's default
    settings and sample count (the parser reads them from the library)."""
    import inspect

    from orchestrator.analysis.plan import StochasticSettings
    from orchestrator.analysis.stochastic import run_mcs
    from orchestrator.cli.main import build_parser
    from orchestrator.cli.stochastic import _settings

    parser = build_parser()
    for command in ("pdem", "mcs"):
        args = parser.parse_args([command, "--out", "x.h5"])
        assert _settings(args) == StochasticSettings(), command
    args = parser.parse_args(["mcs", "--out", "x.h5"])
    defaults = inspect.signature(run_mcs).parameters
    assert args.samples == defaults["n_samples"].default
    assert args.seed == defaults["seed"].default
