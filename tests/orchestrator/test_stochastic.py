"""PDEM / MCS studies of the train–bridge model through the CLI, on a cheap study.

The study (``TINY``): one trailer car at 250 km/h over one 32 m span of 10 elements, 10 SHF
components (20 random dimensions), λ_min = 5 m so that Δt = 2 ms resolves the band, no run-in:
about 500 steps, a fraction of a second per batch with the monolithic engine.

References the code does not compute itself: the weighted moments are recomputed here with
NumPy from the stored samples and probabilities; densities must integrate to ``1 − absorbed``
(conservation of the TVD scheme); the compare deviations of a file against a copy with a known
perturbation follow from the definition ``max_t |a − b| / max_t |b|`` (derived in the test).
"""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest

from orchestrator.analysis import statistics, stochastic
from orchestrator.cli.main import main
from orchestrator.io.results import channel_digest



N = 24


def pdem_args(study_file, out, *extra):
    return ["-q", "pdem", "--config", str(study_file), "--points", str(N), "--engine",
            "monolithic", "--workers", "1", "--out", str(out), *extra]


@pytest.fixture(scope="module")
def pdem_file(study_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("pdem") / "pdem.h5"
    assert main(pdem_args(study_file, out)) == 0
    return out


def test_pdem_file_contents(pdem_file):
    with h5py.File(pdem_file, "r") as f:
        assert f.attrs["method"] == "pdem" and f.attrs["point_set"] == "gp"
        pts, prob = f["points"][()], f["probabilities"][()]
        assert pts.shape == (N, 20) and np.all((pts >= 0) & (pts < 1))
        assert prob.sum() == pytest.approx(1.0, abs=1e-12)
        assert f["done"][()].all()
        indices = [f"car1.wheelset{k}.{q}" for k in range(1, 5)
                   for q in ("Q_over_P", "unloading", "lateral_force")] + [
            f"car1.body.{q}" for q in ("sperling_z", "sperling_y", "comfort")]
        assert sorted(f["channels"]) == sorted(stochastic.DEFAULT_CHANNELS + tuple(indices))
        for name in indices:  # the default study writes every index with its exceedance
            ev = f[f"channels/{name}/extreme"]
            assert ev["limits"].size >= 1 and ev["exceedance"].shape == ev["limits"].shape
        for name in stochastic.DEFAULT_CHANNELS:
            g = f[f"channels/{name}"]
            assert g["samples"].dtype == np.float32  # the default precision, compressed
            assert g["samples"].compression == "gzip" and g["samples"].shuffle
            x = g["samples"][()].astype(float)
            assert x.shape == (N, f["time"].size) and np.all(np.isfinite(x))
            assert np.ptp(x[:, -1]) > 0  # the samples differ: the points reached the model
            mean = prob @ x
            std = np.sqrt(prob @ (x - mean) ** 2)
            # The moments were accumulated from the float64 histories before they were rounded
            # to float32 (x_stored = x (1 + d), |d| <= u = 2**-24): they differ from the moments
            # of the stored values by at most |dmean| <= u sum p|x| and, the centring being a
            # projection in the p-weighted norm, |dstd| <= u sqrt(sum p x^2).
            u = 2.0 ** -24
            slack = 1 + 1e-6  # float64 rounding of the sums themselves
            assert np.all(np.abs(g["mean"][()] - mean) <= slack * u * (prob @ np.abs(x)))
            assert np.all(np.abs(g["std"][()] - std) <= slack * u * np.sqrt(prob @ x ** 2)
                          + 1e-12 * std.max())
            pdf, grid = g["pdf"][()], g["pdf_grid"][()]
            dx = grid[1] - grid[0]
            assert pdf.shape == (g["pdf_time"].size, grid.size)
            assert pdf.min() >= -1e-12 * pdf.max()
            np.testing.assert_allclose(pdf.sum(axis=1) * dx, 1.0 - g["pdf_absorbed"][()],
                                       atol=1e-9)
            # the decimated instants are analysis instants, front position follows them
            t = f["time"][()]
            np.testing.assert_array_equal(g["pdf_time"][()], t[::10] if (t.size - 1) % 10 == 0
                                          else np.append(t[::10], t[-1]))
            # pdf_mean is the first moment of the GPDEE density; the stored density is its
            # cell-average remap onto pdf_grid, which moves mass within a cell at most
            keep = np.searchsorted(t, g["pdf_time"][()])
            mass = pdf.sum(axis=1) * dx
            assert np.all(np.abs(g["pdf_mean"][()][keep] - (pdf @ grid) * dx / mass) <= dx)
            ev = g["extreme"]
            maxima = ev["maxima"][()]
            assert np.all(np.abs(maxima - np.abs(x).max(axis=1)) <= u * maxima)
            lims = ev["limits"][()]
            expected = {"bridge.span1.mid.az": [3.5, 5.0], "car1.body.az": [1.0, 1.3, 2.0]}
            np.testing.assert_array_equal(lims, expected.get(name, []))
            np.testing.assert_allclose(ev["exceedance_samples"][()],
                                       [prob @ (maxima > v) for v in lims])
            edx = ev["grid"][1] - ev["grid"][0]
            assert ev["pdf"][()].sum() * edx == pytest.approx(1 - ev.attrs["absorbed"],
                                                              abs=1e-9)


def test_centring_keeps_the_deflection_std(pdem_file):
    """The centred GPDEE resolves a drifting response's spread better than the raw one.

    The reference is the weighted sample std (exact for the point set): solving the raw
    deflection puts its ~1 mm drift and its ~0.02 mm spread on one 201-node grid.
    """
    with h5py.File(pdem_file, "r") as f:
        name = "bridge.span1.mid.z"
        x = f[f"channels/{name}/samples"][()]
        prob = f["probabilities"][()]
        t = f["time"][()]
        front = f["front_position"][()]
        stored = f[f"channels/{name}/pdf_std"][()]
        moments = (f[f"channels/{name}/mean"][()], f[f"channels/{name}/std"][()])
    errors = {}
    for center in (True, False):
        settings = stochastic.StochasticSettings(center=center)
        stats, _ = statistics.channel_statistics(name, x, t, front, prob, settings,
                                                 density=True, closure=False, moments=moments)
        errors[center] = np.max(np.abs(stats["pdf_std"] - stats["std"])) / stats["std"].max()
        if center:
            np.testing.assert_array_equal(stats["pdf_std"], stored)
    assert errors[True] < 0.5 * errors[False]


def test_rerun_resumes_and_computes_nothing(pdem_file, study_file, capsys, monkeypatch):
    calls = []
    original = stochastic.BatchedTrainBridgeModel.run_batch
    monkeypatch.setattr(stochastic.BatchedTrainBridgeModel, "run_batch",
                        lambda self, pts: calls.append(len(pts)) or original(self, pts))
    before = h5py.File(pdem_file, "r")["channels/car1.body.az/samples"][()]
    assert main(pdem_args(study_file, pdem_file)) == 0
    assert calls == []
    assert "0 of 24 samples computed" in capsys.readouterr().out
    np.testing.assert_array_equal(h5py.File(pdem_file, "r")["channels/car1.body.az/samples"][()],
                                  before)


def test_changed_study_is_refused_naming_the_setting(pdem_file, study_file, tmp_path, capsys):
    out = tmp_path / "p.h5"
    shutil.copy(pdem_file, out)
    assert main(pdem_args(study_file, out, "--speed", "260")) == 2
    err = capsys.readouterr().err
    assert "train.speed_kmh = 250.0 in the file, 260.0 now" in err
    assert main(pdem_args(study_file, out, "--point-set", "sobol", "--seed", "1")) == 2
    assert "point_set = 'gp' in the file, 'sobol' now" in capsys.readouterr().err


def test_interrupted_run_resumes_to_the_uninterrupted_file(study_file, tmp_path, monkeypatch):
    """Ctrl-C at sample k keeps the k samples; the rerun computes only the other N − k."""
    k = 7
    calls: list = []
    original = stochastic.TrainBridgeModel.__call__

    def interrupting(self, point):
        if len(calls) == k:
            raise KeyboardInterrupt
        calls.append(point)
        return original(self, point)

    full = tmp_path / "full.h5"
    part = tmp_path / "part.h5"
    assert main(pdem_args(study_file, full, "--batch-size", "1")) == 0
    monkeypatch.setattr(stochastic.TrainBridgeModel, "__call__", interrupting)
    assert main(pdem_args(study_file, part, "--batch-size", "1")) == 1
    with h5py.File(part, "r") as f:
        assert f["done"][()].sum() == k and "mean" not in f["channels/car1.body.az"]
    counted: list = []
    monkeypatch.setattr(stochastic.TrainBridgeModel, "__call__",
                        lambda self, p: counted.append(p) or original(self, p))
    assert main(pdem_args(study_file, part, "--batch-size", "1")) == 0
    assert len(counted) == N - k
    with h5py.File(full, "r") as a, h5py.File(part, "r") as b:
        for name in stochastic.DEFAULT_CHANNELS:
            for key in ("samples", "mean", "std", "pdf", "extreme/exceedance"):
                np.testing.assert_array_equal(b[f"channels/{name}/{key}"][()],
                                              a[f"channels/{name}/{key}"][()])


def test_failed_sample_is_retried_reported_and_rerun(study_file, tmp_path, monkeypatch, capsys):
    bad = 5
    out = tmp_path / "fail.h5"
    from pdem.points import gp_points

    bad_point = gp_points(N, 20)[0][bad]
    original = stochastic.TrainBridgeModel.__call__
    attempts = []

    def failing(self, point):
        if np.array_equal(point, bad_point):
            attempts.append(1)
            raise FloatingPointError("car1: non-finite body.az at t = 0.314 s")
        return original(self, point)

    monkeypatch.setattr(stochastic.TrainBridgeModel, "__call__", failing)
    assert main(pdem_args(study_file, out, "--batch-size", "1")) == 1
    text = capsys.readouterr().out
    assert f"1 sample(s) failed: {bad}" in text and "non-finite body.az at t = 0.314 s" in text
    assert len(attempts) == 2
    with h5py.File(out, "r") as f:
        assert np.flatnonzero(~f["done"][()]).tolist() == [bad]
    monkeypatch.setattr(stochastic.TrainBridgeModel, "__call__", original)
    assert main(pdem_args(study_file, out, "--batch-size", "1")) == 0
    assert "1 of 24 samples computed" in capsys.readouterr().out


def test_pool_of_two_workers_equals_in_process(pdem_file, study_file, tmp_path):
    out = tmp_path / "pool.h5"
    args = pdem_args(study_file, out)
    args[args.index("--workers") + 1] = "2"
    assert main(args) == 0
    with h5py.File(pdem_file, "r") as a, h5py.File(out, "r") as b:
        for name in stochastic.DEFAULT_CHANNELS:
            x = a[f"channels/{name}/samples"][()]
            # the two runs batch the monolithic samples differently (24 in one batch, 12 per
            # worker), which moves the float64 histories by ~1e-12 of peak (docs/results.md,
            # determinism); stored in float32, such a value can round to the neighbouring
            # float32, so one float32 spacing is allowed besides (seen: 1 of 15288 values)
            np.testing.assert_array_less(np.abs(b[f"channels/{name}/samples"][()] - x),
                                         1e-10 * np.abs(x).max() + np.spacing(np.abs(x))
                                         + 1e-30)
            # statistics computed one channel per worker process equal the serial ones
            for key in ("std", "pdf", "extreme/pdf"):
                ref = a[f"channels/{name}/{key}"][()]
                np.testing.assert_allclose(b[f"channels/{name}/{key}"][()], ref, rtol=0,
                                           atol=1e-6 * np.abs(ref).max())


def test_compare_self_and_known_perturbation(pdem_file, study_file, tmp_path, capsys):
    same = tmp_path / "same.h5"
    shutil.copy(pdem_file, same)
    with h5py.File(same, "r+") as f:
        f.attrs["method"] = "mcs"
    report = tmp_path / "self.json"
    assert main(["compare", str(pdem_file), str(same), "--json", str(report)]) == 0
    data = json.loads(report.read_text())
    for row in data["channels"].values():
        assert row == {"mean_deviation": 0.0, "std_deviation": 0.0}
    assert data["wall_time_ratio"] == pytest.approx(1.0)

    # b = a perturbed: mean_b = (1 + e) mean_a  ->  max|a − b| / max|b| = e / (1 + e);
    # std_b = std_a + c                          ->  c / (max std_a + c)
    e, c = 0.1, 0.002
    other = tmp_path / "perturbed.h5"
    shutil.copy(pdem_file, other)
    with h5py.File(other, "r+") as f:
        f.attrs["method"] = "pem"
        for name in f["channels"]:
            f[f"channels/{name}/mean"][...] *= 1 + e
            f[f"channels/{name}/std"][...] += c
            # an edited file is damaged unless its checksum is renewed (results.channel_digest)
            f[f"channels/{name}"].attrs["sha256"] = channel_digest(f[f"channels/{name}"])
        f.attrs["wall_time"] = 4.0 * f.attrs["wall_time"]
        smax = {n: f[f"channels/{n}/std"][()].max() - c for n in f["channels"]}
    report = tmp_path / "pert.json"
    assert main(["compare", str(pdem_file), str(other), "--json", str(report)]) == 0
    data = json.loads(report.read_text())
    for name, row in data["channels"].items():
        assert row["mean_deviation"] == pytest.approx(e / (1 + e), rel=1e-12)
        assert row["std_deviation"] == pytest.approx(c / (smax[name] + c), rel=1e-12)
    assert data["wall_time_ratio"] == pytest.approx(4.0)
    assert "car1.body.az" in capsys.readouterr().out


def test_mcs_moments_reproducible_points_and_plot(study_file, pdem_file, tmp_path, capsys):
    out = tmp_path / "mcs.h5"
    args = ["-q", "mcs", "--config", str(study_file), "--samples", "16", "--seed", "3",
            "--engine", "monolithic", "--workers", "1", "--out", str(out)]
    assert main(args) == 0
    from pdem.points import mc_points

    with h5py.File(out, "r") as f:
        np.testing.assert_array_equal(f["points"][()], mc_points(16, 20, rng=3)[0])
        prob = f["probabilities"][()]
        np.testing.assert_array_equal(prob, np.full(16, 1 / 16))
        x = f["channels/bridge.span1.mid.z/samples"][()].astype(float)
        u = 2.0 ** -24  # float32 storage, moments accumulated before rounding (see above)
        assert np.all(np.abs(f["channels/bridge.span1.mid.z/mean"][()] - x.mean(axis=0))
                      <= (1 + 1e-6) * u * np.abs(x).mean(axis=0))
        assert np.all(np.abs(f["channels/bridge.span1.mid.z/std"][()] - x.std(axis=0))
                      <= (1 + 1e-6) * u * np.sqrt((x ** 2).mean(axis=0)) + 1e-15)
        assert "pdf" not in f["channels/bridge.span1.mid.z"]
    assert main(["compare", str(pdem_file), str(out)]) == 0
    figs = tmp_path / "figs"
    assert main(["plot", str(pdem_file), "--mcs", str(out), "--out", str(figs)]) == 0
    names = {p.name for p in figs.iterdir()}
    assert {"car1_body_az_density.png", "car1_body_az_pdf_slices.png",
            "car1_body_az_extreme.png"} <= names


def test_bad_input_exits_2(study_file, tmp_path, capsys):
    assert main(pdem_args(study_file, tmp_path / "x.txt")) == 2
    assert main(pdem_args(study_file, tmp_path / "y.h5", "--channels", "car9.body.az")) == 2
    assert "channels" in capsys.readouterr().err
    assert main(["-q", "pdem", "--config", str(study_file), "--points", "1", "--out",
                 str(tmp_path / "z.h5")]) == 2
    assert main(["compare", str(tmp_path / "none.h5"), str(tmp_path / "none.h5")]) == 2


def test_dask_scheduler_address_equals_in_process(pdem_file, study_file, tmp_path):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "dask.h5"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        args = pdem_args(study_file, out, "--batch-size", "6")
        i = args.index("--workers")
        args[i:i + 2] = ["--scheduler", cluster.scheduler_address]
        assert main(args) == 0
    with h5py.File(pdem_file, "r") as a, h5py.File(out, "r") as b:
        assert b["done"][()].all()
        for name in stochastic.DEFAULT_CHANNELS:
            x = a[f"channels/{name}/samples"][()]
            np.testing.assert_allclose(b[f"channels/{name}/samples"][()], x, rtol=0,
                                       atol=1e-10 * np.abs(x).max())
