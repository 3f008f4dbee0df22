"""The linear companion of a Hertz study and the control-variate estimator in a study.

References the code does not compute itself: the linearised-contact engine run directly on
each point (against the companion's superposition of its basis), and the Hertz engine itself
at small irregularities (the companion is its linearisation about the static equilibrium, so
their difference falls as the square of the amplitude). The estimator's own accuracy is checked
against closed forms in ``tests/pdem/test_control_variate.py`` and against an MCS-20000 of the
Hertz study in ``benchmarks/hertz_tails.py`` (``docs/validation.md``).
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.config.study import load_study
from orchestrator.errors import StudyError

from .conftest import TINY

#: A tiny Hertz study on the random-function representation (4 wavenumbers: 8 dimensions, a
#: companion of 10 runs).
HERTZ_RF = (TINY.replace('representation = "shf"\n', 'representation = "random-function"\n'
                         "wavenumbers = 4\n")
            + '[contact]\nmodel = "hertz"\n[engine]\nname = "monolithic"\n')
CHANNELS = ["bridge.span1.mid.az", "car1.body.az", "car1.wheelset1.unloading",
            "car1.wheelset1.contact_loss"]


@pytest.fixture(scope="module")
def hertz_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("companion") / "hertz_rf.toml"
    path.write_text(HERTZ_RF)
    return path


def _study(path, **overrides):
    from orchestrator.coupling import indices

    study = load_study(path, overrides=overrides or None)
    return study.with_overrides({"output.channels": indices.engine_channels(CHANNELS)})


def test_companion_superposition_equals_the_linearised_engine_run_on_each_point(hertz_file):
    """Maxima of the companion's ``mean + c @ basis`` at 5 points against the linearised engine
    run on each point's irregularity and the same index code: equal to 1e-4 of the value (the
    basis is stored in float32, relative round-off 6e-8 per term)."""
    from orchestrator.analysis.companion import LinearCompanion
    from orchestrator.coupling import indices
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.monolithic import MonolithicEngine

    study = _study(hertz_file)
    model = irregularity_model(study)
    comp = LinearCompanion(study, model, CHANNELS)
    assert comp.n_runs == 2 * model.n_total + 2 == 10
    points = np.random.default_rng(3).uniform(0.02, 0.98, (5, model.n_dim))
    got = comp.maxima(points)
    engine = MonolithicEngine(study, linearised_contact=True)
    runs = engine.run_batch([model.sample(p) for p in points],
                            channels=indices.engine_channels(CHANNELS))
    runs.update(indices.compute_indices(CHANNELS[2:], runs, indices.IndexContext.from_study(study)))
    for name in CHANNELS:
        want = indices.peak_over_passage(name, runs[name])
        assert got[name] == pytest.approx(want, rel=1e-4, abs=1e-9), name


def test_linearised_contact_is_the_hertz_model_linearised(hertz_file):
    """The Hertz engine and its linearised companion on the same sample scaled by 1/4 and
    1/40, while the car is still on the embankment (where the smooth-rail state is the static
    equilibrium the companion is linearised about): the smooth runs agree to round-off, and the
    difference of the responses to the irregularity, relative to the response, falls tenfold
    with the amplitude (it is of second order: the remainder N(δ) is), to below 0.5 % of the
    wheel load's and 0.01 % of the car body's at 1/40 (measured 0.11 % and 0.001 %).

    On the bridge the smooth crossing itself moves the wheels off the static equilibrium (the
    contact mode rings at entry), so there the companion differs from the Hertz model at first
    order too (in this tiny study by 0.03 % of the car body's response and 34 % of the small
    deck acceleration's): it is the control, not the model, and the estimator stays unbiased
    whatever that difference."""
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.monolithic import MonolithicEngine
    from track.irregularity import HarmonicIrregularity

    study = _study(hertz_file)
    sample = irregularity_model(study).sample(np.full(8, 0.8))
    engine = MonolithicEngine(study)
    off = np.all(engine.layout.contact_positions(engine.grid.front_positions) < 0.0, axis=1)
    assert off.sum() > 1000  # steps before the first wheelset reaches the bridge
    ratios = {}
    for scale in (0.25, 0.025):
        irr = HarmonicIrregularity(sample.amplitudes * scale, sample.omegas, sample.phases,
                                   modulation=sample.modulation)
        hertz = MonolithicEngine(study).run_batch([None, irr])
        lin = MonolithicEngine(study, linearised_contact=True).run_batch([None, irr])
        for c in ("car1.body.az", "car1.wheelset1.Fz"):
            assert np.max(np.abs(hertz[c][0] - lin[c][0])[off]) < 1e-9 * np.max(np.abs(hertz[c][0]))
            dynamic = (lin[c][1] - lin[c][0])[off]
            diff = (hertz[c][1] - hertz[c][0])[off] - dynamic
            ratios[c, scale] = np.max(np.abs(diff)) / np.max(np.abs(dynamic))
    for c, small in (("car1.body.az", 1e-4), ("car1.wheelset1.Fz", 5e-3)):
        assert ratios[c, 0.025] < small, ratios
        assert ratios[c, 0.025] < ratios[c, 0.25] / 5, ratios
    with pytest.raises(ValueError, match="hertz"):
        MonolithicEngine(load_study(hertz_file, overrides={"contact.model": "rigid"}),
                         linearised_contact=True)


def test_mcs_of_a_hertz_study_uses_the_control_variate_by_default(hertz_file, tmp_path):
    """``trainbridge mcs`` of a Hertz study: every channel's ``extreme`` group says
    ``control-variate`` with its engine runs and the companion's linear runs, and holds the
    quantiles inside their bootstrap intervals."""
    out = tmp_path / "cv.h5"
    assert main(["-q", "mcs", "--config", str(hertz_file), "--samples", "24", "--seed", "3",
                 "--closure-paths", "500", "--channels", ",".join(CHANNELS),
                 "--out", str(out)]) == 0
    with h5py.File(out) as f:
        for name in CHANNELS:
            g = f[f"channels/{name}/extreme"]
            assert g.attrs["estimator"] == "control-variate"
            assert g.attrs["n_runs"] == 24 and g.attrs["n_linear_runs"] == 10
            assert g.attrs["closure_paths"] == 500
            assert g["companion_maxima"].shape == (24,)
            assert g["companion_extra_maxima"].shape == (500,)
            q, lo, hi = g["quantiles"][()], g["quantiles_low"][()], g["quantiles_high"][()]
            assert np.all(lo <= q + 1e-12) and np.all(q <= hi + 1e-12), name
            assert np.all(np.diff(g["cdf"][()]) >= 0) and g["cdf"][-1] <= 1.0
    # the samples' own estimate when asked for
    out2 = tmp_path / "samples.h5"
    assert main(["-q", "mcs", "--config", str(hertz_file), "--samples", "4", "--extreme",
                 "samples", "--channels", "car1.body.az", "--out", str(out2)]) == 0
    with h5py.File(out2) as f:
        assert f["channels/car1.body.az/extreme"].attrs["estimator"] == "samples"
        assert f["channels/car1.body.az/extreme"].attrs["n_runs"] == 4
    # compare reads the control variate's own quantiles and names its estimator
    report = tmp_path / "cmp.json"
    assert main(["-q", "compare", str(out), str(out2), "--json", str(report)]) == 0
    row = json.loads(report.read_text())["maxima"]["car1.body.az"]
    assert row["estimators"] == ["control-variate", "samples"]
    with h5py.File(out) as f:
        assert row["result"] == pytest.approx(f["channels/car1.body.az/extreme/quantiles"][()])


def test_control_variate_refused_where_it_does_not_apply(hertz_file, tmp_path, capsys):
    """Exit 2 naming --extreme, before any run, for a rigid (linear) study; the library's
    reasons for the SHF representation, a measured profile and the Θ points of PDEM."""
    from orchestrator.analysis.plan import _extreme_estimator
    from orchestrator.engines.monolithic import MonolithicEngine

    rigid = tmp_path / "rigid.toml"
    rigid.write_text(HERTZ_RF.replace('model = "hertz"', 'model = "rigid"'))
    out = tmp_path / "bad.h5"
    assert main(["-q", "mcs", "--config", str(rigid), "--samples", "4", "--extreme",
                 "control-variate", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--extreme" in err and "already linear" in err
    assert not out.exists()
    hertz = load_study(hertz_file)
    for study, method, points, reason in (
            (load_study(hertz_file, overrides={"track.representation": "shf"}), "mcs", "mc",
             "random-function"),
            (hertz, "pdem", "theta", "Θ family")):
        with pytest.raises(StudyError, match=reason) as exc:
            _extreme_estimator(study, MonolithicEngine, method, "control-variate", points)
        assert exc.value.setting == "extreme"
        assert _extreme_estimator(study, MonolithicEngine, method, "auto", points) == "samples"
    assert _extreme_estimator(hertz, MonolithicEngine, "pdem", "auto", "sobol") == \
        "control-variate"
    assert _extreme_estimator(hertz, MonolithicEngine, "mcs", "auto", "mc") == "control-variate"
