"""``trainbridge pem``, the random-function PDEM and the refusals of ``trainbridge compare``.

Study: the cheap ``TINY`` case of ``test_stochastic.py`` (one car, one 32 m span, band 5–80 m,
about 500 steps). References the code under test does not compute:

* the project's SHF Monte Carlo (``trainbridge mcs``, monolithic engine), whose ensemble variance
  equals ``∫ G |H|² dΩ`` for any number of components; its sampling noise is measured here by
  a bootstrap of its own samples;
* the probability-weighted moments of the random-function samples, recomputed here with NumPy
  from the stored samples (second moments exact on ``2 N + 1`` Θ points by discrete
  orthogonality, ``tests/track/test_random_function.py``).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.analysis.stochastic import DEFAULT_CHANNELS

from .conftest import TINY

RF = TINY.replace('representation = "shf"\n', 'representation = "random-function"\n'
                  "wavenumbers = 12\n")
#: the Monte Carlo reference with 40 SHF components: closer to Gaussian than 10, so less noisy
MC = TINY.replace("n_components = 10", "n_components = 40")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("pem")
    (d / "tiny.toml").write_text(TINY)
    (d / "rf.toml").write_text(RF)
    (d / "mc.toml").write_text(MC)
    return d


@pytest.fixture(scope="module")
def pem_file(files):
    out = files / "pem.h5"
    assert main(["-q", "pem", "--config", str(files / "tiny.toml"), "--wavenumbers", "200",
                 "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def mcs_file(files):
    out = files / "mcs.h5"
    assert main(["-q", "mcs", "--config", str(files / "mc.toml"), "--samples", "800", "--seed",
                 "11", "--engine", "monolithic", "--workers", "1", "--batch-size", "400",
                 "--out", str(out)]) == 0
    return out


def test_pem_file_layout_and_mean_is_smooth_rail(pem_file, files):
    from orchestrator.engines.monolithic import MonolithicEngine
    from orchestrator.config.study import load_study

    with h5py.File(pem_file, "r") as f:
        assert f.attrs["method"] == "pem" and f.attrs["n_wavenumbers"] == 200
        assert f["wavenumbers"].shape == (200,)
        np.testing.assert_allclose(np.sum(f["wavenumber_weights"][()]),
                                   2 * np.pi / 5.0 - 2 * np.pi / 80.0, rtol=1e-12)
        assert sorted(f["channels"]) == sorted(DEFAULT_CHANNELS)
        smooth = MonolithicEngine(load_study(files / "tiny.toml")).run(None)
        for name in DEFAULT_CHANNELS:
            g = f[f"channels/{name}"]
            # round-off only: a batched solve rounds differently from a single-column one,
            # and the recurrence carries it over 500 steps (seen: 2e-12 of the peak)
            np.testing.assert_allclose(g["mean"][()], smooth.channels[name], rtol=0,
                                       atol=1e-9 * np.abs(smooth.channels[name]).max())
            var = g["variance_by_field"][()]
            assert var.shape == (1, f["time"].size)
            np.testing.assert_allclose(g["std"][()] ** 2, var[0], rtol=1e-12)
            assert g["std"][()].max() > 0


def test_pem_agrees_with_mcs_within_its_sampling_noise(pem_file, mcs_file):
    """PEM-200 against an SHF MCS-800, in the compare metric (max_t |Δstd| / peak)."""
    rng = np.random.default_rng(0)
    with h5py.File(pem_file, "r") as fp, h5py.File(mcs_file, "r") as fm:
        for name in DEFAULT_CHANNELS:
            exact = fp[f"channels/{name}/std"][()]
            x = fm[f"channels/{name}/samples"][()]
            peak = exact.max()
            dev = np.max(np.abs(x.std(axis=0) - exact)) / peak
            # the MCS's own noise in this metric: bootstrap replicates against the full MCS
            boot = np.array([np.max(np.abs(x[rng.integers(0, len(x), len(x))].std(axis=0)
                                           - x.std(axis=0))) / peak for _ in range(200)])
            noise = np.quantile(boot, 0.99)
            assert dev <= noise, (name, dev, noise)
            # and the test can fail: a 10 % error in the exact std is far outside that noise
            assert np.max(np.abs(x.std(axis=0) - 1.1 * exact)) / peak > noise, name


def test_pem_quadrature_converges_at_second_order(pem_file, files, tmp_path):
    """Midpoint rule: halving ΔΩ cuts the change of the std about fourfold (error ∝ ΔΩ²)."""
    std = {}
    for n in (50, 100):
        out = tmp_path / f"pem{n}.h5"
        assert main(["-q", "pem", "--config", str(files / "tiny.toml"), "--wavenumbers", str(n),
                     "--out", str(out)]) == 0
        with h5py.File(out, "r") as f:
            std[n] = {c: f[f"channels/{c}/std"][()] for c in DEFAULT_CHANNELS}
    with h5py.File(pem_file, "r") as f:
        std[200] = {c: f[f"channels/{c}/std"][()] for c in DEFAULT_CHANNELS}
    for name in DEFAULT_CHANNELS:
        peak = std[200][name].max()
        coarse = np.max(np.abs(std[100][name] - std[50][name])) / peak
        fine = np.max(np.abs(std[200][name] - std[100][name])) / peak
        assert fine < coarse / 3.0, (name, coarse, fine)
        assert fine < 1e-2, (name, fine)


def test_random_function_pdem_equals_pem_to_round_off(files, tmp_path, capsys):
    pem = tmp_path / "pem12.h5"
    pdem = tmp_path / "rf.h5"
    assert main(["-q", "pem", "--config", str(files / "rf.toml"), "--out", str(pem)]) == 0
    # float64 histories: the moments below are taken from the stored samples, to round-off
    assert main(["-q", "pdem", "--config", str(files / "rf.toml"), "--engine", "monolithic",
                 "--workers", "1", "--precision", "64", "--out", str(pdem)]) == 0
    with h5py.File(pem, "r") as fp, h5py.File(pdem, "r") as fr:
        assert fr.attrs["point_set"] == "theta" and fr["points"].shape == (25, 24)
        prob = fr["probabilities"][()]
        for name in DEFAULT_CHANNELS:
            x = fr[f"channels/{name}/samples"][()]
            mean = prob @ x
            std = np.sqrt(prob @ (x - mean) ** 2)
            exact = fp[f"channels/{name}/std"][()]
            np.testing.assert_allclose(std, exact, rtol=0, atol=1e-9 * exact.max())
            np.testing.assert_allclose(mean, fp[f"channels/{name}/mean"][()], rtol=0,
                                       atol=1e-9 * exact.max())
    capsys.readouterr()
    assert main(["compare", str(pdem), str(pem)]) == 0
    out = capsys.readouterr().out
    assert "pdem" in out and "pem" in out and "0.000%" in out


def test_pem_refusals_exit_2(files, tmp_path, capsys, monkeypatch):
    smooth = tmp_path / "smooth.toml"
    smooth.write_text(TINY.replace("[track]\n", '[track]\nirregularity = "none"\n'))
    assert main(["-q", "pem", "--config", str(smooth), "--out", str(tmp_path / "a.h5")]) == 2
    assert "track.irregularity" in capsys.readouterr().err
    assert main(["-q", "pem", "--config", str(files / "tiny.toml"), "--wavenumbers", "1",
                 "--out", str(tmp_path / "b.h5")]) == 2
    assert "--wavenumbers" in capsys.readouterr().err
    from orchestrator.engines.monolithic import MonolithicEngine

    monkeypatch.setattr(MonolithicEngine, "linear_in_irregularity", False)
    assert main(["-q", "pem", "--config", str(files / "tiny.toml"), "--out",
                 str(tmp_path / "c.h5")]) == 2
    assert "linear" in capsys.readouterr().err
    assert not (tmp_path / "c.h5").exists()
    # the Θ points belong to the random-function representation only
    assert main(["-q", "pdem", "--config", str(files / "tiny.toml"), "--point-set", "theta",
                 "--out", str(tmp_path / "d.h5")]) == 2
    assert "random-function" in capsys.readouterr().err


def test_compare_refuses_other_study_and_same_method(pem_file, mcs_file, files, tmp_path,
                                                     capsys):
    assert main(["compare", str(mcs_file), str(pem_file)]) == 0
    capsys.readouterr()
    assert main(["compare", str(mcs_file), str(mcs_file)]) == 2
    assert "both files are 'mcs'" in capsys.readouterr().err
    fast = tmp_path / "fast.toml"
    fast.write_text(TINY.replace("speed_kmh = 250.0", "speed_kmh = 260.0"))
    other = tmp_path / "pem_fast.h5"
    assert main(["-q", "pem", "--config", str(fast), "--wavenumbers", "4", "--out",
                 str(other)]) == 0
    assert main(["compare", str(mcs_file), str(other)]) == 2
    err = capsys.readouterr().err
    assert "different studies" in err and "train.speed_kmh = 250.0" in err and "260.0" in err


@pytest.mark.parametrize("key, value", [("representation", "fourier"),
                                        ("wavenumber_spacing", "cubic"),
                                        ("wavenumbers", 0)])
def test_bad_representation_settings_are_named(key, value):
    from orchestrator.config.study import load_study
    from orchestrator.errors import StudyError

    with pytest.raises(StudyError, match=f"track.{key}"):
        load_study(overrides={f"track.{key}": value})
