"""PDEM, MCS and PEM of studies with random train and bridge parameters.

References, none computed by the code under test:

* a sample of a PDEM file is the deterministic run of the study written out by hand with that
  sample's parameter values (``[train.overrides]`` and ``[bridge]`` in a study file, a fresh
  engine), to round-off;
* on the product design the PDEM mean and std equal the mixture of pseudo-excitation (PEM)
  moments over the same parameter points: the Θ points reproduce every second moment of the
  random-function representation exactly (docs/pdem.md), PEM computes them by another method;
* the parameter values recorded are the inverse CDFs of the distributions, written here
  directly with ``scipy.stats.truncnorm`` and ``scipy.stats.lognorm``;
* the co-simulation that resets its instances and sets new start values gives the run of a
  fresh co-simulation of the hand-written study, bit for bit.
"""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
from scipy import stats

from orchestrator.cli.main import main
from orchestrator.config.study import load_study

from .conftest import TINY

RF = TINY.replace('representation = "shf"\n', 'representation = "random-function"\n'
                  "wavenumbers = 4\n")
RANDOM = """
[random.parameters]
"train.all.m_c" = { distribution = "normal", cov = 0.10, truncate = 4.0 }
"bridge.damping_ratio" = { distribution = "lognormal", mean = 0.01, cov = 0.3, truncate = 4.0 }
"""
CHANNELS = "bridge.span1.mid.az,bridge.span1.mid.z,car1.body.az,car1.body.z,car1.wheelset1.Q_over_P"


def _hand_written(values) -> str:
    """The study of one sample, written out by hand: car 1's m_c and the damping ratio."""
    m_c, zeta = (float(v) for v in values)
    return (RF.replace("n_elements = 10\n", f"n_elements = 10\ndamping_ratio = {zeta!r}\n")
            + f"[train.overrides.1]\nm_c = {m_c!r}\n")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("random_studies")
    (d / "r.toml").write_text(RF + RANDOM)
    common = ["--config", str(d / "r.toml"), "--channels", CHANNELS]
    assert main(["-q", "pdem", *common, "--engine", "monolithic", "--precision", "64",
                 "--parameter-points", "6", "--out", str(d / "pdem.h5")]) == 0
    assert main(["-q", "pem", "--config", str(d / "r.toml"), "--parameter-points", "6",
                 "--out", str(d / "pem.h5")]) == 0
    assert main(["-q", "mcs", *common, "--engine", "monolithic", "--samples", "40",
                 "--out", str(d / "mcs.h5")]) == 0
    return d


def test_samples_are_runs_of_the_hand_written_studies(files, tmp_path):
    from orchestrator.coupling import indices
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.monolithic import MonolithicEngine

    with h5py.File(files / "pdem.h5") as f:
        points = f["points"][()]
        values = f["parameters/values"][()]
        settings = f["parameters/values"].attrs["settings"].split(";")
        stored = {c: f["channels"][c]["samples"][()] for c in ("bridge.span1.mid.z",
                                                              "car1.body.az",
                                                              "car1.wheelset1.Q_over_P")}
    assert settings == ["train.cars.1.m_c", "bridge.damping_ratio"]
    for q in (0, 17, len(points) - 1):
        path = tmp_path / f"s{q}.toml"
        path.write_text(_hand_written(values[q]))
        study = load_study(path, overrides={"output.channels": ["bridge.span1.mid.z",
                                                                "car1.*"]})
        model = irregularity_model(study)
        run = MonolithicEngine(study).run(model.sample(points[q, :model.n_dim])).channels
        # the index from the sample's own static wheel load (its m_c)
        run.update(indices.compute_indices(["car1.wheelset1.Q_over_P"], run,
                                           indices.IndexContext.from_study(study)))
        for c, samples in stored.items():
            scale = np.abs(samples[q]).max()
            assert np.abs(run[c] - samples[q]).max() <= 1e-10 * scale, (q, c)


def test_recorded_values_are_the_inverse_cdfs(files):
    with h5py.File(files / "mcs.h5") as f:
        u = f["parameters/coordinates"][()]
        values = f["parameters/values"][()]
        assert f["points"].shape[1] == 2 * 4 + 2  # 4 wavenumbers, cos and sin, + 2 parameters
        assert np.array_equal(f["points"][:, -2:], u)
    m = 44000.0  # the trailer's m_c (fmus/vehicle/params.py, Table 2)
    tn = stats.truncnorm(-4.0, 4.0, loc=m, scale=0.1 * m)
    assert np.allclose(values[:, 0], tn.ppf(u[:, 0]), rtol=1e-12)
    s = math.sqrt(math.log1p(0.09))
    ln = stats.lognorm(s=s, scale=0.01 * math.exp(-s * s / 2))
    lo, hi = ln.ppf(stats.norm.cdf(-4.0)), ln.ppf(stats.norm.cdf(4.0))
    assert np.allclose(values[:, 1], ln.ppf(ln.cdf(lo) + u[:, 1] * (ln.cdf(hi) - ln.cdf(lo))),
                       rtol=1e-10)


def test_product_design_equals_the_pem_mixture(files):
    with h5py.File(files / "pdem.h5") as a, h5py.File(files / "pem.h5") as b:
        assert np.allclose(a["parameters/values"][::9], b["parameters/values"][()], rtol=1e-14)
        for c in ("bridge.span1.mid.az", "bridge.span1.mid.z", "car1.body.az"):
            for key in ("mean", "std"):
                x, ref = a["channels"][c][key][()], b["channels"][c][key][()]
                assert np.abs(x - ref).max() <= 1e-9 * np.abs(ref).max(), (c, key)


def test_compare_refuses_other_random_sections(files, tmp_path, capsys):
    assert main(["compare", str(files / "pdem.h5"), str(files / "pem.h5")]) == 0
    (tmp_path / "other.toml").write_text(RF + RANDOM.replace("cov = 0.10", "cov = 0.05"))
    (tmp_path / "plain.toml").write_text(RF)
    for name in ("other", "plain"):
        assert main(["-q", "pem", "--config", str(tmp_path / f"{name}.toml"),
                     "--out", str(tmp_path / f"{name}.h5")]
                    + (["--parameter-points", "6"] if name == "other" else [])) == 0
        assert main(["compare", str(files / "pdem.h5"), str(tmp_path / f"{name}.h5")]) == 2
        assert "random.parameters" in capsys.readouterr().err


def test_closure_is_a_mixture_on_the_product_design_only(files, tmp_path, capsys):
    # auto on the product design: one Gaussian process per parameter point, the indices too
    with h5py.File(files / "pdem.h5") as f:
        assert '"extreme": "gaussian"' in f.attrs["statistics_settings"]
        for c in CHANNELS.split(","):
            ev = f[f"channels/{c}/extreme"]
            assert ev.attrs["estimator"] == "gaussian-closure", c
            assert ev["closure_maxima"].shape == (int(ev.attrs["closure_paths"]),)
    # each parameter point's indices are relative to its own static wheel load (A188):
    # P0 = g (m_c/4 + m_t/2 + m_w)/2 with the recorded m_c, written here
    from orchestrator.analysis.plan import StochasticSettings, plan_pdem
    from orchestrator.analysis.statistics import _group_contexts

    study = load_study(files / "r.toml")
    plan = plan_pdem(study, out=tmp_path / "p.h5", engine="monolithic",
                     settings=StochasticSettings(parameter_points=6))
    car = study.train.cars[0]
    with h5py.File(files / "pdem.h5") as f:
        m_c = f["parameters/values"][()][::9, 0]  # car 1's m_c at each parameter point
    contexts = _group_contexts(plan)
    assert len(contexts) == 6
    for ctx, m in zip(contexts, m_c):
        p0 = 0.5 * car["g"] * (m / 4 + car["m_t"] / 2 + car["m_w"])
        assert ctx.static_wheel_load[0] == pytest.approx(p0, rel=1e-12)
    assert len({ctx.static_wheel_load[0] for ctx in contexts}) == 6
    # a joint point set gives every sample its own parameters: no closure to mix
    assert main(["pdem", "--config", str(files / "r.toml"), "--engine", "monolithic",
                 "--point-set", "sobol", "--points", "64", "--extreme", "gaussian",
                 "--out", str(tmp_path / "g.h5")]) == 2
    assert "random.parameters" in capsys.readouterr().err
    assert not (tmp_path / "g.h5").exists()


def test_cosim_resets_and_sets_start_values(fmu_dir, tmp_path):
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.cosim import CosimEngine

    base = tmp_path / "r.toml"
    base.write_text(RF + RANDOM)
    channels = {"output.channels": ["bridge.span1.mid.az", "car1.body.az"]}
    study = load_study(base, overrides=channels)
    model = irregularity_model(study)
    point = np.full(model.n_dim, 0.3)
    rows = study.random.values(np.array([[0.2, 0.9], [0.7, 0.1]]))
    reused = CosimEngine(study, fmu_dir=fmu_dir)
    try:
        runs, systems = [], []
        for row in rows:
            reused.set_parameters(study.random.apply(study, row))
            runs.append(reused.run(model.sample(point)))
            systems.append(reused.system)
        assert systems[0] is systems[1] and systems[1]._runs == 2  # reused: no rebuild
    finally:
        reused.close()
    for row, run in zip(rows, runs):
        path = tmp_path / "hand.toml"
        path.write_text(_hand_written(row))
        fresh = CosimEngine(load_study(path, overrides=channels), fmu_dir=fmu_dir)
        try:
            ref = fresh.run(model.sample(point))
        finally:
            fresh.close()
        for c in ref.channels:
            assert np.array_equal(run.channels[c], ref.channels[c]), c
    assert not np.array_equal(runs[0].channels["car1.body.az"], runs[1].channels["car1.body.az"])


def test_variance_split_sums_to_the_total_and_matches_the_mixture(files):
    """The split of the PDEM file sums to its variance to round-off and equals the split of
    the PEM mixture (``Σ P_k σ_k²`` and ``Σ P_k (μ_k − μ)²`` of the conditional PEMs)."""
    with h5py.File(files / "pdem.h5") as a, h5py.File(files / "pem.h5") as b:
        for c in ("bridge.span1.mid.az", "car1.body.az"):
            s = {k: a["channels"][c]["variance_split"][k][()]
                 for k in ("total", "irregularity", "parameters")}
            std = a["channels"][c]["std"][()]
            assert np.abs(s["irregularity"] + s["parameters"] - s["total"]).max() \
                <= 1e-13 * s["total"].max()
            assert np.abs(np.sqrt(s["total"]) - std).max() <= 1e-10 * std.max()
            # both parts are there (the car body's mean hardly moves with its mass: 1e-4)
            assert s["parameters"].max() > 1e-5 * s["total"].max()
            for key in ("irregularity", "parameters"):
                ref = b["channels"][c]["variance_split"][key][()]
                assert np.abs(s[key] - ref).max() <= 1e-8 * s["total"].max(), (c, key)


def test_variance_split_figure(files, tmp_path):
    from orchestrator.report.figures import plot_stochastic

    written = plot_stochastic(files / "pdem.h5", tmp_path)
    assert tmp_path / "variance_split.png" in written
    assert (tmp_path / "variance_split.png").stat().st_size > 10_000


def test_parameter_points_need_random_parameters(tmp_path, capsys):
    (tmp_path / "plain.toml").write_text(RF)
    for command in ("pdem", "pem"):
        assert main([command, "--config", str(tmp_path / "plain.toml"), "--parameter-points",
                     "4", "--out", str(tmp_path / f"{command}.h5")]) == 2
        assert "--parameter-points" in capsys.readouterr().err


def test_the_study_sets_its_parameter_points(files, tmp_path, capsys):
    from orchestrator.analysis.plan import StochasticSettings, plan_pdem

    study_file = tmp_path / "k.toml"
    study_file.write_text(RF + RANDOM.replace("[random.parameters]", "[random]\n"
                                              "parameter_points = 9\n"
                                              'parameter_point_set = "grid"\n\n'
                                              "[random.parameters]"))
    study = load_study(study_file)
    plan = plan_pdem(study, out=tmp_path / "p.h5", engine="monolithic")
    m = 2 * 4 + 1  # Θ points of 4 wavenumbers
    assert plan.n_samples == 9 * m and plan.meta["parameter_points"] == 9
    assert plan.meta["parameter_point_set"] == "grid"
    # the midpoint grid of 3 x 3: coordinates (i + 1/2) / 3 in each parameter, written here
    u = plan.points[::m, -2:]
    assert np.allclose(np.unique(u), [1 / 6, 1 / 2, 5 / 6], rtol=0, atol=1e-12)
    # the parameter points discretise the distribution: files with other K compare
    assert main(["-q", "pem", "--config", str(study_file), "--out", str(tmp_path / "k.h5")]) == 0
    with h5py.File(tmp_path / "k.h5") as f:
        assert f.attrs["parameter_points"] == 9
    assert main(["compare", str(files / "pdem.h5"), str(tmp_path / "k.h5")]) == 0
    # the command line wins over the study
    plan = plan_pdem(study, out=tmp_path / "p.h5", engine="monolithic",
                     settings=StochasticSettings(parameter_points=4,
                                                 parameter_point_set="sobol"))
    assert plan.n_samples == 4 * m and plan.meta["parameter_point_set"] == "sobol"
    for bad, setting in (("parameter_points = 1", "random.parameter_points"),
                         ('parameter_points = "9"', "random.parameter_points"),
                         ("parameter_point_set = 3", "random.parameter_point_set"),
                         ("points = 9", "random.points")):
        study_file.write_text(RF + RANDOM.replace("[random.parameters]",
                                                  f"[random]\n{bad}\n\n[random.parameters]"))
        assert main(["pem", "--config", str(study_file), "--out", str(tmp_path / "x.h5")]) == 2
        assert setting in capsys.readouterr().err, bad
