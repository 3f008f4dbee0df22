"""Storage at scale: float32 compressed histories, streaming statistics, --keep-samples.

References the code does not compute itself: the two-pass NumPy moments of a float64 study's
stored samples, ``numpy.histogram`` of all MCS samples on the stored edges, and the float32
rounding bound ``|x32 − x| <= 2**-24 |x|`` (round to nearest, IEEE 754 binary32).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from orchestrator.analysis import plan, stochastic
from orchestrator.cli.main import main

from .conftest import TINY

N = 24
U32 = 2.0 ** -24


def run(study_file, method, out, *extra):
    count = ["--points", str(N)] if method == "pdem" else []
    return main(["-q", method, "--config", str(study_file), *count, "--engine", "monolithic",
                 "--workers", "1", "--out", str(out), *extra])


def _deviation(a, b):
    """The project's curve metric: max_t |a − b| / max_t |b|."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_float32_compressed_study_reproduces_the_float64_moments(study_file, tmp_path):
    """Why float32 storage keeps the moments to 1e-6 (here to ~1e-15): they are accumulated in
    float64 from each history as it arrives, before the history is rounded for the file; the
    rounding touches only what is stored. The float64 study's two-pass NumPy moments of its own
    stored samples are the reference."""
    f64, f32 = tmp_path / "p64.h5", tmp_path / "p32.h5"
    assert run(study_file, "pdem", f64, "--precision", "64") == 0
    assert run(study_file, "pdem", f32) == 0
    with h5py.File(f64, "r") as a, h5py.File(f32, "r") as b:
        prob = a["probabilities"][()]
        for name in stochastic.DEFAULT_CHANNELS:
            ga, gb = a[f"channels/{name}"], b[f"channels/{name}"]
            assert ga["samples"].dtype == np.float64 and gb["samples"].dtype == np.float32
            assert gb["samples"].compression == "gzip" and gb["samples"].chunks[0] == 1
            x = ga["samples"][()]
            assert np.all(np.abs(gb["samples"][()] - x) <= U32 * np.abs(x))
            mean = prob @ x
            std = np.sqrt(prob @ (x - mean) ** 2)
            assert _deviation(gb["mean"][()], mean) <= 1e-6
            assert _deviation(gb["std"][()], std) <= 1e-6
            np.testing.assert_allclose(gb["mean"][()], mean, rtol=1e-9, atol=1e-12 * abs(mean).max())
            np.testing.assert_allclose(gb["std"][()], std, rtol=1e-9, atol=1e-12 * std.max())


@pytest.fixture(scope="module")
def mcs_pair(study_file, tmp_path_factory):
    d = tmp_path_factory.mktemp("mcs")
    full, part = d / "full.h5", d / "part.h5"
    assert run(study_file, "mcs", full, "--samples", "40", "--seed", "2",
               "--precision", "64") == 0
    assert run(study_file, "mcs", part, "--samples", "40", "--seed", "2",
               "--precision", "64", "--keep-samples", "10") == 0
    return full, part


def test_keep_samples_stores_k_histories_and_statistics_of_all(mcs_pair):
    full, part = mcs_pair
    with h5py.File(full, "r") as a, h5py.File(part, "r") as b:
        assert a.attrs["keep_samples"] == 40 and b.attrs["keep_samples"] == 10
        assert b["done"][()].all()
        for name in stochastic.DEFAULT_CHANNELS:
            ga, gb = a[f"channels/{name}"], b[f"channels/{name}"]
            x = ga["samples"][()]
            assert gb["samples"].shape == (10, x.shape[1])
            np.testing.assert_array_equal(gb["samples"][()], x[:10])
            np.testing.assert_allclose(gb["mean"][()], x.mean(axis=0), rtol=1e-12,
                                       atol=1e-15 * np.abs(x).max())
            np.testing.assert_allclose(gb["std"][()], x.std(axis=0), rtol=1e-9,
                                       atol=1e-12 * x.std(axis=0).max())
            np.testing.assert_array_equal(gb["extreme/maxima"][()], np.abs(x).max(axis=1))
            np.testing.assert_array_equal(gb["extreme/exceedance_samples"][()],
                                          ga["extreme/exceedance_samples"][()])
            # the streaming histogram holds every sample: numpy.histogram of all 40 values at
            # each stored instant, on the stored edges
            t = a["time"][()]
            steps = np.searchsorted(t, gb["hist_time"][()])
            np.testing.assert_array_equal(t[steps], gb["hist_time"][()])
            np.testing.assert_array_equal(gb["hist_time"][()], ga["hist_time"][()])
            edges, hist = gb["hist_edges"][()], gb["hist"][()]
            width = edges[1] - edges[0]
            for k in (0, len(steps) // 2, len(steps) - 1):
                ref, _ = np.histogram(x[:, steps[k]], bins=edges)
                np.testing.assert_allclose(hist[k] * 40 * width, ref, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(hist.sum(axis=1) * width, 1.0, rtol=1e-12)
            np.testing.assert_array_equal(hist, ga["hist"][()])


def test_interrupted_mcs_with_keep_resumes_to_the_uninterrupted_file(mcs_pair, study_file,
                                                                      tmp_path, monkeypatch):
    """Ctrl-C after k samples: the running statistics saved with the k done marks let the
    rerun finish with exactly the statistics of the uninterrupted run (same order, batch 1)."""
    full_b1 = tmp_path / "b1.h5"
    part = tmp_path / "stopped.h5"
    args = ("--samples", "40", "--seed", "2", "--precision", "64", "--keep-samples", "10",
            "--batch-size", "1")
    assert run(study_file, "mcs", full_b1, *args) == 0
    original = stochastic.TrainBridgeModel.__call__
    calls: list = []

    def interrupting(self, point):
        if len(calls) == 17:
            raise KeyboardInterrupt
        calls.append(1)
        return original(self, point)

    monkeypatch.setattr(stochastic.TrainBridgeModel, "__call__", interrupting)
    assert run(study_file, "mcs", part, *args) == 1
    with h5py.File(part, "r") as f:
        assert f["done"][()].sum() == 17
    monkeypatch.setattr(stochastic.TrainBridgeModel, "__call__", original)
    assert run(study_file, "mcs", part, *args) == 0
    with h5py.File(full_b1, "r") as a, h5py.File(part, "r") as b:
        for name in stochastic.DEFAULT_CHANNELS:
            for key in ("samples", "mean", "std", "hist", "extreme/maxima", "extreme/pdf"):
                np.testing.assert_array_equal(b[f"channels/{name}/{key}"][()],
                                              a[f"channels/{name}/{key}"][()])


def test_plot_overlays_the_mcs_histogram(mcs_pair, study_file, tmp_path):
    pdem = tmp_path / "pdem.h5"
    assert run(study_file, "pdem", pdem) == 0
    figs = tmp_path / "figs"
    assert main(["plot", str(pdem), "--mcs", str(mcs_pair[1]), "--out", str(figs)]) == 0
    assert (figs / "car1_body_az_pdf_slices.png").stat().st_size > 0


def test_bad_storage_settings_exit_2(study_file, tmp_path, capsys):
    assert run(study_file, "mcs", tmp_path / "a.h5", "--samples", "4",
               "--keep-samples", "-1") == 2
    assert "--keep-samples" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY + "\n[output]\nprecision = 16\n")
    assert main(["-q", "mcs", "--config", str(bad), "--samples", "4", "--out",
                 str(tmp_path / "b.h5")]) == 2
    assert "output.precision" in capsys.readouterr().err
    # a file kept with K histories is not resumed with another K
    out = tmp_path / "k.h5"
    assert run(study_file, "mcs", out, "--samples", "6", "--keep-samples", "2") == 0
    assert run(study_file, "mcs", out, "--samples", "6", "--keep-samples", "3") == 2
    assert "keep_samples" in capsys.readouterr().err


def test_a_large_mcs_keeps_the_first_1000_histories_by_default(study_file, tmp_path,
                                                                monkeypatch):
    """The default rule (every history up to 1000 samples, then the first 1000) reaches the
    file: shrunk here to 6 and 4 so that the study stays small. Moments are those of all 8
    samples, checked against the float64 samples of the same MCS kept in full. An MCS-5000 of
    the paper's case keeps 1000 by default: keeping all 5000 wrote 1.66 GB (docs/validation.md,
    "Studies at scale")."""
    assert stochastic.default_keep_samples("mcs", 5000) == 1000
    full = tmp_path / "full.h5"
    assert run(study_file, "mcs", full, "--samples", "8", "--seed", "3",
               "--precision", "64") == 0
    monkeypatch.setattr(plan, "KEEP_ALL_UP_TO", 6)
    monkeypatch.setattr(plan, "KEEP_BEYOND", 4)
    assert plan.default_keep_samples("mcs", 6) == 6
    assert plan.default_keep_samples("pdem", 8) == 8
    part = tmp_path / "part.h5"
    assert run(study_file, "mcs", part, "--samples", "8", "--seed", "3",
               "--precision", "64") == 0
    with h5py.File(full, "r") as a, h5py.File(part, "r") as b:
        assert a.attrs["keep_samples"] == 8 and b.attrs["keep_samples"] == 4
        name = stochastic.DEFAULT_CHANNELS[0]
        x = a[f"channels/{name}/samples"][()]
        np.testing.assert_array_equal(b[f"channels/{name}/samples"][()], x[:4])
        np.testing.assert_allclose(b[f"channels/{name}/std"][()], x.std(axis=0), rtol=1e-9,
                                   atol=1e-12 * x.std(axis=0).max())

