"""The derived indices' maxima on exact Gaussian paths of their inputs (``index_tails``).

Two references the code under test does not compute:

* the indices the run itself computed from each point's recorded histories
  (:func:`orchestrator.coupling.indices.compute_indices`, stored as the index channels'
  samples): the paths at the points' own coefficients must give them back, through the stored
  basis histories, the linear features and the nonlinear rest;
* a Gaussian Monte Carlo of the same (random-function) representation run through the engine,
  ``trainbridge mcs`` with 3000 samples, whose quantiles carry their own percentile-bootstrap
  interval (as in ``test_closure.py``).

Study: ``TINY`` (one car, one span) with the random-function representation, 12 wavenumbers,
25 Θ points.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from orchestrator.analysis.index_tails import index_features, indices_from_features
from orchestrator.cli.main import main
from orchestrator.config.study import load_study
from orchestrator.coupling import indices
from pdem.tails import GaussianBasis

from .test_pem import RF

INDICES = ("car1.wheelset1.Q_over_P", "car1.wheelset1.unloading", "car1.wheelset3.unloading",
           "car1.wheelset2.lateral_force", "car1.body.sperling_z", "car1.body.sperling_y",
           "car1.body.comfort")


@pytest.fixture
def files(gaussian_reference_files):
    """The shared files of ``conftest.gaussian_reference_files`` (their channels include
    ``INDICES``)."""
    return gaussian_reference_files


def test_the_file_names_the_estimator_and_the_runs(files):
    with h5py.File(files / "pdem.h5", "r") as f:
        n = f["probabilities"].size
        # every input not itself a stochastic channel is kept as a basis for every point
        assert sorted(f["basis"]) == sorted(c for c in indices.engine_channels(INDICES)
                                            if c != "car1.body.az")
        assert f["basis/car1.wheelset1.Fz/samples"].shape == (n, f["time"].size)
        for name in INDICES + ("car1.body.az",):
            ext = f[f"channels/{name}/extreme"]
            assert ext.attrs["estimator"] == "gaussian-closure"
            assert ext.attrs["n_runs"] == n
            assert ext["closure_maxima"].shape == (20000,)
            paths = ext["closure_maxima"][()]
            # the exceedance probabilities are the paths' own
            assert np.allclose(ext["exceedance"][()],
                               [np.mean(paths > v) for v in ext["limits"][()]])
    with h5py.File(files / "pdem_samples.h5", "r") as f:
        assert "basis" not in f
        ext = f["channels/car1.wheelset1.unloading/extreme"]
        assert ext.attrs["estimator"] == "samples" and ext.attrs["n_runs"] == n
    with h5py.File(files / "mcs.h5", "r") as f:
        assert f["channels/car1.body.comfort/extreme"].attrs["n_runs"] == 3000


def test_paths_at_the_points_own_coefficients_are_the_runs_indices(files):
    """Stored basis → features → Gaussian basis → the path of point q → indices, against the
    indices the run computed directly from point q's recorded histories."""
    context = indices.IndexContext.from_study(load_study(files / "rf.toml"))
    with h5py.File(files / "pdem.h5", "r") as f:
        p = f["probabilities"][()]
        inputs = {c: f[f"basis/{c}/samples"][()] if f"basis/{c}" in f
                  else f[f"channels/{c}/samples"][()] for c in indices.engine_channels(INDICES)}
        direct = {n: f[f"channels/{n}/samples"][()] for n in INDICES}
    basis = GaussianBasis(index_features(INDICES, inputs, context), p)
    for q in (0, 7, p.size - 1):
        values = indices_from_features(INDICES, basis.paths(basis.point_coefficients(q)[None]),
                                       context)
        for n in INDICES:
            scale = np.abs(direct[n][q]).max()
            # float32 storage of the inputs and of the indices: 1e-6 of the level
            assert np.abs(values[n][0] - direct[n][q]).max() <= 2e-6 * scale, n


def test_index_maxima_agree_with_the_gaussian_mcs(files, capsys):
    """The median and 90 % quantile within ``compare``'s tolerance (2 % or the MCS's 95 %
    bootstrap half-width), and the whole distribution by a two-sample Kolmogorov–Smirnov test
    at level 0.001 per index. The 99 % quantile of an MCS-3000 rests on 30 samples: with seven
    indices × three quantiles, about one of 21 simultaneous 95 % intervals misses by chance
    (comfort's did, +4.3 % against 2.4 %, at a KS p-value of 0.42), so it is judged through
    the distribution here and against the MCS-20000 in ``docs/validation.md``."""
    from scipy import stats

    capsys.readouterr()
    assert main(["compare", str(files / "pdem.h5"), str(files / "mcs.h5"), "--json",
                 str(files / "cmp.json")]) == 0
    summary = json.loads((files / "cmp.json").read_text())
    assert summary["maxima"][INDICES[0]]["quantiles"][:2] == [0.5, 0.9]
    with h5py.File(files / "pdem.h5", "r") as a, h5py.File(files / "mcs.h5", "r") as b:
        for name in INDICES:
            row = summary["maxima"][name]
            assert row["estimators"] == ["gaussian-closure", "samples"]
            assert all(row["within"][:2]), (name, row)
            paths = a[f"channels/{name}/extreme/closure_maxima"][()]
            mcs = b[f"channels/{name}/extreme/maxima"][()]
            assert stats.ks_2samp(paths, mcs).pvalue > 1e-3, name
    # the exceedance probabilities of the limits against the MCS's Clopper–Pearson interval:
    # no sample reaches ΔP/P = 0.6, whose 95 % upper bound from 0 of 3000 is 1 − 0.025^(1/3000)
    row = summary["exceedance"]["car1.wheelset1.unloading"][0]
    assert row["limit"] == 0.6 and row["result"]["probability"] == 0.0 and row["within"]
    assert row["reference"]["ci95"][1] == pytest.approx(1 - 0.025 ** (1 / 3000), rel=1e-9)
    assert all(r["within"] for rows in summary["exceedance"].values() for r in rows)


def test_the_points_own_maxima_of_the_indices_are_measurably_off(files):
    """Without the paths, the 25 points' own maxima miss the Monte Carlo somewhere by more
    than its interval: the check above can fail."""
    from orchestrator.analysis.compare import compare_results

    rows = compare_results(files / "pdem_samples.h5", files / "mcs.h5")["maxima"]
    worst = max(max(abs(d) / t for d, t in zip(rows[n]["deviation"], rows[n]["tolerance"]))
                for n in INDICES)
    assert worst > 1.0, rows


def test_hertz_contact_refuses_the_linear_features():
    context = indices.IndexContext(dt=0.001, half_span=(0.75,), static_wheel_load=(7e4,),
                                   wheel_radius=0.0, no_pull=True)
    with pytest.raises(ValueError, match="linear"):
        index_features(["car1.wheelset1.unloading"], {}, context)


# -- trainbridge exceedance ------------------------------------------------------------------


def test_exceedance_command_against_plain_paths(files, capsys):
    """Importance sampling (2000 path evaluations) against the plain Monte Carlo of 10⁶ paths
    of the same basis at a level of probability about 1e-3 (some 1300 exceedances, 2.8 % of
    binomial standard error): within 3 combined standard errors, and the importance
    sampling's interval the narrower."""
    with h5py.File(files / "pdem.h5", "r") as f:
        level = float(np.quantile(f["channels/car1.body.az/extreme/closure_maxima"][()], 0.999))
    args = ["exceedance", str(files / "pdem.h5"), "--channel", "car1.body.az", "--level",
            f"{level}"]
    assert main([*args, "--json", str(files / "is.json")]) == 0
    assert main([*args, "--method", "paths", "--samples", "1000000", "--json",
                 str(files / "mc.json")]) == 0
    assert "95 % interval" in capsys.readouterr().out
    a = json.loads((files / "is.json").read_text())["estimates"][0]
    b = json.loads((files / "mc.json").read_text())["estimates"][0]
    assert 2e-4 < b["probability"] < 5e-3
    se = np.hypot(a["cov"] * a["probability"], b["cov"] * b["probability"])
    assert abs(a["probability"] - b["probability"]) <= 3 * se, (a, b)
    assert a["high"] - a["low"] < b["high"] - b["low"]


def test_exceedance_refusals(files, tmp_path, capsys):
    pdem = str(files / "pdem.h5")
    for args, text in (
            ([str(files / "mcs.h5")], "not a PDEM study"),
            ([pdem, "--channel", "car1.wheelset1.unloading"], "derived index"),
            ([pdem, "--channel", "car1.body.az", "--level", "0"], "must exceed"),
            ([pdem, "--channel", "car1.body.az", "--samples", "1"], "--samples")):
        capsys.readouterr()
        assert main(["exceedance", *args]) == 2, args
        assert text in capsys.readouterr().err, args
    # a Hertz-contact study: the model is not linear, the paths are not Gaussian
    hertz = tmp_path / "hertz.toml"
    hertz.write_text(RF + '[contact]\nmodel = "hertz"\n')
    assert main(["-q", "pdem", "--config", str(hertz), "--engine", "monolithic", "--workers",
                 "1", "--channels", "car1.body.az", "--out", str(tmp_path / "h.h5")]) == 0
    capsys.readouterr()
    assert main(["exceedance", str(tmp_path / "h.h5"), "--channel", "car1.body.az",
                 "--level", "5"]) == 2
    assert "Hertz" in capsys.readouterr().err
