"""`trainbridge modes`: the report against closed forms and the figures of docs/model.md."""

import math

import pytest

from fmus.modes import report
from orchestrator.config.study import load_study


@pytest.fixture(scope="module")
def default_report():
    study = load_study()
    return report(study.bridge.fmu_parameters(), [dict(c) for c in study.train.cars])


def test_bridge_first_vertical_is_the_table1_value_not_the_papers(default_report):
    # f1 = (π/2L²)√(EI_y/m) with Table 1 (docs/model.md): 6.33 Hz; the paper says 5.12 Hz.
    f1 = math.pi / (2 * 32.0**2) * math.sqrt(377.4e9 / 22197.2)
    first = default_report["bridge"]["modes"]["vertical"][0]
    assert first["frequency_hz"] == pytest.approx(f1, rel=1e-4)
    assert first["frequency_hz"] == pytest.approx(6.33, abs=0.01)
    assert default_report["bridge"]["paper_first_vertical_hz"] == 5.12


def test_bridge_modes_match_closed_forms(default_report):
    modes = default_report["bridge"]["modes"]
    for kind, rel in (("vertical", 1e-4), ("lateral", 1e-4), ("torsional", 3e-3)):
        first = modes[kind][0]
        # 20 elements: cubic bending elements converge as h⁴, linear torsion elements as h²
        assert first["frequency_hz"] == pytest.approx(first["closed_form_hz"], rel=rel), kind
    # first lateral 17.7 Hz and first torsional ≈ 17 Hz (docs/model.md)
    assert modes["lateral"][0]["frequency_hz"] == pytest.approx(17.7, abs=0.05)
    assert modes["torsional"][0]["frequency_hz"] == pytest.approx(17.1, abs=0.1)


def test_cars_grouped_and_tractor_bounce_near_spec(default_report):
    groups = {tuple(g["cars"]): g["modes"] for g in default_report["cars"]}
    assert set(groups) == {(1, 8), (2, 3, 4, 5, 6, 7)}
    tractor = groups[(1, 8)]
    bounce = [m["frequency_hz"] for m in tractor if m["type"] == "body bounce"]
    pitch = [m["frequency_hz"] for m in tractor if m["type"] == "body pitch"]
    # uncoupled estimates of docs/model.md: body bounce ≈ 0.84 Hz, pitch ≈ 0.97 Hz
    assert bounce == [pytest.approx(0.84, abs=0.01)]
    assert pitch == [pytest.approx(0.97, abs=0.01)]
    assert len(tractor) == 15


def test_cli_modes_json_and_table(capsys):
    import json

    from orchestrator.cli.main import main

    assert main(["modes", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["bridge"]["modes"]["vertical"][0]["frequency_hz"] == pytest.approx(6.325, abs=1e-3)
    assert main(["modes"]) == 0
    table = capsys.readouterr().out
    assert "5.12 Hz" in table and "body bounce" in table
    assert any(line.split()[:3] == ["vertical", "1", "6.325"] for line in table.splitlines())
