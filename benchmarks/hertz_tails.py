"""The tails of the Hertz study: the control variate against its MCS-20000, and Monte Carlo's
error at the same and at more runs (``docs/validation.md``, "Tails of a Hertz-contact model").

    python benchmarks/hertz_tails.py REFERENCE.h5 ESTIMATE.h5 [--json out.json]

``REFERENCE.h5``: ``trainbridge mcs ... --extreme samples`` of ``examples/hertz_tails`` (every
sample's maximum is in ``channels/<name>/extreme/maxima``); ``ESTIMATE.h5``: ``trainbridge mcs
... --extreme control-variate`` of the same study with another seed (its pairs and companion
maxima are in the file). For each channel and quantile level it prints:

* the reference quantile and its 95 % bootstrap half-width (:func:`pdem.extremes.bootstrap_quantiles`);
* the control variate's quantile from all the estimate's runs, its deviation and whether it is
  within max(2 %, the reference's half-width);
* plain Monte Carlo on the same runs (the estimate's own maxima);
* runs against error: the control variate on disjoint subsets of the estimate's runs (RMS of
  the deviation over the subsets), and Monte Carlo at n runs as the RMS deviation of n maxima
  drawn from the reference (the bootstrap world, 400 draws);
* the Monte Carlo runs with the control variate's error at all the runs:
  ``n (σ_MC(n) / σ_CV(n))²`` with both standard deviations by bootstrap.

Then the exceedance of the deck acceleration's level with probability 1e-3 in the reference,
with the reference's Wilson interval, the control variate's bootstrap interval, and Monte
Carlo's interval at the estimate's number of runs.
"""

from __future__ import annotations

import argparse
import json
import sys

import h5py
import numpy as np

from pdem.control_variate import control_variate_extreme
from pdem.extremes import bootstrap_quantiles

LEVELS = (0.5, 0.9, 0.99)
SUBSETS = (100, 250, 500, 1000)
MC_RUNS = (100, 250, 500, 1000, 2500, 5000, 10000)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.where(b == 0, np.where(a == 0, 0.0, np.inf), (a - b) / np.where(b == 0, 1, b))


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def mc_rms(ref: np.ndarray, q_ref: np.ndarray, n: int, rng, draws: int = 400) -> np.ndarray:
    """RMS relative deviation of the quantiles of n maxima drawn from the reference's."""
    d = np.array([_rel(np.quantile(ref[rng.integers(0, ref.size, n)], LEVELS), q_ref)
                  for _ in range(draws)])
    return np.sqrt(np.mean(d ** 2, axis=0))


def channel_report(name: str, ref: np.ndarray, y: np.ndarray, x: np.ndarray,
                   x_extra: np.ndarray, rng) -> dict:
    q_ref, lo, hi = bootstrap_quantiles(ref, LEVELS)
    half = np.abs(_rel(0.5 * (hi - lo) + q_ref, q_ref))
    full = control_variate_extreme(y, x, x_extra, levels=LEVELS, n_boot=100)
    dev = _rel(full.quantiles, q_ref)
    tol = np.maximum(0.02, half)
    sigma_cv = (full.quantiles_high - full.quantiles_low) / (2 * 1.96)
    boot_mc = np.array([np.quantile(ref[rng.integers(0, ref.size, y.size)], LEVELS)
                        for _ in range(400)])
    sigma_mc = boot_mc.std(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        equivalent = np.where(sigma_cv > 0, y.size * (sigma_mc / sigma_cv) ** 2, np.inf)
    subsets = {}
    for n in SUBSETS:
        if n > y.size:
            continue
        devs = [_rel(control_variate_extreme(y[s:s + n], x[s:s + n], x_extra, levels=LEVELS,
                                             n_boot=0).quantiles, q_ref)
                for s in range(0, y.size - n + 1, n)]
        subsets[n] = {"rms": np.sqrt(np.mean(np.square(devs), axis=0)).tolist(),
                      "n_subsets": len(devs)}
    mc = {n: mc_rms(ref, q_ref, n, rng).tolist() for n in MC_RUNS}
    return {"reference": q_ref.tolist(), "reference_half_width": half.tolist(),
            "control_variate": full.quantiles.tolist(), "deviation": dev.tolist(),
            "interval": [full.quantiles_low.tolist(), full.quantiles_high.tolist()],
            "within": (np.abs(dev) <= tol).tolist(),
            "mc_same_runs_deviation": _rel(np.quantile(y, LEVELS), q_ref).tolist(),
            "correlation": full.correlation, "cv_subsets": subsets, "mc_rms": mc,
            "mc_equivalent_runs": equivalent.tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("reference")
    ap.add_argument("estimate")
    ap.add_argument("--json", default=None)
    ap.add_argument("--deck", default="bridge.span1.mid.az")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    out = {"channels": {}}
    with h5py.File(args.reference, "r") as fr, h5py.File(args.estimate, "r") as fe:
        names = [n for n in fe["channels"] if "extreme/companion_maxima" in fe[f"channels/{n}"]]
        for name in names:
            g = fe[f"channels/{name}/extreme"]
            ref = fr[f"channels/{name}/extreme/maxima"][()]
            rep = channel_report(name, ref, g["maxima"][()], g["companion_maxima"][()],
                                 g["companion_extra_maxima"][()], rng)
            rep["n_runs"] = int(g.attrs["n_runs"])
            rep["n_linear_runs"] = int(g.attrs["n_linear_runs"])
            out["channels"][name] = rep
            print(f"{name}: corr {rep['correlation']:.4f}, reference n = {ref.size}")
            for i, p in enumerate(LEVELS):
                print(f"  q{int(100 * p):02d}: ref {rep['reference'][i]:.5g} "
                      f"(±{100 * rep['reference_half_width'][i]:.2f} %), "
                      f"CV {rep['control_variate'][i]:.5g} ({100 * rep['deviation'][i]:+.2f} %, "
                      f"{'ok' if rep['within'][i] else 'OUT'}), MC same runs "
                      f"{100 * rep['mc_same_runs_deviation'][i]:+.2f} %, "
                      f"MC runs for CV's error {rep['mc_equivalent_runs'][i]:.0f}")
            print("  CV RMS %:", {n: [round(100 * v, 2) for v in s["rms"]]
                                  for n, s in rep["cv_subsets"].items()})
            print("  MC RMS %:", {n: [round(100 * v, 2) for v in s]
                                  for n, s in rep["mc_rms"].items()})
        # a small probability: the deck acceleration's level exceeded by 1e-3 of the reference
        g = fe[f"channels/{args.deck}/extreme"]
        ref = fr[f"channels/{args.deck}/extreme/maxima"][()]
        level = float(np.sort(ref)[-int(round(1e-3 * ref.size)) - 1])
        k = int(np.sum(ref > level))
        p_lo, p_hi = wilson(k, ref.size)
        y = g["maxima"][()]
        cv = control_variate_extreme(y, g["companion_maxima"][()],
                                     g["companion_extra_maxima"][()], limits=[level],
                                     n_boot=200)
        n = y.size
        p_ref = k / ref.size
        mc_half = 1.96 * np.sqrt(p_ref * (1 - p_ref) / n)
        width = float(cv.exceedance_high[0] - cv.exceedance_low[0])
        small = {"channel": args.deck, "level": level, "reference": p_ref,
                 "reference_interval": [p_lo, p_hi], "control_variate": float(cv.exceedance[0]),
                 "control_variate_interval": [float(cv.exceedance_low[0]),
                                              float(cv.exceedance_high[0])],
                 "mc_same_runs_width": 2 * mc_half, "width_ratio": 2 * mc_half / width,
                 "mc_same_runs_exceedances": int(np.sum(y > level)), "n_runs": n,
                 "consistent": bool(max(p_lo, cv.exceedance_low[0])
                                    <= min(p_hi, cv.exceedance_high[0]))}
        out["small_probability"] = small
        print(f"P({args.deck} > {level:.4g}): reference {p_ref:.2e} [{p_lo:.2e}, {p_hi:.2e}], "
              f"CV {small['control_variate']:.2e} [{cv.exceedance_low[0]:.2e}, "
              f"{cv.exceedance_high[0]:.2e}] from {n} runs; MC at {n} runs: width "
              f"{2 * mc_half:.2e} ({small['width_ratio']:.1f} times the CV's); the same runs "
              f"exceed it {small['mc_same_runs_exceedances']} times")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
