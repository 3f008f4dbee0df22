"""Subcommands ``build``, ``modes``, ``run`` and ``export-ssp`` (registered by :mod:`orchestrator.cli.main`)."""

from __future__ import annotations

import argparse
import json

from ..config.study import IRREGULARITY_CASES
from ..coupling.algorithms import ALGORITHMS
from ..engines.registry import ENGINES
from ..errors import StudyError
from .main import InputError, _Formatter, add_study_arguments, study_from_args

__all__ = ["register"]


def _cmd_build(args) -> int:
    from .runner import build_fmus

    try:
        vehicle, bridge = build_fmus(out=args.out, n_contacts=args.n_contacts, native=args.native,
                                     fmi=args.fmi)
    except StudyError:  # names a parameter: main() turns it into the flag
        raise
    except ValueError as exc:
        raise InputError(str(exc)) from None
    print(f"wrote {vehicle}")
    if args.native:
        from fmus.native import NATIVE_VEHICLE_FMU

        print(f"wrote {vehicle.parent / NATIVE_VEHICLE_FMU}")
    print(f"wrote {bridge}")
    if args.native:
        from fmus.native_bridge import NATIVE_BRIDGE_FMU

        print(f"wrote {bridge.parent / NATIVE_BRIDGE_FMU}")
    return 0


def _cmd_modes(args) -> int:
    from .runner import modes_report

    study = study_from_args(args)
    try:
        report = modes_report(study)
    except ImportError as exc:
        raise RuntimeError(f"the eigen-analysis fmus.modes.report is not available ({exc})") \
            from None
    if args.json:
        print(json.dumps(report, indent=2, default=float))
    else:
        _print_modes(report)
    return 0


def _print_modes(report: dict) -> None:
    """The modes report as two tables: the spans by mode type, each car type's 15 modes."""
    b = report["bridge"]
    print(f"bridge: {b['n_spans']} simply supported spans of {b['span_length_m']:g} m "
          f"(the paper quotes {b['paper_first_vertical_hz']} Hz for the first vertical mode)")
    print(f"  {'type':<10} {'n':>2} {'FE [Hz]':>10} {'closed form [Hz]':>17}")
    for kind, modes in b["modes"].items():
        for m in modes:
            print(f"  {kind:<10} {m['n']:>2} {m['frequency_hz']:>10.3f} "
                  f"{m['closed_form_hz']:>17.3f}")
    for group in report["cars"]:
        cars = ", ".join(str(c) for c in group["cars"])
        print(f"car(s) {cars}, on a rigid track:")
        print(f"  {'f [Hz]':>8} {'zeta':>6}  type")
        for m in group["modes"]:
            print(f"  {m['frequency_hz']:>8.3f} {m['damping_ratio']:>6.2f}  {m['type']}")


def _cmd_run(args) -> int:
    from tqdm import tqdm

    from ..coupling.layout import time_grid
    from .runner import run_once

    if not str(args.out).endswith((".h5", ".hdf5")):
        raise InputError(f"--out must be an HDF5 file name ending in .h5, got {args.out}")
    study = study_from_args(args, {
        "engine.name": args.engine, "coupling.name": args.coupling,
        "train.speed_kmh": args.speed, "track.irregularity": args.irregularity,
        "track.seed": args.seed, "run.dt": args.dt, "engine.fmu_dir": args.fmu_dir,
        "engine.vehicle_fmu": args.vehicle_fmu, "engine.bridge_fmu": args.bridge_fmu})
    grid = time_grid(study)
    # disable=None: a bar on a terminal only, not in a redirected log
    with tqdm(total=grid.n_steps, unit="step", desc="run",
              disable=True if args.quiet else None, mininterval=0.5) as bar:
        def progress(done: int) -> None:
            bar.update(done - bar.n)

        outcome = run_once(study, out=args.out, plot_dir=args.plot_dir, progress=progress,
                           overwrite=args.overwrite)
    r = outcome.result
    print(f"engine {r.meta.get('engine')}, coupling {r.meta.get('coupling')}, "
          f"{grid.n_steps} steps of {grid.h:g} s, wall time {r.wall_time:.1f} s")
    print(f"wrote {outcome.path}")
    for fig in outcome.figures:
        print(f"wrote {fig}")
    return 0


def _cmd_export_ssp(args) -> int:
    from ..fmi.ssp import export_ssp

    if not str(args.out).endswith(".ssp"):
        raise InputError(f"--out must be a file name ending in .ssp, got {args.out}")
    study = study_from_args(args, {"train.speed_kmh": args.speed, "run.dt": args.dt,
                                   "engine.fmu_dir": args.fmu_dir,
                                   "engine.vehicle_fmu": args.vehicle_fmu,
                                   "engine.bridge_fmu": args.bridge_fmu,
                                   "engine.fmi": args.fmi,
                                   "track.irregularity": "none"})
    path = export_ssp(study, args.out)
    print(f"wrote {path}")
    return 0


def _add_bridge_fmu_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bridge-fmu", choices=["auto", "native", "python"], default=None,
                   help="bridge FMU: the C BridgeNative.fmu, the pythonfmu Bridge.fmu, or auto = "
                        "native where it was built (default: the study's engine.bridge_fmu)")


def _add_vehicle_fmu_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicle-fmu", choices=["auto", "native", "python"], default=None,
                   help="vehicle FMU of the cars: the C VehicleNative.fmu, the pythonfmu "
                        "Vehicle.fmu, or auto = native where it was built (default: the "
                        "study's engine.vehicle_fmu)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``build``, ``modes``, ``run``, ``export-ssp`` to the ``trainbridge`` parser."""
    p = sub.add_parser(
        "build", help="build Vehicle.fmu and Bridge.fmu", formatter_class=_Formatter,
        description="Build the two FMUs (FMI 2.0 co-simulation, pythonfmu; --fmi 3: FMI 3.0 "
                    "co-simulation, pythonfmu3); with --native also "
                    "VehicleNative.fmu and BridgeNative.fmu, the vehicle and bridge in C (no "
                    "Python at run time; of the --fmi version), compiled with CMake and the "
                    "system C and C++ compilers through FMPy's source-FMU build.",
        epilog="Examples:\n  trainbridge build --out fmus_out --contacts 32\n"
               "  trainbridge build --native --out fmus_out\n"
               "  trainbridge build --fmi 3 --out fmus3_out\n"
               "  trainbridge build --native --fmi 3 --out fmus3_out")
    p.add_argument("--out", default=".", metavar="DIR", help="output directory")
    p.add_argument("--contacts", dest="n_contacts", type=int, default=32, metavar="N",
                   help="contact slots of Bridge.fmu (>= 4 x number of cars)")
    p.add_argument("--native", action="store_true",
                   help="also compile VehicleNative.fmu and BridgeNative.fmu (C; need cmake, a C "
                        "and C++ compiler and the Eigen headers)")
    p.add_argument("--fmi", type=int, choices=[2, 3], default=2,
                   help="FMI version: 2 (pythonfmu) or 3 (FMI 3.0 Co-Simulation, pythonfmu3)")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser(
        "modes", help="natural frequencies of the bridge spans and of a car",
        formatter_class=_Formatter,
        description="Eigen-analysis of the study's bridge spans and cars.",
        epilog="Example:\n  trainbridge modes --json > modes.json")
    add_study_arguments(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_cmd_modes)

    p = sub.add_parser(
        "run", help="one deterministic run (smooth rail or one irregularity sample)",
        formatter_class=_Formatter,
        description="One train passage over the bridge. The result file holds the channels of "
                    "the study's [output] patterns (e.g. bridge.span2.mid.az, car1.body.az, "
                    "car1.wheelset1.Fz) against time and train-front position.",
        epilog="Examples:\n"
               "  trainbridge run --out run.h5 --plot figs/\n"
               "  trainbridge run --irregularity none --coupling jacobi --speed 300 --out j.h5\n"
               "  trainbridge run --config study.toml --seed 7 --out sample7.h5")
    add_study_arguments(p)
    p.add_argument("--engine", choices=list(ENGINES), default=None,
                   help="engine (default: the study's, cosim)")
    p.add_argument("--coupling", default=None, metavar="NAME",
                   help=f"co-simulation coupling: {', '.join(ALGORITHMS)} (default: the "
                        "study's, gauss-seidel)")
    p.add_argument("--speed", type=float, default=None, metavar="KMH",
                   help="train speed [km/h] (default: the study's, 240)")
    p.add_argument("--irregularity", choices=list(IRREGULARITY_CASES), default=None,
                   help="rail irregularity case (default: the study's, vertical)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="irregularity sample seed (default: the study's)")
    p.add_argument("--dt", type=float, default=None, metavar="S", help="time step [s]")
    p.add_argument("--fmu-dir", default=None, metavar="DIR",
                   help="directory with Vehicle.fmu and Bridge.fmu (default: build cache)")
    _add_vehicle_fmu_argument(p)
    _add_bridge_fmu_argument(p)
    p.add_argument("--out", required=True, metavar="FILE.h5",
                   help="result file (an earlier single run there is replaced)")
    p.add_argument("--overwrite", action="store_true",
                   help="also replace a PDEM/MCS study or a foreign file at --out")
    p.add_argument("--plot", dest="plot_dir", default=None, metavar="DIR",
                   help="also write figures here")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "export-ssp", help="the smooth-rail coupled system as an SSP archive",
        formatter_class=_Formatter,
        description="Write the study's smooth-rail train-bridge system (parameters, car "
                    "positions, step) as an SSP 1.0 archive with both FMUs inside, for other FMI "
                    "masters (libcosim runs it with its fixed-step algorithm).",
        epilog="Example:\n  trainbridge export-ssp --speed 240 --out train_bridge.ssp\n"
               "  python -c \"from libcosimpy.CosimExecution import CosimExecution; "
               "CosimExecution.from_ssp_file('train_bridge.ssp')\"")
    add_study_arguments(p)
    p.add_argument("--speed", type=float, default=None, metavar="KMH", help="train speed [km/h]")
    p.add_argument("--dt", type=float, default=None, metavar="S", help="time step [s]")
    p.add_argument("--fmu-dir", default=None, metavar="DIR",
                   help="directory with Vehicle.fmu and Bridge.fmu (default: build cache)")
    _add_vehicle_fmu_argument(p)
    _add_bridge_fmu_argument(p)
    p.add_argument("--fmi", type=int, choices=[2, 3], default=None,
                   help="FMI version of the FMUs in the archive: 2 or 3 (FMI 3.0 Co-Simulation; "
                        "default: the study's engine.fmi)")
    p.add_argument("--out", required=True, metavar="FILE.ssp", help="the archive to write")
    p.set_defaults(func=_cmd_export_ssp)

