"""Which co-simulation coupling reproduces the monolithic solve: the table of ``docs/coupling.md``.

Run::

    python benchmarks/coupling.py [--fmu-dir DIR] [--json coupling.json]

For the default study (8 ICE-3 cars at 240 km/h over three 32 m spans, the bridge in its default
modal basis), each coupling algorithm of :data:`orchestrator.coupling.algorithms.ALGORITHMS` runs the same
passage as the monolithic engine, which solves the coupled equations exactly every step. Reported:
the largest difference over the passage in % of the monolithic peak, for the span-1 mid-span
deflection and acceleration and the car-1 body acceleration, on a smooth rail and with one
vertical-profile sample (seed 5), and for Gauss–Seidel also at larger steps on a smooth rail (the
irregularity band forbids steps above 1.5 ms at 240 km/h). The reference is computed with the
same step as the co-simulation, so the table shows the coupling error only.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

import numpy as np

from orchestrator.engines.cosim import CosimEngine
from orchestrator.coupling.interface import irregularity_sample
from orchestrator.engines.monolithic import MonolithicEngine
from orchestrator.config.study import load_study

logger = logging.getLogger(__name__)

#: Channels compared, in table order.
CHANNELS = ("bridge.span1.mid.z", "bridge.span1.mid.az", "car1.body.az")
#: (label, coupling, irregularity case, step [s]).
CASES = (
    ("smooth", "gauss-seidel", "none", 0.001),
    ("smooth", "jacobi", "none", 0.001),
    ("smooth", "iterative", "none", 0.001),
    ("vertical sample", "gauss-seidel", "vertical", 0.001),
    ("vertical sample", "jacobi", "vertical", 0.001),
    ("vertical sample", "iterative", "vertical", 0.001),
    ("smooth", "gauss-seidel", "none", 0.002),
    ("smooth", "gauss-seidel", "none", 0.005),
)


def _error_percent(result, reference, name: str) -> float:
    """Largest difference in % of the reference's peak."""
    ref = reference.channels[name]
    return float(100.0 * np.abs(result.channels[name] - ref).max() / np.abs(ref).max())


def measure(fmu_dir=None) -> list[dict]:
    """Run every case of :data:`CASES`.

    Parameters
    ----------
    fmu_dir : str, optional
        Directory with ``Vehicle.fmu`` and ``Bridge.fmu``; default the build cache.

    Returns
    -------
    list of dict
        One row per case: ``label``, ``coupling``, ``dt`` [s], ``errors`` (channel → % of peak),
        ``iterations_mean`` and the wall times of both runs [s].
    """
    rows = []
    references = {}
    for label, coupling, case, dt in CASES:
        study = load_study(overrides={"track.irregularity": case, "run.dt": dt,
                                      "output.channels": list(CHANNELS)})
        irregularity = irregularity_sample(study, seed=5)
        key = (case, dt)
        if key not in references:
            references[key] = MonolithicEngine(study).run(irregularity)
        engine = CosimEngine(study, fmu_dir=fmu_dir, coupling=coupling)
        try:
            result = engine.run(irregularity)
        finally:
            engine.close()
        reference = references[key]
        row = {"label": label, "coupling": coupling, "dt": study.run.dt,
               "errors": {c: _error_percent(result, reference, c) for c in CHANNELS},
               "iterations_mean": result.meta["iterations_mean"],
               "cosim_wall_time": result.wall_time, "monolithic_wall_time": reference.wall_time}
        logger.info("%s", row)
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    lines = ["| rail | coupling | step | deflection | acceleration | car-body acceleration "
             "| iterations per step |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        e = r["errors"]
        lines.append(f"| {r['label']} | {r['coupling']} | {1e3 * r['dt']:g} ms "
                     f"| {e[CHANNELS[0]]:.2g} % | {e[CHANNELS[1]]:.2g} % | {e[CHANNELS[2]]:.2g} % "
                     f"| {r['iterations_mean']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fmu-dir", default=None, help="directory with the built FMUs")
    parser.add_argument("--json", default=None, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    rows = measure(args.fmu_dir)
    sys.stdout.write(table(rows) + "\n")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
