"""Quantiles of the maximum of a PDEM file against a Monte Carlo file that has not finished.

Run::

    python benchmarks/compare_running_maxima.py PDEM.h5 MCS.h5 --json out.json

An MCS checkpoints the maximum over the passage of every sample marked done
(``channels/<name>/running/maxima``); this compares the PDEM file's estimate of the 50 / 90 /
99 % quantiles (its closure paths, else its points with their probabilities) with those samples'
quantiles and their 95 % percentile-bootstrap half-widths, as ``trainbridge compare`` does for a
finished file, with the 1 % target of the indices' tails (or the half-width, the larger); the
points' own maxima are shown beside. The MCS file may be read while it runs
(``HDF5_USE_FILE_LOCKING=FALSE``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np


def main(argv=None) -> int:
    os.environ.setdefault("HDF5_USE_FILE_LOCKING", "FALSE")
    import h5py

    from pdem.extremes import bootstrap_quantiles, weighted_quantiles

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("pdem")
    parser.add_argument("mcs")
    parser.add_argument("--json", required=True)
    parser.add_argument("--tolerance", type=float, default=0.01)
    args = parser.parse_args(argv)
    q = np.array([0.5, 0.9, 0.99])
    rows = {}
    with h5py.File(args.pdem, "r") as a, h5py.File(args.mcs, "r") as b:
        done = b["done"][()]
        p = a["probabilities"][()]
        print(f"MCS samples done: {int(done.sum())}")
        for name in a["channels"]:
            g = a[f"channels/{name}/extreme"]
            if "closure_maxima" in g:
                w = g["closure_maxima"][()]
                est = weighted_quantiles(w, np.full(w.size, 1.0 / w.size), q)
            else:
                est = weighted_quantiles(g["maxima"][()], p, q)
            own = weighted_quantiles(g["maxima"][()], p, q)
            m = b[f"channels/{name}/running/maxima"][()][done]
            ref, lo, hi = bootstrap_quantiles(m, q, n_boot=400)
            dev, half = est / ref - 1, (hi - lo) / 2 / ref
            ok = np.abs(dev) <= np.maximum(args.tolerance, half)
            rows[name] = {"estimator": str(g.attrs.get("estimator", "")),
                          "deviation": dev.tolist(), "half_width": half.tolist(),
                          "points_own_deviation": (own / ref - 1).tolist(),
                          "within": ok.tolist(), "reference": ref.tolist()}
            print(f"{name:30s} " + "  ".join(f"{d:+6.2%}({h:.2%}){'' if o else ' !'}"
                                            for d, h, o in zip(dev, half, ok))
                  + "   points' own: " + " ".join(f"{d:+6.2%}" for d in own / ref - 1))
    with open(args.json, "w") as fh:
        json.dump({"n_mcs": int(done.sum()), "quantiles": q.tolist(), "rows": rows}, fh,
                  indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
