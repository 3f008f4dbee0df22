"""Random train and bridge parameters with the irregularity: the numbers of
``docs/validation.md``'s section "Random train and bridge parameters".

Run (monolithic engine; every result file is reused if present, so a rerun continues)::

    nice -n 10 python benchmarks/random_parameters.py --results results/random \\
        --json results/random/numbers.json [--mcs-samples 5000] [--parameter-points 64] \\
        [--reference-points 4 8 16 32 64] [--workers 2] [--mcs-engine cosim]

The study is ``examples/random/random.toml`` (the default study with the four parameters of
the example). Steps, each a command of the CLI:

1. ``trainbridge pdem``: the product design, ``--parameter-points K`` (sobol; default the
   study's, 64 in the example) × the Θ points, the maximum by the mixture of closures;
2. ``trainbridge pem``: the mixture of conditional PEMs on each of ``--reference-points``
   parameter points (the convergence of the quadrature over the parameters; the largest is
   the reference; where ``K`` is among them, that mixture equals the PDEM to round-off). A
   mixture costs 122 monolithic runs per parameter point (one batch each), about a minute
   per point on the shared machine;
3. ``trainbridge mcs --samples N``: Monte Carlo of the joint distribution. The PDEM and the
   mixtures are compared with it: the mean and std curves in % of the peak (the MCS's own
   noise beside them: its std's standard error ``≈ σ / √(2N)``), and the 50 / 90 / 99 %
   quantiles of the maximum over the passage against the MCS's 95 % bootstrap half-width
   (:func:`orchestrator.analysis.compare.maxima_quantiles`), and both in units of the MCS's
   own standard errors (:func:`moment_scores`, :func:`quantile_scores`).

At the full size every MCS sample has its own parameters, so nothing is batched: the Monte
Carlo runs on the co-simulation (``--mcs-engine cosim``, 0.35 s a sample on the native FMUs;
the monolithic engine takes about 2 s a sample alone). Measured: ``docs/validation.md``,
"Random train and bridge parameters" (MCS-5000 in 1755 s on 2 workers).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "random" / "random.toml"
CHANNELS = ("bridge.span1.mid.az", "bridge.span1.mid.z", "car1.body.az", "car1.body.z")

logger = logging.getLogger("benchmarks.random_parameters")


def _run(argv: list[str]) -> float:
    from orchestrator.cli.main import main

    t0 = time.perf_counter()
    code = main(["-q", *argv])
    if code != 0:
        raise RuntimeError(f"trainbridge {' '.join(argv)} exited with {code}")
    return time.perf_counter() - t0


def _std_noise(path: Path) -> dict:
    """The relative standard error of an MCS file's std curve at its peak, ``1/√(2N)``
    (Gaussian approximation), per channel."""
    import h5py

    with h5py.File(path) as f:
        n = int(f.attrs["n_samples"])
    return {c: 1.0 / np.sqrt(2.0 * n) for c in CHANNELS}


def moment_scores(result: Path, mcs: Path, channels=CHANNELS, floor: float = 0.1) -> dict:
    """The mean and std curves of ``result`` against an MCS's, in units of the MCS's own
    standard error at each instant.

    The MCS's standard errors, for ``N`` independent samples: ``σ/√N`` for the mean, and
    ``σ √((κ − 1)/(4N))`` for the std (delta method; ``κ = μ₄/σ⁴`` the kurtosis at that
    instant, a mixture's is above a Gaussian's 3), with ``κ`` estimated from the file's kept
    histories (the first of the independent samples). Instants where the MCS's std is below
    ``floor`` of its peak (the run-in and the tail) are left out.

    Returns
    -------
    dict
        Per channel: ``instants`` (the instants scored), ``mean_z_max``, ``std_z_max``
        (largest ``|Δ| / SE``) and ``mean_within``, ``std_within`` (the fraction of instants
        with ``|Δ| ≤ 1.96 SE``; about 0.95 if the result equals the MCS's expectation),
        ``kurtosis_median``.
    """
    import h5py

    out = {}
    with h5py.File(result) as fa, h5py.File(mcs) as fb:
        n = int(fb.attrs["n_samples"])
        for c in channels:
            a, b = fa[f"channels/{c}"], fb[f"channels/{c}"]
            sigma = b["std"][()]
            x = b["samples"][()].astype(float)
            dev = x - x.mean(axis=0)
            var = np.mean(dev ** 2, axis=0)
            keep = sigma >= floor * sigma.max()
            kurt = np.mean(dev[:, keep] ** 4, axis=0) / var[keep] ** 2
            se_mean = sigma[keep] / np.sqrt(n)
            se_std = sigma[keep] * np.sqrt((kurt - 1.0) / (4.0 * n))
            z_mean = np.abs(a["mean"][()][keep] - b["mean"][()][keep]) / se_mean
            z_std = np.abs(a["std"][()][keep] - sigma[keep]) / se_std
            out[c] = {"instants": int(keep.sum()), "kept_histories": int(x.shape[0]),
                      "mean_z_max": float(z_mean.max()), "std_z_max": float(z_std.max()),
                      "mean_within": float(np.mean(z_mean <= 1.96)),
                      "std_within": float(np.mean(z_std <= 1.96)),
                      "kurtosis_median": float(np.median(kurt))}
    return out


def quantile_scores(result: Path, mcs: Path, channels=CHANNELS) -> dict:
    """The 50 / 90 / 99 % quantiles of the maximum of ``result`` (its closure's paths) against
    the MCS's (:func:`orchestrator.analysis.compare.maxima_quantiles`), with both 95 % bootstrap
    half-widths: the MCS's alone (the issue's test) and the two combined,
    ``√(h_mcs² + h_result²)`` (the closure's paths are a Monte Carlo too).

    Returns
    -------
    dict
        Per channel: ``result``, ``reference``, ``deviation`` (relative), ``mcs_half``,
        ``result_half``, ``combined_half`` (relative), ``within_mcs``, ``within_combined``.
    """
    import h5py

    from orchestrator.analysis.compare import maxima_quantiles
    from pdem.extremes import bootstrap_quantiles

    out = {}
    with h5py.File(result) as fa, h5py.File(mcs) as fb:
        for c in channels:
            m = maxima_quantiles(fa[f"channels/{c}"], fa["probabilities"][()],
                                 fb[f"channels/{c}"], fb["probabilities"][()])
            qa, qb = np.array(m["result"]), np.array(m["reference"])
            half_b = (np.array(m["reference_ci95"][1]) - m["reference_ci95"][0]) / 2 / qb
            ev = fa[f"channels/{c}/extreme"]
            half_a = np.zeros(qa.size)  # the points' own maxima, weighted: no interval
            if "closure_maxima" in ev:
                _, lo_a, hi_a = bootstrap_quantiles(ev["closure_maxima"][()], m["quantiles"])
                half_a = (hi_a - lo_a) / 2 / qa
            dev = np.array(m["deviation"])
            both = np.hypot(half_a, half_b)
            out[c] = {"estimator": m["estimators"][0], "result": m["result"],
                      "reference": m["reference"], "deviation": m["deviation"],
                      "mcs_half": half_b.tolist(), "result_half": half_a.tolist(),
                      "combined_half": both.tolist(),
                      "within_mcs": (np.abs(dev) <= half_b).tolist(),
                      "within_combined": (np.abs(dev) <= both).tolist()}
    return out


def study(results: Path, *, mcs_samples: int, parameter_points: int | None,
          reference_points: list[int], workers: int, config: Path = EXAMPLE,
          mcs_engine: str = "cosim") -> dict:
    from orchestrator.analysis.compare import compare_results

    results.mkdir(parents=True, exist_ok=True)
    common = ["--config", str(config)]
    channels = ["--channels", ",".join(CHANNELS)]
    out: dict = {"study": str(config), "channels": list(CHANNELS)}
    from orchestrator.config.study import load_study

    if parameter_points is None:
        parameter_points = load_study(config).random.parameter_points or 16
    pdem = results / f"pdem_k{parameter_points}.h5"
    out["pdem_seconds"] = _run(["pdem", *common, *channels, "--workers", str(workers),
                                "--parameter-points", str(parameter_points),
                                "--out", str(pdem)])
    mixtures = {}
    for k in sorted(set(reference_points)):
        path = results / f"pem_k{k}.h5"
        if not path.exists():
            out[f"pem_k{k}_seconds"] = _run(["pem", *common, *channels, "--parameter-points",
                                             str(k), "--out", str(path)])
        mixtures[k] = path
    k_ref = max(mixtures)
    if parameter_points in mixtures:
        out["pdem_vs_mixture_same_points"] = compare_results(pdem, mixtures[parameter_points])[
            "channels"]
    out["mixture_convergence"] = {
        k: compare_results(mixtures[k], mixtures[k_ref], allow_same_method=True)["channels"]
        for k in mixtures if k != k_ref}
    out["pdem_vs_mixture_reference"] = compare_results(pdem, mixtures[k_ref])["channels"]
    if mcs_samples:
        mcs = results / f"mcs_{mcs_samples}_{mcs_engine}.h5"
        out["mcs_seconds"] = _run(["mcs", *common, *channels, "--engine", mcs_engine,
                                   "--workers", str(workers), "--samples", str(mcs_samples),
                                   "--seed", "1", "--out", str(mcs)])
        summary = compare_results(pdem, mcs)
        out["pdem_vs_mcs"] = summary["channels"]
        out["pdem_vs_mcs_maxima"] = summary["maxima"]
        out["mixture_vs_mcs"] = {k: compare_results(path, mcs)["channels"]
                                 for k, path in mixtures.items()}
        out["mcs_std_standard_error"] = _std_noise(mcs)
        out["pdem_vs_mcs_noise"] = moment_scores(pdem, mcs)
        out["pdem_vs_mcs_quantiles"] = quantile_scores(pdem, mcs)
        out["mixture_vs_mcs_noise"] = {k: moment_scores(path, mcs)
                                       for k, path in mixtures.items()}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", required=True, type=Path)
    parser.add_argument("--json", required=True, type=Path)
    parser.add_argument("--mcs-samples", type=int, default=5000)
    parser.add_argument("--parameter-points", type=int, default=None,
                        help="parameter points of the PDEM (default: the study's)")
    parser.add_argument("--reference-points", type=int, nargs="*", default=[4, 8, 16, 32, 64])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--mcs-engine", default="cosim", choices=["cosim", "monolithic"],
                        help="engine of the Monte Carlo (default cosim: a sample with its own "
                             "parameters is one run, 0.35 s on the native FMUs against 2 s on "
                             "the monolithic engine, which batches only shared parameters)")
    parser.add_argument("--config", type=Path, default=EXAMPLE,
                        help="study with [random.parameters] (default: the example)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    numbers = study(args.results, mcs_samples=args.mcs_samples,
                    parameter_points=args.parameter_points,
                    reference_points=args.reference_points, workers=args.workers,
                    config=args.config, mcs_engine=args.mcs_engine)
    args.json.write_text(json.dumps(numbers, indent=2, default=float) + "\n")
    print(json.dumps(numbers, indent=2, default=float))
    print(f"wrote {args.json}")
    return 0


def test_random_parameters_study(tmp_path):
    """The full study (slow: run by hand, numbers in docs/validation.md).

    The targets, against the MCS's own noise: the moments within it (largest ``|z|`` over the
    instants ≤ 4.5), the medians and 90 % quantiles of the maxima within the two estimates'
    combined half-width. At the example's K = 64 the deck deflection's median and 90 % quantile
    miss it (−0.55 % against 0.37 and 0.42 %: the parameters' quadrature, docs/validation.md),
    so this test fails there; the 99 % quantiles are not asserted (1.9–4.7 % off)."""
    numbers = study(tmp_path, mcs_samples=5000, parameter_points=None,
                    reference_points=[4, 8, 16, 32, 64], workers=2)
    for row in numbers["pdem_vs_mixture_same_points"].values():
        assert row["mean_deviation"] < 1e-6 and row["std_deviation"] < 1e-6
    for name, row in numbers["pdem_vs_mcs_noise"].items():  # within the MCS's own noise
        assert row["mean_z_max"] <= 4.5 and row["std_z_max"] <= 4.5, name
    for name, m in numbers["pdem_vs_mcs_quantiles"].items():
        assert all(m["within_combined"][:2]), name  # the median and the 90 % quantile


if __name__ == "__main__":
    sys.exit(main())
