"""Subcommand ``exceedance`` (registered by :mod:`orchestrator.cli.main`)."""

from __future__ import annotations

import json
from pathlib import Path

from ..analysis.exceedance import EXCEEDANCE_METHODS
from .main import InputError, _Formatter

__all__ = ["register"]


def _cmd_exceedance(args) -> int:
    from ..analysis.exceedance import small_exceedance
    from ..io.results import ResultFileError, check_result_file

    try:
        check_result_file(args.file, "PDEM.h5", statistics=True)
    except ResultFileError as exc:
        raise InputError(str(exc)) from None
    levels = None
    if args.level:
        try:
            levels = [float(v) for v in args.level.split(",") if v.strip()]
        except ValueError:
            raise InputError(f"--level must be comma-separated numbers, got {args.level!r}") \
                from None
    out = small_exceedance(args.file, args.channel, levels, method=args.method,
                           n_samples=args.samples, seed=args.seed)
    unit = out["unit"]
    print(f"{out['channel']} in {out['file']} ({out['n_runs']} engine runs): "
          f"P(max over the passage of |X| > level), {out['estimates'][0]['method']}")
    for e in out["estimates"]:
        print(f"  level {e['level']:g} {unit}: P = {e['probability']:.4g}  "
              f"95 % interval [{e['low']:.4g}, {e['high']:.4g}]  "
              f"(c.o.v. {e['cov']:.2%}, {e['n_samples']} path evaluations)")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
        print(f"wrote {args.json}")
    return 0


def register(sub) -> None:
    """Add ``exceedance`` to the ``trainbridge`` parser."""
    p = sub.add_parser(
        "exceedance", help="small exceedance probabilities of a channel, with a 95 %% interval",
        formatter_class=_Formatter,
        description="P(max over the passage of |X| > level) of a recorded channel of a PDEM "
                    "result file of the random-function points, from the file alone (no "
                    "engine run): importance sampling of the first excursion on the exact "
                    "Gaussian paths of the points (Au & Beck 2001), resolving 1e-5 and below "
                    "with a few thousand path evaluations; --method paths is the plain Monte "
                    "Carlo of the same paths. Refused (exit 2, with the reason): an SHF or MCS "
                    "file, a model not linear in the irregularity (Hertz contact), a derived "
                    "index.",
        epilog="Examples:\n"
               "  trainbridge exceedance results/pdem.h5 --channel bridge.span1.mid.az "
               "--level 0.4\n"
               "  trainbridge exceedance results/pdem.h5 --channel car1.body.az --json p.json")
    p.add_argument("file", metavar="PDEM.h5")
    p.add_argument("--channel", default="bridge.span1.mid.az", help="a recorded channel")
    p.add_argument("--level", default=None, metavar="A[,B...]",
                   help="thresholds in the channel's unit (default: its EN 1990 limits)")
    p.add_argument("--method", choices=list(EXCEEDANCE_METHODS), default="importance",
                   help="importance sampling of the first excursion, or plain paths")
    p.add_argument("--samples", type=int, default=2000, metavar="N",
                   help="path evaluations")
    p.add_argument("--seed", type=int, default=0, metavar="N")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the estimates")
    p.set_defaults(func=_cmd_exceedance)
