"""Subcommands ``export`` and ``info`` (registered by :mod:`orchestrator.cli.main`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import StudyError
from .main import InputError, _Formatter

__all__ = ["register"]


def _existing(path: str) -> Path:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"result file {p} does not exist")
    return p


def _list(text: str | None) -> list[str] | None:
    return None if text is None else [c.strip() for c in text.split(",") if c.strip()]


def _cmd_export(args) -> int:
    from ..io.export import export_csv, export_mat, samples_by_default, samples_size

    path = _existing(args.file)
    channels = _list(args.channels)
    try:
        positions = None if args.positions is None else [float(v) for v in _list(args.positions)]
    except ValueError:
        raise InputError(f"--positions must be a comma list of train-front positions in m, "
                         f"got {args.positions!r}") from None
    if args.mat is not None and not str(args.mat).endswith(".mat"):
        raise InputError(f"--mat must be a file name ending in .mat, got {args.mat}")
    try:
        samples = args.samples or samples_by_default(path)
        n_values, size = samples_size(path, channels)
        if samples and n_values:
            print(f"sample histories: {n_values:,} values" + (
                f", about {size / 1e6:.3g} MB of CSV" if args.csv is not None else ""))
        elif n_values:
            print(f"sample histories not written ({n_values:,} values, about "
                  f"{size / 1e6:.3g} MB as CSV): add --samples to write them")
        if args.csv is not None:
            written = export_csv(path, args.csv, channels, positions, samples=samples)
            print(f"wrote {len(written)} CSV files to {args.csv}")
        else:
            print(f"wrote {export_mat(path, args.mat, channels, positions, samples=samples)}")
    except StudyError:  # names a parameter: main() turns it into the flag
        raise
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return 0


def _cmd_info(args) -> int:
    from ..io.export import result_info

    if args.versions:
        return _print_versions(args.json)
    if args.file is None:
        raise InputError("give a result file RESULT.h5, or --versions")
    info = result_info(_existing(args.file))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    st = info["study"]
    print(f"{info['path']}  ({info['size_bytes'] / 1e6:.1f} MB, trainbridge {info['version']})")
    print(f"method {info['method']}" + (f" ({info['point_set']})" if info["point_set"] else "")
          + f", engine {info['engine']}, coupling {info['coupling']}")
    print(f"study: {st['speed_kmh']} km/h, {len(st['cars'] or [])} cars, {st['n_spans']} x "
          f"{st['span_length']} m spans, irregularity {st['irregularity']} ({st['psd']})")
    print(f"samples {info['done']} of {info['n_samples']} done, {info['n_steps']} steps "
          f"({info['duration_s']:.3f} s)")
    parts = (("total", "wall_time"), ("samples", "samples_wall_time"),
             ("statistics", "statistics_wall_time"))
    print("wall time: " + ", ".join(f"{label} {info[key]:.1f} s" for label, key in parts
                                    if info[key] == info[key]))
    width = max((len(n) for n in info["channels"]), default=7)
    print(f"{len(info['channels'])} channels:")
    for name, ch in info["channels"].items():
        sets = ", ".join(f"{k} {'x'.join(map(str, s)) or 'scalar'}"
                         for k, s in ch["datasets"].items() if "/" not in k)
        print(f"  {name:<{width}}  [{ch['unit']}]  {sets}")
    return 0


def _print_versions(as_json: bool) -> int:
    from .versions import version_report

    report = version_report()
    if as_json:
        print(json.dumps(report, indent=2))
        return 0
    width = max(len(r["name"]) for r in report["packages"])
    print(f"trainbridge {report['trainbridge']}, Python {report['python']}, numpy's BLAS "
          f"{report['blas']}; known good: {report['constraints']}")
    print(f"  {'package':<{width}}  {'installed':>12}  {'known good':>12}")
    for r in report["packages"]:
        mark = "" if r["status"] == "ok" else f"  <- {r['status']}"
        print(f"  {r['name']:<{width}}  {r['installed'] or '-':>12}  "
              f"{r['known_good'] or '-':>12}{mark}")
    drift = [r["name"] for r in report["packages"] if r["status"] != "ok"]
    print(f"{len(drift)} package(s) differ from the versions last known good"
          + (f": {', '.join(drift)} (if a test fails, try pip install -c constraints.txt)"
             if drift else ""))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``export`` and ``info`` to the ``trainbridge`` parser."""
    p = sub.add_parser(
        "export", help="a result file as CSV files or one MATLAB .mat file",
        formatter_class=_Formatter,
        description="Moments, the densities at chosen train-front positions and the "
                    "extreme-value tables (limits, exceedance probabilities, the extreme "
                    "value's density) of the selected channels, and with --samples the time "
                    "histories of every sample (always for a single run). SI units, named in "
                    "every CSV header (e.g. 'car1.body.az_mean [m/s^2]') and in the MAT "
                    "structs' 'units' fields.",
        epilog="Examples:\n"
               "  trainbridge export results/pdem.h5 --csv results/csv\n"
               "  trainbridge export results/pdem.h5 --csv csv/ --samples --channels "
               "car1.body.az\n"
               "  trainbridge export results/pdem.h5 --mat results/pdem.mat "
               "--channels 'car1.body.*,bridge.span1.mid.az'\n"
               "  trainbridge export results/pdem.h5 --csv csv/ --positions 16,48,80")
    p.add_argument("file", metavar="RESULT.h5")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--csv", metavar="DIR", help="write CSV files into this directory")
    where.add_argument("--mat", metavar="FILE.mat", help="write one MATLAB file")
    p.add_argument("--channels", metavar="PATTERNS",
                   help="comma-separated channel names or patterns [default: every channel]")
    p.add_argument("--samples", action="store_true",
                   help="also write the sample histories of a PDEM/MCS file (35 MB of CSV a "
                        "channel in the paper's case; the size is printed first)")
    p.add_argument("--positions", metavar="METRES",
                   help="train-front positions of the exported densities [default: L/4, L/2, "
                        "3L/4 and L of the bridge length L]")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser(
        "info", help="what a result file holds: study, method, channels, sizes, wall times",
        formatter_class=_Formatter,
        description="Summary of a result file of any command; with --versions the installed "
                    "versions of trainbridge's dependencies beside the versions last known "
                    "good (constraints.txt), with every difference flagged.",
        epilog="Examples:\n  trainbridge info results/pdem.h5\n"
               "  trainbridge info results/pdem.h5 --json\n  trainbridge info --versions")
    p.add_argument("file", metavar="RESULT.h5", nargs="?", default=None)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--versions", action="store_true",
                   help="installed dependency versions against the known-good ones")
    p.set_defaults(func=_cmd_info)
