"""Benchmarks of the project, as a dict of named measurements written to JSON.

Run::

    python benchmarks/bench.py --json bench.json [--fmu-dir DIR] [--only cosim_us_per_step]

Measurements (add yours to :data:`MEASUREMENTS`: a name → function returning a dict of numbers):

``monolithic_us_per_step``
    µs per step of the monolithic engine (default case, vertical irregularity), one sample; and
    ``monolithic_batched_us_per_sample_step``: per sample and step with 300 samples integrated
    together (irregularity evaluation included).

``monolithic_hertz_us_per_sample_step``
    The batched cost per sample-step under ``[contact] model = "hertz"`` (100 samples, its step of
    0.25 ms), beside ``monolithic_rigid_us_per_sample_step_same_run`` (rigid, the same samples and
    batch, measured in the same call) and their ratio. Target ≤ 2.

``cosim_us_per_step``
    Wall-clock µs per macro step of the co-simulation on the default case (8 cars, 3 spans,
    smooth rail, Gauss–Seidel, 1 ms), stepping loop only (FMU extraction, instantiation and
    initialisation excluded). Also reported: where the time goes, per step, split into the
    vehicles' and the bridge's ``set``/``get``/``do_step`` calls (as seen by the master, FMU-side
    Python included) and the master's own work.

``cosim_native_us_per_step``
    The same with the 8 cars on the native (C) ``VehicleNative.fmu`` (``cosim_us_per_step`` keeps
    the pythonfmu ``Vehicle.fmu``; the bridge is the pythonfmu ``Bridge.fmu`` in both). Target ≤ 160
    µs per macro step.

``cosim_all_native_us_per_step``
    The same with every FMU native (the cars and ``BridgeNative.fmu``), measured in the same run
    as ``cosim_native_us_per_step`` (alternating, the better of two each), with its split and
    ``cosim_all_native_ratio`` = all-native ÷ native-vehicles. Target ratio ≤ 0.4.

``cosim_hertz_native_us_per_step``
    The native cars on Hertz contacts (``[contact] model = "hertz"``, whose step rule makes the
    macro step 0.25 ms: one Hertz step per FMU step; ``cosim_*_step_s``), the pythonfmu bridge, measured in the same
    run as ``cosim_native_us_per_step`` (alternating, the better of two), with
    ``cosim_hertz_native_ratio`` = Hertz ÷ rigid per macro step. Target ratio ≤ 1.3 (a
    simulated second takes 4 times as many steps).

``gpdee_fraction``
    GPDEE time of one channel (``bridge.span1.mid.az``, default study, 300 GP points, 201 nodes)
    ÷ the time of the 300 deterministic runs it follows. Target < 0.10. The runs' time is the
    co-simulation per-run time measured on 3 runs after a warm-up and multiplied by 300 (stated
    in ``gpdee_fraction_method``); the GPDEE input is the 300 samples of that channel computed
    with the monolithic engine, which shares the physics (so the rates that set the GPDEE's
    sub-step count). Beside it, the same solve with the NumPy stepper, and
    ``gpdee_compiled_over_numpy``, the compiled stepper's time ÷ NumPy's (``pdem/tvd.c``).

``pem_seconds``
    Wall time of ``trainbridge pem`` on the default study (``[track] wavenumbers`` per field, all
    pseudo-excitations in one monolithic batch, file written). Target ≤ 120 s on 2 cores.

``index_tail_seconds``
    The extra time of the derived indices' exact tails on the default study (car 1's 15
    indices on 20 000 Gaussian paths of their inputs at the 301 Θ points), beside
    ``pem_seconds_same_run`` measured in the same call and their ratio. Target ≤ 30 s where
    ``pem_seconds`` is about 25 s.

``speedup_2_workers``
    Wall time of 8 co-simulation samples of the default study with 1 worker (in-process) ÷ with
    2 (spawn pool through :func:`pdem.study.run_samples`, pool start-up included). Target ≥ 1.7.

``speedup_2_workers_32``
    The same on 32 samples, the way ``trainbridge pdem --workers 2`` runs them: a
    :class:`pdem.study.WorkerPool` started for the command (start-up included: processes,
    imports, each worker's FMU instances built once). Target ≥ 1.8.

``random_parameters_overhead``
    Wall time per co-simulation sample of the default study with the four random parameters
    of ``examples/random/random.toml`` (every sample has other values: the instances are reset
    and get them as start values) ÷ the same study without them, the same irregularity
    points, measured in one call alternating the two (median of each). Also the absolute
    seconds per sample and the Bridge FMU's initialisation (matrices and modes, which it
    computes at every initialisation) per sample. Target ≤ 1.10.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

logger = logging.getLogger("benchmarks")


def _cosim_system(fmu_dir, vehicle_fmu="python", bridge_fmu="python", contact="rigid"):
    from orchestrator.coupling.algorithms import make_algorithm
    from orchestrator.engines.cosim import CosimEngine
    from orchestrator.coupling.interface import WheelRailInterface
    from orchestrator.coupling.observers import Recorder
    from orchestrator.config.study import load_study

    study = load_study(overrides={"track.irregularity": "none", "engine.vehicle_fmu": vehicle_fmu,
                                  "engine.bridge_fmu": bridge_fmu, "contact.model": contact})
    engine = CosimEngine(study, fmu_dir=fmu_dir)
    system = engine.system

    def fresh_algorithm():
        system.initialize(engine.grid)
        interface = WheelRailInterface(engine.layout, engine.grid, None,
                                       system.wheelset_mass, system.wheelset_inertia)
        alg = make_algorithm(study.coupling.name, system, interface,
                             (Recorder(engine.channels),))
        alg.start()
        return alg

    return engine, system, fresh_algorithm


def _timed(obj, name: str, bucket: str, totals: dict) -> None:
    original = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            totals[bucket] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def cosim_us_per_step(fmu_dir=None, n_steps: int = 2000, vehicle_fmu: str = "python",
                      key: str = "cosim", bridge_fmu: str = "python",
                      contact: str = "rigid") -> dict:
    """µs per co-simulation macro step (default case) and the split of that time."""
    engine, system, fresh_algorithm = _cosim_system(fmu_dir, vehicle_fmu, bridge_fmu, contact)
    try:
        n_steps = min(n_steps, engine.grid.n_steps)
        alg = fresh_algorithm()
        for _ in range(50):  # warm-up
            alg.step()
        alg = fresh_algorithm()
        t0 = time.perf_counter()
        for _ in range(n_steps):
            alg.step()
        us = (time.perf_counter() - t0) / n_steps * 1e6

        totals: dict[str, float] = defaultdict(float)
        # The FMI functions each Slave calls (Slave.set, .get, .do_step go through these
        # attributes), so the split is by FMI call, FMU-side work included (the timing wrapper
        # adds its own Python call to each: the split's FMI part is an upper bound).
        calls = (("_set_real", "set"), ("_get_real", "get"), ("_do_step", "do_step"))
        for v in system.vehicles:
            for attr, label in calls:
                _timed(v, attr, f"vehicles.{label}", totals)
        for attr, label in calls:
            _timed(system.bridge, attr, f"bridge.{label}", totals)
        alg = fresh_algorithm()
        totals.clear()
        t0 = time.perf_counter()
        for _ in range(n_steps):
            alg.step()
        instrumented = time.perf_counter() - t0
        split = {k: v / n_steps * 1e6 for k, v in sorted(totals.items())}
        split["master (everything else)"] = instrumented / n_steps * 1e6 - sum(split.values())
        return {f"{key}_us_per_step": us, f"{key}_steps_timed": n_steps,
                f"{key}_step_s": engine.grid.h,
                f"{key}_split_us_per_step": split,
                f"{key}_fmi_calls_per_step": 3 * len(system.vehicles) + 5}
    finally:
        engine.close()


def cosim_native_us_per_step(fmu_dir=None, n_steps: int = 2000) -> dict:
    """:func:`cosim_us_per_step` with the 8 cars on the native (C) ``VehicleNative.fmu``, and
    (in the same run, alternating) with the bridge on ``BridgeNative.fmu`` as well
    (``cosim_all_native_*``) and with the native cars on Hertz contacts
    (``cosim_hertz_native_*``, the pythonfmu bridge as ``cosim_native``)."""
    out = {}
    runs = (("python", "rigid", "cosim_native"), ("native", "rigid", "cosim_all_native"),
            ("python", "hertz", "cosim_hertz_native"))
    for _ in range(2):  # alternate, keep the better of two: all see the same machine load
        for bridge, contact, key in runs:
            r = cosim_us_per_step(fmu_dir, n_steps, vehicle_fmu="native", key=key,
                                  bridge_fmu=bridge, contact=contact)
            if f"{key}_us_per_step" not in out or \
                    r[f"{key}_us_per_step"] < out[f"{key}_us_per_step"]:
                out.update(r)
    out["cosim_all_native_ratio"] = (out["cosim_all_native_us_per_step"]
                                     / out["cosim_native_us_per_step"])
    out["cosim_hertz_native_ratio"] = (out["cosim_hertz_native_us_per_step"]
                                       / out["cosim_native_us_per_step"])
    return out


_STOCHASTIC_CHANNEL = "bridge.span1.mid.az"


def _default_stochastic_study():
    from orchestrator.analysis.stochastic import DEFAULT_CHANNELS
    from orchestrator.config.study import load_study

    return load_study(overrides={"output.channels": list(DEFAULT_CHANNELS)})


def gpdee_fraction(fmu_dir=None, n_points: int = 300, n_runs: int = 3) -> dict:
    """GPDEE time of one channel ÷ the deterministic runs' time (see the module docstring)."""
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.coupling.layout import time_grid
    from orchestrator.analysis.stochastic import TrainBridgeFactory
    from pdem.gpdee import solve
    from pdem.kernel import kernel_problem
    from pdem.points import point_set

    study = _default_stochastic_study()
    grid = time_grid(study)
    points, prob = point_set("gp", n_points, irregularity_model(study).n_dim)
    cosim = TrainBridgeFactory(study, "cosim", (_STOCHASTIC_CHANNEL,), fmu_dir)()
    try:
        cosim(points[0])  # warm-up: FMU instantiation and first-run imports
        t0 = time.perf_counter()
        for q in range(1, 1 + n_runs):
            cosim(points[q])
        per_run = (time.perf_counter() - t0) / n_runs
    finally:
        cosim.close()
    mono = TrainBridgeFactory(study, "monolithic", (_STOCHASTIC_CHANNEL,))()
    values = mono.run_batch(points)[_STOCHASTIC_CHANNEL]
    rates = np.gradient(values, grid.h, axis=1)
    t0 = time.perf_counter()
    dens = solve(values, rates, grid.times, prob, n_grid=201)
    t_gpdee = time.perf_counter() - t0
    t0 = time.perf_counter()
    solve(values, rates, grid.times, prob, n_grid=201, kernel="numpy")
    t_numpy = time.perf_counter() - t0
    runs = per_run * n_points
    return {
        "gpdee_fraction": t_gpdee / runs,
        "gpdee_fraction_method": (
            f"GPDEE of {_STOCHASTIC_CHANNEL} (201 nodes, superbee, {grid.n_instants} steps, up to "
            f"{int(dens.substeps.max())} sub-steps/step) on {n_points} monolithic-engine "
            f"samples: {t_gpdee:.1f} s; deterministic runs: cosim per-run time {per_run:.2f} s "
            f"measured on {n_runs} runs after a warm-up, extrapolated x {n_points} = "
            f"{runs:.0f} s"),
        "gpdee_seconds_one_channel": t_gpdee,
        "gpdee_numpy_seconds_one_channel": t_numpy,
        "gpdee_compiled_over_numpy": t_gpdee / t_numpy,
        "gpdee_stepper": kernel_problem() or "compiled (pdem/tvd.c)",
        "cosim_seconds_per_run": per_run,
    }


def speedup_2_workers(fmu_dir=None, n_samples: int = 8) -> dict:
    """Wall time with 1 worker ÷ with 2 on ``n_samples`` co-simulation samples."""
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.analysis.stochastic import DEFAULT_CHANNELS, TrainBridgeFactory
    from pdem.points import point_set
    from pdem.study import DriverConfig, run_samples

    study = _default_stochastic_study()
    points, _ = point_set("gp", n_samples, irregularity_model(study).n_dim)
    factory = TrainBridgeFactory(study, "cosim", DEFAULT_CHANNELS, fmu_dir)
    walls = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        report = run_samples(factory, points, range(n_samples), lambda i, out: None,
                             DriverConfig(workers=workers, progress=False))
        walls[workers] = time.perf_counter() - t0
        report.raise_for_failures()
    return {"speedup_2_workers": walls[1] / walls[2],
            "speedup_2_workers_method": (
                f"{n_samples} cosim samples of the default study: 1 worker (in-process) "
                f"{walls[1]:.1f} s, 2 spawn workers {walls[2]:.1f} s (start-up included)")}


def speedup_2_workers_32(fmu_dir=None, n_samples: int = 32) -> dict:
    """Wall time with 1 worker ÷ with a 2-process :class:`~pdem.study.WorkerPool` on
    ``n_samples`` co-simulation samples, pool start-up included."""
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.analysis.stochastic import DEFAULT_CHANNELS, TrainBridgeFactory
    from pdem.points import point_set
    from pdem.study import DriverConfig, WorkerPool, run_samples

    study = _default_stochastic_study()
    points, _ = point_set("gp", n_samples, irregularity_model(study).n_dim)
    factory = TrainBridgeFactory(study, "cosim", DEFAULT_CHANNELS, fmu_dir)
    t0 = time.perf_counter()
    report = run_samples(factory, points, range(n_samples), lambda i, out: None,
                         DriverConfig(workers=1, progress=False))
    serial = time.perf_counter() - t0
    report.raise_for_failures()
    t0 = time.perf_counter()
    with WorkerPool(2, preload=("orchestrator.analysis.stochastic",)) as pool:
        report = run_samples(factory, points, range(n_samples), lambda i, out: None,
                             DriverConfig(pool=pool, progress=False))
    pooled = time.perf_counter() - t0
    report.raise_for_failures()
    return {"speedup_2_workers_32": serial / pooled,
            "speedup_2_workers_32_method": (
                f"{n_samples} cosim samples of the default study: 1 worker (in-process) "
                f"{serial:.1f} s, a 2-process WorkerPool {pooled:.1f} s (pool start-up, "
                f"imports and FMU instantiation included)")}


def monolithic_us_per_step(fmu_dir=None, batch: int = 300,
                           channels=("bridge.span1.mid.az", "bridge.span1.mid.z",
                                     "car1.body.az", "car1.body.z")) -> dict:
    """µs per step of the monolithic engine on the default case (vertical irregularity): one
    sample, and per sample-step when ``batch`` samples are integrated together (the PDEM/MCS
    fast path, recording the four channels a PDEM study analyses). Irregularity evaluation
    included."""
    import numpy as np

    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.monolithic import MonolithicEngine
    from orchestrator.config.study import load_study

    study = load_study()
    model = irregularity_model(study)
    rng = np.random.default_rng(0)
    samples = [model.sample(rng.random(model.n_dim)) for _ in range(batch)]
    engine = MonolithicEngine(study, batch_size=batch)
    n_steps = engine.grid.n_steps
    engine.run_batch(samples[:1], channels=list(channels))  # warm-up
    t0 = time.perf_counter()
    engine.run_batch(samples[:1], channels=list(channels))
    single = (time.perf_counter() - t0) / n_steps * 1e6
    t0 = time.perf_counter()
    engine.run_batch(samples, channels=list(channels))
    batched = (time.perf_counter() - t0) / (n_steps * batch) * 1e6
    return {"monolithic_us_per_step": single,
            "monolithic_batched_us_per_sample_step": batched,
            "monolithic_batch": batch, "monolithic_steps": n_steps}


def monolithic_hertz_us_per_sample_step(fmu_dir=None, batch: int = 100,
                                        channels=("bridge.span1.mid.az", "bridge.span1.mid.z",
                                                  "car1.body.az", "car1.body.z")) -> dict:
    """µs per sample-step of the monolithic engine under ``[contact] model = "hertz"`` (default
    case, vertical irregularity, ``batch`` samples together, the Hertz step of 0.25 ms), and the
    rigid contact's on the same samples and batch in the same call; target hertz ≤ 2 × rigid."""
    import numpy as np

    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.monolithic import MonolithicEngine
    from orchestrator.config.study import load_study

    out = {}
    for model_name in ("rigid", "hertz"):
        study = load_study(overrides={"contact.model": model_name})
        model = irregularity_model(study)
        rng = np.random.default_rng(0)
        samples = [model.sample(rng.random(model.n_dim)) for _ in range(batch)]
        engine = MonolithicEngine(study, batch_size=batch)
        engine.run_batch(samples[:2], channels=list(channels))  # warm-up
        t0 = time.perf_counter()
        engine.run_batch(samples, channels=list(channels))
        out[model_name] = (time.perf_counter() - t0) / (engine.grid.n_steps * batch) * 1e6
        if model_name == "hertz":
            its = engine.chord_iterations
            out["iterations_mean"] = float(its[its > 0].mean())
            out["iterations_max"] = int(its.max())
    return {"monolithic_hertz_us_per_sample_step": out["hertz"],
            "monolithic_rigid_us_per_sample_step_same_run": out["rigid"],
            "monolithic_hertz_over_rigid": out["hertz"] / out["rigid"],
            "monolithic_hertz_batch": batch,
            "monolithic_hertz_chord_iterations_mean": out["iterations_mean"],
            "monolithic_hertz_chord_iterations_max": out["iterations_max"]}


def pem_seconds(fmu_dir=None) -> dict:
    """Wall time of ``trainbridge pem`` on the default study (its ``[track] wavenumbers``, the
    four default channels, file written), target ≤ 120 s on 2 cores."""
    import tempfile

    from orchestrator.analysis.pem import run_pem
    from orchestrator.config.study import load_study

    study = load_study()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        outcome = run_pem(study, out=Path(tmp) / "pem.h5", progress=False)
        wall = time.perf_counter() - t0
    return {"pem_seconds": wall, "pem_wavenumbers": outcome.n_wavenumbers,
            "pem_columns": outcome.n_columns}


def random_parameters_overhead(fmu_dir=None, n_samples: int = 4) -> dict:
    """Cost per co-simulation sample with four random parameters against none (see the
    module docstring)."""
    import tomllib

    from orchestrator.analysis.stochastic import DEFAULT_CHANNELS, TrainBridgeFactory
    from orchestrator.config.study import study_from_dict
    from orchestrator.coupling.interface import irregularity_model
    from pdem.points import point_set

    plain = _default_stochastic_study()
    example = Path(__file__).resolve().parents[1] / "examples" / "random" / "random.toml"
    section = tomllib.loads(example.read_text())["random"]
    random = study_from_dict({**plain.data, "random": section})
    n_irr = irregularity_model(plain).n_dim
    points, _ = point_set("sobol", n_samples + 1, n_irr + random.random.n_dim, rng=1)
    models = {"none": TrainBridgeFactory(plain, "cosim", DEFAULT_CHANNELS, fmu_dir)(),
              "four": TrainBridgeFactory(random, "cosim", DEFAULT_CHANNELS, fmu_dir)()}
    walls: dict[str, list[float]] = {"none": [], "four": []}
    init: dict[str, list[float]] = {"none": [], "four": []}
    try:
        for key, model in models.items():  # warm-up: instantiation, first-run imports
            model(points[0] if key == "four" else points[0, :n_irr])
            bridge = model.engine.system.bridge
            totals: dict[str, float] = defaultdict(float)
            _timed(bridge, "initialize", "init", totals)
            model._bridge_totals = totals
        for q in range(1, n_samples + 1):
            for key, model in models.items():
                before = model._bridge_totals["init"]
                t0 = time.perf_counter()
                model(points[q] if key == "four" else points[q, :n_irr])
                walls[key].append(time.perf_counter() - t0)
                init[key].append(model._bridge_totals["init"] - before)
        engine = models["four"].engine
        fmus = f"{engine.vehicle_plan.label} vehicle FMUs, {engine.bridge_kind} bridge FMU"
    finally:
        for model in models.values():
            model.close()
    none, four = float(np.median(walls["none"])), float(np.median(walls["four"]))
    return {
        "random_parameters_overhead": four / none,
        "random_parameters_seconds_per_sample": four,
        "random_parameters_none_seconds_per_sample": none,
        "random_parameters_bridge_init_seconds": float(np.median(init["four"])),
        "random_parameters_none_bridge_init_seconds": float(np.median(init["none"])),
        "random_parameters_overhead_method": (
            f"default study on the co-simulation ({fmus}), {n_samples} samples each after a "
            "warm-up, alternating; four random parameters (m_c of every car, k2z of car 3, "
            "the bridge's damping ratio and EI_y) with other values at every sample, against "
            "none; median seconds per sample"),
    }


def index_tail_seconds(fmu_dir=None, pdem_file=None) -> dict:
    """The extra time of the derived indices' exact tails on the default study: the 15
    indices of car 1 on 20 000 Gaussian paths of their inputs
    (:func:`orchestrator.analysis.index_tails.index_path_maxima`), from the inputs' histories
    at the 301 Θ points, measured after the runs; with ``pem_seconds`` in the same call, so
    that the two are measured side by side. The 301 histories come from ``pdem_file`` (a
    ``trainbridge pdem`` file of the default study, which stores them) or are computed here
    (301 monolithic runs, not timed). Target ≤ 30 s where ``pem_seconds`` is about 25 s."""
    import tempfile

    import h5py

    from orchestrator.analysis.index_tails import index_path_maxima
    from orchestrator.analysis.plan import DEFAULT_INDEX_CHANNELS, StochasticSettings
    from orchestrator.analysis.stochastic import run_pdem
    from orchestrator.config.study import load_study
    from orchestrator.coupling import indices

    study = load_study()
    with tempfile.TemporaryDirectory() as tmp:
        path = pdem_file
        if path is None:
            path = Path(tmp) / "pdem.h5"
            run_pdem(study, out=path, engine="monolithic", progress=False,
                     settings=StochasticSettings(channels=DEFAULT_INDEX_CHANNELS,
                                                 densities=()))
        with h5py.File(path, "r") as f:
            names = [n for n in f["channels"] if indices.is_index(n)]
            inputs = {c: f[f"basis/{c}/samples"][()] if f"basis/{c}" in f
                      else f[f"channels/{c}/samples"][()] for c in indices.engine_channels(names)}
            p = f["probabilities"][()]
        t0 = time.perf_counter()
        index_path_maxima(names, inputs, p, indices.IndexContext.from_study(study), 20000)
        tail = time.perf_counter() - t0
    pem = pem_seconds(fmu_dir)
    return {"index_tail_seconds": tail, "index_tail_indices": len(names),
            "index_tail_paths": 20000, "pem_seconds_same_run": pem["pem_seconds"],
            "index_tail_over_pem": tail / pem["pem_seconds"]}


#: Measurement name → function(fmu_dir) → dict of results (merged into the JSON).
MEASUREMENTS: dict[str, Callable[..., dict]] = {
    "cosim_us_per_step": cosim_us_per_step,
    "cosim_native_us_per_step": cosim_native_us_per_step,
    "monolithic_us_per_step": monolithic_us_per_step,
    "monolithic_hertz_us_per_sample_step": monolithic_hertz_us_per_sample_step,
    "gpdee_fraction": gpdee_fraction,
    "speedup_2_workers": speedup_2_workers,
    "pem_seconds": pem_seconds,
    "speedup_2_workers_32": speedup_2_workers_32,
    "random_parameters_overhead": random_parameters_overhead,
    "index_tail_seconds": index_tail_seconds,
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", required=True, metavar="OUT", help="write results here")
    parser.add_argument("--fmu-dir", default=None, help="FMU directory (default: build cache)")
    parser.add_argument("--only", action="append", choices=list(MEASUREMENTS),
                        help="run only these measurements (repeatable)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    results: dict[str, object] = {}
    for name in args.only or list(MEASUREMENTS):
        logger.info("measuring %s", name)
        results.update(MEASUREMENTS[name](fmu_dir=args.fmu_dir))
    Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
