"""The reference of a small exceedance probability of a PDEM study's channel: plain Monte Carlo
of exact Gaussian paths of the stored random-function points, against importance sampling of
the first excursion (``trainbridge exceedance``) on the same file.

Run::

    python benchmarks/exceedance_reference.py PDEM.h5 --channel bridge.span1.mid.az \\
        --level 0.40 --paths 10000000 --json exceedance_reference.json

Both estimates use the channel's stored histories of the Θ points as the basis of the Gaussian
paths (:class:`pdem.tails.GaussianBasis`, float32): the reference draws ``--paths`` paths in
chunks of 20 000 fresh coefficients (:func:`pdem.tails.exceedance_by_paths`, its binomial
interval), the importance sampling ``--samples`` (:func:`pdem.tails.first_excursion_probability`).
The reference forms the paths only at the instants that can matter (``--margin``): an
instant and sign whose elementary event ``s X(t) > level`` has ``β_{t,s} = (level − s m(t)) /
‖d(t)‖`` above ``β_min + margin`` is left out, and the probability of all those left out together
is at most ``Σ Φ(−β)`` over them (the union bound), reported as ``excluded_bound``: the
reference probability over every instant lies in ``[p, p + excluded_bound]``. With the
default margin 2 on the default study's deck acceleration at 0.40 m/s² that keeps 222 of 11 956
events and bounds the rest by 9e-9, 0.07 % of the probability, and 10⁷ paths take a minute
instead of an hour.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import h5py
import numpy as np
from scipy.special import ndtr

from pdem.tails import GaussianBasis, exceedance_by_paths, first_excursion_probability


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("file", help="a PDEM result file of the random-function points")
    parser.add_argument("--channel", default="bridge.span1.mid.az")
    parser.add_argument("--level", type=float, required=True)
    parser.add_argument("--paths", type=int, default=10_000_000)
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--margin", type=float, default=2.0)
    parser.add_argument("--json", required=True)
    args = parser.parse_args(argv)
    with h5py.File(args.file, "r") as f:
        samples = f[f"channels/{args.channel}/samples"][()]
        p = f["probabilities"][()]
    basis = GaussianBasis({args.channel: samples}, p, dtype=np.float32)
    t0 = time.perf_counter()
    est = first_excursion_probability(basis, args.channel, args.level, args.samples,
                                      seed=args.seed)
    t1 = time.perf_counter()
    # the instants that can matter, and the union bound of the others
    mean = np.asarray(basis.mean[args.channel], dtype=float)
    sigma = np.sqrt(np.sum(np.asarray(basis.deviations[args.channel], dtype=float) ** 2, 0))
    live = sigma > 0  # an instant without randomness cannot exceed (the mean does not)
    beta = np.full((2, sigma.size), np.inf)
    beta[0, live] = (args.level - mean[live]) / sigma[live]
    beta[1, live] = (args.level + mean[live]) / sigma[live]
    keep_event = beta < beta.min() + args.margin
    keep = keep_event.any(axis=0)
    bound = float(np.sum(ndtr(-beta[:, ~keep])))
    reduced = GaussianBasis({args.channel: samples[:, keep]}, p, dtype=np.float32)
    ref = exceedance_by_paths(reduced, args.channel, args.level, args.paths, seed=args.seed + 1)
    t2 = time.perf_counter()
    out = {"file": args.file, "channel": args.channel, "level": args.level,
           "importance_sampling": {**asdict(est), "seconds": t1 - t0},
           "reference": {**asdict(ref), "seconds": t2 - t1, "instants_kept": int(keep.sum()),
                         "instants": int(keep.size), "excluded_bound": bound},
           "is_within_reference_interval": bool(ref.low <= est.probability
                                                 <= ref.high + bound)}
    Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
    print(json.dumps(out, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
