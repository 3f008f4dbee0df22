"""Subcommand ``sweep`` (registered by :mod:`orchestrator.cli.main`)."""

from __future__ import annotations

import argparse

from ..analysis.plan import DEFAULT_POINTS
from ..engines.registry import ENGINES
from .main import InputError, _Formatter, add_study_arguments, study_from_args
from .stochastic import add_executor_arguments

__all__ = ["register"]


def _cmd_sweep(args) -> int:
    from pdem.study import SampleFailureError

    from ..io.results import ResultFileError
    from ..analysis.sweep import parse_speeds, run_sweep

    study = study_from_args(args, {"run.dt": args.dt})
    speeds = parse_speeds(args.speeds)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    try:
        outcome = run_sweep(study, out_dir=args.out_dir, speeds_kmh=speeds, cases=cases,
                            n_points=args.points, point_set_name=args.point_set, seed=args.seed,
                            engine=args.engine, workers=args.workers, scheduler=args.scheduler,
                            json_path=args.json, figures=args.figures, progress=not args.quiet)
    except ResultFileError as exc:
        raise InputError(str(exc)) from None
    except SampleFailureError as exc:
        print(f"trainbridge sweep: {exc}")
        print(f"finished studies are in {args.out_dir}; rerun the same command to resume")
        return 1
    res = outcome.results
    names = list(next(iter(res["cases"].values())))
    for case, per in res["cases"].items():
        print(f"{case}: mean (std) of the maximum over the passage")
        print("  km/h  " + "  ".join(f"{n:>28}" for n in names))
        for j, v in enumerate(res["speeds_kmh"]):
            cells = [f"{per[n]['mean_of_max'][j]:>14.4g} ({per[n]['std_of_max'][j]:.3g})"
                     for n in names]
            print(f"  {v:>4g}  " + "  ".join(f"{c:>28}" for c in cells))
    crit = res["critical_speeds"]
    print(f"f1 = {crit['f1_hz']:.3f} Hz; resonance f1*d/i [km/h]: "
          + ", ".join(f"i={i}: {v:.0f}" for i, v in crit["resonance_kmh"].items())
          + "; cancellation 2*f1*L/(2i-1) [km/h]: "
          + ", ".join(f"i={i}: {v:.0f}" for i, v in crit["cancellation_kmh"].items()))
    print(f"wrote {len(outcome.files)} study files in {args.out_dir} "
          f"({outcome.wall_time:.0f} s)")
    if outcome.json_path is not None:
        print(f"wrote {outcome.json_path}")
    for fig in outcome.figures:
        print(f"wrote {fig}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` to the ``trainbridge`` parser."""
    from pdem.points import POINT_SETS

    p = sub.add_parser(
        "sweep", help="speed x irregularity-case study (the paper's Section 3.3)",
        formatter_class=_Formatter,
        description="For each speed and irregularity case a PDEM study (one result file each, "
                    "resumable); for each channel the mean and standard deviation of the "
                    "maximum absolute response over the passage, against speed, with the "
                    "resonance speeds f1*d/i and the span's cancellation speeds 2*f1*L/(2i-1) "
                    "the model predicts. Runs on the monolithic engine unless --engine cosim.",
        epilog="Examples:\n"
               "  trainbridge sweep --cases vertical --points 40 --json sweep.json "
               "--figures figs/\n"
               "  trainbridge sweep --speeds 270:330:5 --cases vertical --points 100 "
               "--out-dir fine/\n"
               "  trainbridge sweep --points 300 --workers 2 --json docs/sweep.json")
    add_study_arguments(p)
    p.add_argument("--speeds", default="60:420:30", metavar="START:STOP:STEP",
                   help="speeds [km/h], stop included, or a comma list")
    p.add_argument("--cases", default="vertical,cross-level,alignment,all", metavar="LIST",
                   help="comma-separated irregularity cases")
    p.add_argument("--points", type=int, default=None, metavar="N",
                   help="representative points per study (default: 2 N_total + 1 Θ points for "
                        f"the random-function representation, {DEFAULT_POINTS} for shf)")
    p.add_argument("--point-set", default=None, choices=sorted([*POINT_SETS, "theta"]),
                   help="point set (default: theta for random-function, gp, the paper's, for "
                        "shf)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of randomised point sets")
    p.add_argument("--engine", choices=list(ENGINES), default="monolithic",
                   help="engine of every study")
    add_executor_arguments(p)
    p.add_argument("--dt", type=float, default=None, metavar="S", help="time step [s]")
    p.add_argument("--out-dir", default="sweep", metavar="DIR",
                   help="directory of the per-study result files")
    p.add_argument("--json", default=None, metavar="FILE", help="write the summary here")
    p.add_argument("--figures", default=None, metavar="DIR", help="write the figures here")
    p.set_defaults(func=_cmd_sweep)
