"""Subcommands ``pdem``, ``mcs``, ``compare`` and ``plot`` (registered by :mod:`orchestrator.cli.main`)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ..analysis.plan import DEFAULT_CHANNELS, DEFAULT_POINTS, DEFAULT_SAMPLES, \
    EXTREME_ESTIMATORS, KEEP_ALL_UP_TO, KEEP_BEYOND, MAX_BATCH, StochasticSettings
from ..config.study import IRREGULARITY_CASES
from ..engines.registry import ENGINES
from .main import InputError, _Formatter, add_study_arguments, study_from_args

__all__ = ["register", "add_executor_arguments"]


def _usable_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _study(args):
    return study_from_args(args, {
        "train.speed_kmh": args.speed, "track.irregularity": args.irregularity,
        "run.dt": args.dt, "engine.fmu_dir": args.fmu_dir, "output.precision": args.precision})


def _settings(args):
    channels = tuple(c.strip() for c in args.channels.split(",") if c.strip()) \
        if args.channels else StochasticSettings.channels
    extra = {k: getattr(args, k) for k in ("keep_samples", "extreme", "closure_paths",
                                           "parameter_points", "parameter_point_set")
             if getattr(args, k, None) is not None}
    return StochasticSettings(channels=channels, n_grid=args.grid, pdf_every=args.pdf_every,
                              batch_size=args.batch_size, fmu_dir=args.fmu_dir, **extra)


def _report(outcome, method: str) -> int:
    print(f"{method}: {outcome.computed} of {outcome.n_samples} samples computed in this run "
          f"({outcome.samples_wall_time:.1f} s), statistics {outcome.statistics_wall_time:.1f} s")
    print(f"wrote {outcome.path}")
    for fig in outcome.figures:
        print(f"wrote {fig}")
    return 0


def _run_stochastic(args, method: str) -> int:
    from pdem.study import SampleFailureError

    from ..io.results import ResultFileError
    from ..analysis.stochastic import run_mcs, run_pdem

    if not str(args.out).endswith((".h5", ".hdf5")):
        raise InputError(f"--out must be an HDF5 file name ending in .h5, got {args.out}")
    study = _study(args)
    common = dict(out=args.out, engine=args.engine, workers=args.workers,
                  scheduler=args.scheduler, figures=args.figures, settings=_settings(args),
                  overwrite=args.overwrite, progress=not args.quiet)
    try:
        if method == "pdem":
            outcome = run_pdem(study, n_points=args.points, point_set_name=args.point_set,
                               seed=args.seed, **common)
        else:
            outcome = run_mcs(study, n_samples=args.samples, seed=args.seed, **common)
    except ResultFileError as exc:
        raise InputError(f"--out: {exc}") from None
    except SampleFailureError as exc:
        print(f"trainbridge {method}: {exc}", flush=True)
        print(f"the other samples are in {args.out}; rerun the same command to retry the "
              "failed ones")
        return 1
    return _report(outcome, method)


def _cmd_pdem(args) -> int:
    return _run_stochastic(args, "pdem")


def _cmd_mcs(args) -> int:
    return _run_stochastic(args, "mcs")


def _cmd_pem(args) -> int:
    from ..analysis.pem import run_pem

    if not str(args.out).endswith((".h5", ".hdf5")):
        raise InputError(f"--out must be an HDF5 file name ending in .h5, got {args.out}")
    study = _study(args)
    channels = tuple(c.strip() for c in args.channels.split(",") if c.strip()) \
        if args.channels else None
    options = {k: getattr(args, k) for k in ("parameter_points", "parameter_point_set", "seed")
               if getattr(args, k, None) is not None}
    outcome = run_pem(study, out=args.out, n_wavenumbers=args.wavenumbers, channels=channels,
                      progress=not args.quiet, overwrite=args.overwrite, **options)
    runs = f" for each of {outcome.n_parameter_points} parameter points" \
        if outcome.n_parameter_points else ""
    print(f"pem: {outcome.n_wavenumbers} wavenumbers per field, {outcome.n_columns} columns"
          f"{runs} in {outcome.wall_time:.1f} s")
    print(f"wrote {outcome.path}")
    return 0


def _cmd_compare(args) -> int:
    from ..io.results import ResultFileError
    from ..analysis.compare import compare_results

    from ..io.results import check_result_file

    try:
        for p, label in ((args.pdem, "PDEM.h5"), (args.mcs, "MCS.h5")):
            if "method" not in check_result_file(p, label, statistics=True):
                raise ResultFileError(f"{label} {p} is a single run, not a PDEM or MCS study")
        summary = compare_results(args.pdem, args.mcs)
    except ResultFileError as exc:
        raise InputError(str(exc)) from None
    width = max(len(n) for n in summary["channels"])
    ea, eb = summary["engines"]
    print(f"{summary['result_method']} {args.pdem} ({ea} engine) against "
          f"{summary['reference_method']} {args.mcs} ({eb} engine): max over the passage of "
          "|result - reference|, in % of the reference's peak")
    if summary["engine_note"]:
        print(f"note: {summary['engine_note']}")
    print(f"{'channel':<{width}}  {'mean dev.':>10}  {'std dev.':>10}")
    for name, row in summary["channels"].items():
        print(f"{name:<{width}}  {row['mean_deviation']:>10.3%}  {row['std_deviation']:>10.3%}")
    ra, rb = summary["result_method"], summary["reference_method"]
    if summary["maxima"]:
        qs = next(iter(summary["maxima"].values()))["quantiles"]
        print(f"maximum over the passage, quantiles {' / '.join(f'{q:.0%}' for q in qs)}: "
              "result against reference, deviation (tolerance: 2 % or the reference's 95 % "
              "bootstrap half-width, the larger)")
        for name, row in summary["maxima"].items():
            cells = "  ".join(f"{d:+7.2%} ({t:.2%}){'' if ok else ' !'}" for d, t, ok in
                              zip(row["deviation"], row["tolerance"], row["within"]))
            print(f"{name:<{width}}  {cells}   [{row['estimators'][0]}]")
    if summary.get("exceedance"):
        print("exceedance probabilities P(max > limit): result [its 95 % interval] against "
              "reference [its 95 % interval]; ! = the result outside the reference's interval")
        for name, rows in summary["exceedance"].items():
            for r in rows:
                a, b = r["result"], r["reference"]
                print(f"{name:<{width}}  > {r['limit']:<9.4g} {a['probability']:.3g} "
                      f"[{a['ci95'][0]:.2g}, {a['ci95'][1]:.2g}]  against {b['probability']:.3g} "
                      f"[{b['ci95'][0]:.2g}, {b['ci95'][1]:.2g}] ({b['beyond']} of {b['n']})"
                      f"{'' if r['within'] else ' !'}  {r['label']}")
    print(f"wall time: {ra} {summary['wall_time_pdem']:.1f} s, {rb} "
          f"{summary['wall_time_mcs']:.1f} s, ratio {rb}/{ra} {summary['wall_time_ratio']:.2f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(summary, indent=2))
        print(f"wrote {args.json}")
    return 0


def _cmd_plot(args) -> int:
    import h5py

    from ..report.figures import plot_stochastic

    from ..io.results import ResultFileError, check_result_file
    from ..analysis.stochastic import check_figure_folder

    path = Path(args.file)
    check_figure_folder(args.out, "--out")
    try:
        check_result_file(path, "FILE.h5", statistics=True)
        if args.mcs is not None:
            check_result_file(args.mcs, "--mcs", statistics=True)
    except ResultFileError as exc:
        raise InputError(str(exc)) from None
    with h5py.File(path, "r") as f:
        stochastic = "probabilities" in f
    if stochastic:
        figures = plot_stochastic(path, args.out, mcs=args.mcs)
    else:
        import tomllib

        from ..report.plots import plot_run
        from ..io.results import read_result

        result = read_result(path)
        study = tomllib.loads(str(result["attrs"].get("study", "")))
        bridge = study.get("bridge", {})
        n_spans = int(bridge.get("n_spans", 3))
        figures = plot_run(result, args.out, n_spans=n_spans,
                           bridge_length=n_spans * float(bridge.get("span_length", 32.0)))
    for fig in figures:
        print(f"wrote {fig}")
    return 0


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers N`` or ``--scheduler ADDR``: where the samples run."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=_usable_cpus(), metavar="N",
                       help="local worker processes, each building its model once (default: "
                            "the usable CPUs); 1 runs in-process")
    where.add_argument("--scheduler", default=None, metavar="ADDR",
                       help="dask.distributed scheduler address, e.g. tcp://10.0.0.5:8786")


def _add_run_arguments(p: argparse.ArgumentParser) -> None:
    add_study_arguments(p)
    p.add_argument("--engine", choices=list(ENGINES), default=None,
                   help="engine (default: the study's, cosim)")
    add_executor_arguments(p)
    p.add_argument("--speed", type=float, default=None, metavar="KMH",
                   help="train speed [km/h] (default: the study's, 240)")
    p.add_argument("--irregularity", choices=[c for c in IRREGULARITY_CASES if c != "none"],
                   default=None, help="rail irregularity case (default: the study's, vertical)")
    p.add_argument("--dt", type=float, default=None, metavar="S", help="time step [s]")
    p.add_argument("--fmu-dir", default=None, metavar="DIR",
                   help="directory with Vehicle.fmu and Bridge.fmu (default: build cache)")
    p.add_argument("--channels", default=None, metavar="LIST",
                   help="comma-separated channel names or patterns treated as random "
                        f"(default: {','.join(StochasticSettings.channels)})")
    p.add_argument("--grid", type=int, default=StochasticSettings.n_grid, metavar="N",
                   help="GPDEE grid nodes per channel (also the extreme-value grid)")
    p.add_argument("--pdf-every", type=int, default=StochasticSettings.pdf_every, metavar="K",
                   help="store the density at every K-th time step (solved at every step)")
    p.add_argument("--batch-size", type=int, default=None, metavar="N",
                   help="samples per task (default: 1 for an engine that runs one sample at a "
                        f"time, up to {MAX_BATCH} for one that integrates samples together)")
    p.add_argument("--precision", type=int, choices=[32, 64], default=None, metavar="BITS",
                   help="bits of the stored sample histories, 32 or 64 (default: the study's "
                        "output.precision, 32); statistics are accumulated in float64 either way")
    p.add_argument("--out", required=True, metavar="FILE.h5",
                   help="result file; rerunning the same command resumes it")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --out instead of resuming it")
    p.add_argument("--figures", default=None, metavar="DIR", help="also write figures here")


def _add_parameter_point_arguments(p) -> None:
    from ..analysis.parameters import DEFAULT_PARAMETER_POINTS, PARAMETER_POINT_SETS

    p.add_argument("--parameter-points", type=int, default=None, metavar="K",
                   help="with [random.parameters]: parameter points K, each run with every "
                        "irregularity point (default: the study's [random] "
                        f"parameter_points, else {DEFAULT_PARAMETER_POINTS}; on a smooth rail "
                        "--points)")
    p.add_argument("--parameter-point-set", default=None, choices=list(PARAMETER_POINT_SETS),
                   help="their point set (default: the study's [random] "
                        "parameter_point_set, else grid for one random parameter, sobol for "
                        "more)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``pdem``, ``mcs``, ``compare``, ``plot`` to the ``trainbridge`` parser."""
    from pdem.points import POINT_SETS

    p = sub.add_parser(
        "pdem", help="PDEM analysis: representative points, GPDEE, densities, moments",
        formatter_class=_Formatter,
        description="Probability density evolution: the study's irregularity model is sampled "
                    "at representative points, each sample is run through the engine, and the "
                    "GPDEE gives the density, mean, std and the extreme-value distribution "
                    "(with the EN 1990 limits' exceedance probabilities) of every channel. "
                    "Samples are written as they finish; rerunning the same command resumes.",
        epilog="Examples:\n"
               "  trainbridge pdem --out results/pdem.h5 --figures results/figures\n"
               "  trainbridge pdem --points 100 --point-set sobol --seed 3 --workers 2 "
               "--out sobol.h5\n"
               "  trainbridge pdem --engine monolithic --speed 300 --out p300.h5\n"
               "  trainbridge pdem --config study.toml --scheduler tcp://10.0.0.5:8786 "
               "--out cluster.h5")
    _add_run_arguments(p)
    p.add_argument("--points", type=int, default=None, metavar="N",
                   help=f"number of representative points (default: {DEFAULT_POINTS}; theta: "
                        "2 N_total + 1, and fewer are refused: they lose the exact moments)")
    p.add_argument("--point-set", default=None, choices=sorted([*POINT_SETS, "theta"]),
                   help="point set (default: gp, the paper's, for representation = 'shf'; "
                        "theta, the random-function points, for 'random-function')")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of randomised point sets (sobol, gf, mc)")
    p.add_argument("--extreme", default=None, choices=list(EXTREME_ESTIMATORS),
                   help="estimator of the maximum over the passage: the points' own maxima, "
                        "the Gaussian closure (Gaussian paths with the points' covariance; "
                        "exact for a linear model), or control-variate (Hertz contact: the "
                        "samples corrected by the linearised-contact companion; needs points "
                        "of the distribution, e.g. --point-set sobol); auto: the closure for "
                        "the random-function representation (default), control-variate where "
                        "it applies")
    p.add_argument("--closure-paths", type=int, default=None, metavar="N",
                   help=f"Gaussian paths of the closure (default "
                        f"{StochasticSettings.closure_paths})")
    _add_parameter_point_arguments(p)
    p.set_defaults(func=_cmd_pdem)

    p = sub.add_parser(
        "mcs", help="Monte Carlo simulation with the same model",
        formatter_class=_Formatter,
        description="Monte Carlo: independent uniform points (block-seeded, reproducible on any "
                    "number of workers), probabilities 1/n; moments and extreme values of every "
                    "channel. Resumable like pdem.",
        epilog="Examples:\n"
               "  trainbridge mcs --samples 5000 --seed 1 --workers 2 --out results/mcs.h5\n"
               "  trainbridge mcs --samples 500 --engine monolithic --out mcs500.h5 "
               "--figures figs/\n"
               "  trainbridge mcs --samples 20000 --keep-samples 5000 --engine monolithic "
               "--out mcs20k.h5")
    _add_run_arguments(p)
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES, metavar="N",
                   help="number of samples")
    p.add_argument("--keep-samples", type=int, default=None, metavar="K",
                   help="store the histories of the first K samples only (default: all up to "
                        f"{KEEP_ALL_UP_TO}, else the first {KEEP_BEYOND}, 0.33 MB each in the "
                        "paper's case); moments, maxima and histograms "
                        "use every sample")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="root seed of the samples")
    p.add_argument("--extreme", default=None, choices=["auto", "samples", "control-variate"],
                   help="estimator of the maximum over the passage: the samples' own maxima, or "
                        "(Hertz contact) control-variate, the samples corrected by the "
                        "linearised-contact companion on the same and --closure-paths more "
                        "points (2 N_total + 2 linear runs); auto: control-variate where it "
                        "applies (default)")
    p.add_argument("--closure-paths", type=int, default=None, metavar="N",
                   help=f"extra points of the linear companion under control-variate (default "
                        f"{StochasticSettings.closure_paths})")
    p.set_defaults(func=_cmd_mcs)

    p = sub.add_parser(
        "pem", help="exact mean and std by pseudo-excitation (the reference for compare)",
        formatter_class=_Formatter,
        description="Pseudo-excitation method: the model is linear in the irregularity, so the "
                    "mean is the smooth-rail run and Var y(t) = sum_k G(W_k) dW |y_k(t)|^2, "
                    "y_k the response to the pseudo-irregularity Phi(x) exp(i W_k x) (cosine and "
                    "sine as two columns of one monolithic batch; midpoints of the band's cells, "
                    "[track] wavenumber_spacing, log-linear by default; "
                    "independent fields add). Writes the pdem layout with mean and std per "
                    "channel and method = 'pem'.",
        epilog="Examples:\n"
               "  trainbridge pem --out results/pem.h5\n"
               "  trainbridge pem --wavenumbers 300 --speed 300 --out pem300.h5\n"
               "  trainbridge compare results/pdem.h5 results/pem.h5")
    add_study_arguments(p)
    p.add_argument("--wavenumbers", type=int, default=None, metavar="N",
                   help="wavenumbers per field (default: the study's [track] wavenumbers)")
    p.add_argument("--speed", type=float, default=None, metavar="KMH",
                   help="train speed [km/h] (default: the study's, 240)")
    p.add_argument("--irregularity", choices=[c for c in IRREGULARITY_CASES if c != "none"],
                   default=None, help="rail irregularity case (default: the study's, vertical)")
    p.add_argument("--dt", type=float, default=None, metavar="S", help="time step [s]")
    p.add_argument("--channels", default=None, metavar="LIST",
                   help="comma-separated channel names or patterns (default: "
                        f"{','.join(DEFAULT_CHANNELS)})")
    p.add_argument("--out", required=True, metavar="FILE.h5",
                   help="result file (an earlier PEM result there is replaced)")
    p.add_argument("--overwrite", action="store_true",
                   help="also replace a PDEM/MCS study or a foreign file at --out")
    _add_parameter_point_arguments(p)
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of randomised parameter point sets (sobol, gf, mc)")
    p.set_defaults(func=_cmd_pem, fmu_dir=None, precision=None)

    p = sub.add_parser(
        "compare", help="deviations of mean and std curves of a result from a reference",
        formatter_class=_Formatter,
        description="For every channel in both files: max_t |a - b| / max_t |b| of the mean and "
                    "of the std curve (b = REFERENCE: a pem file for the exact moments, or an "
                    "mcs file), and the wall-time ratio reference/result (root attribute "
                    "wall_time). Refused (exit 2): files of different studies (the differing "
                    "setting is named; the irregularity's representation, the engine and the "
                    "recorded channels may differ) and two files of the same method.",
        epilog="Examples:\n  trainbridge compare results/pdem.h5 results/pem.h5\n"
               "  trainbridge compare results/pdem.h5 results/mcs.h5 --json results/compare.json")
    p.add_argument("pdem", metavar="RESULT.h5")
    p.add_argument("mcs", metavar="REFERENCE.h5")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the table as JSON")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "plot", help="figures from a result file",
        formatter_class=_Formatter,
        description="Figures of a result file: for PDEM/MCS files the density surface, "
                    "contours, mean and std against the train-front position (Figs. 4-6), "
                    "densities at chosen instants (Fig. 8) and the extreme-value density with "
                    "the EN 1990 limits; for a single run its time histories.",
        epilog="Examples:\n  trainbridge plot results/pdem.h5 --out results/figures\n"
               "  trainbridge plot results/pdem.h5 --mcs results/mcs.h5 --out figs/")
    p.add_argument("file", metavar="FILE.h5")
    p.add_argument("--mcs", default=None, metavar="MCS.h5",
                   help="overlay this Monte Carlo file's mean and std")
    p.add_argument("--out", default="figures", metavar="DIR", help="output directory")
    p.set_defaults(func=_cmd_plot)
