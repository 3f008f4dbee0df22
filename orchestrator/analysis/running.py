"""Running a :class:`~orchestrator.analysis.plan.StochasticPlan`: samples, sink, statistics.

:func:`run_plan` takes the output file's lock, opens the result file (resuming a compatible
one: only the samples not yet marked ``done`` are computed), sends the pending points to the
generic driver :func:`pdem.study.run_samples` with the plan's model factory, folds every
arriving sample into :class:`RunningStatistics` and finally writes the statistics
(:func:`orchestrator.analysis.statistics.write_statistics`) and, if asked, the figures.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdem.study import DriverConfig, DriverReport, SampleFailureError, WorkerPool, run_samples

from ..coupling import indices
from ..io.filelock import output_lock
from ..io.results import ResultFileError, ResultWriter, check_resumable
from ..report.figures import plot_stochastic
from .model import TrainBridgeFactory
from .parameters import write_parameter_table, write_variance_split
from .plan import StochasticPlan
from .statistics import pdf_steps, write_statistics

logger = logging.getLogger(__name__)

__all__ = ["CHECKPOINT_SECONDS", "RunningStatistics", "StochasticOutcome", "run_plan"]

#: Seconds between checkpoints of a study's running statistics and ``done`` marks (a killed
#: run recomputes at most the samples of the last few seconds).
CHECKPOINT_SECONDS = 2.0


@dataclass
class StochasticOutcome:
    """What :func:`~orchestrator.analysis.stochastic.run_pdem` /
    :func:`~orchestrator.analysis.stochastic.run_mcs` did.

    Attributes
    ----------
    path : Path
        The result file.
    figures : list of Path
    n_samples : int
    computed : int
        Samples computed in this call (the rest were already in the file).
    samples_wall_time : float
        Wall time of this call's deterministic runs [s].
    statistics_wall_time : float
        Wall time of this call's GPDEE / moments / extreme values [s].
    report : DriverReport
    """

    path: Path
    figures: list[Path] = field(default_factory=list)
    n_samples: int = 0
    computed: int = 0
    samples_wall_time: float = 0.0
    statistics_wall_time: float = 0.0
    report: DriverReport | None = None


class RunningStatistics:
    """The sink of a study: every arriving sample is folded into float64 running statistics.

    Per channel: the weighted moments (:class:`pdem.streaming.WeightedMoments`), the maximum
    ``max_t |X|`` of every sample and, for MCS, the histogram at the density instants
    (:class:`pdem.streaming.AlignedHistogram`); the history itself is handed to the writer,
    which stores it (rounded to the file's precision) for the first ``keep_samples`` samples.
    The state lives in ``channels/<name>/running/`` and is rewritten, together with the
    ``done`` marks of the samples it includes, every :data:`CHECKPOINT_SECONDS` and when the
    run stops for any reason; a resumed run restores it, so its statistics equal those of an
    uninterrupted run.

    The histories of the channels ``in_memory`` are also kept in memory as stored (in the
    file's precision), for the statistics that need them (:meth:`history`).
    """

    def __init__(self, writer: ResultWriter, names: Sequence[str], probabilities: np.ndarray,
                 n_steps: int, hist_steps: np.ndarray | None, n_bins: int,
                 in_memory: Sequence[str] = (), precision: int = 32):
        from pdem.streaming import AlignedHistogram, WeightedMoments

        self.writer = writer
        self.names = list(names)
        self.probabilities = probabilities
        self.hist_steps = hist_steps
        self.moments, self.maxima, self.hist = {}, {}, {}
        self.pending: list[int] = []
        self.last = time.perf_counter()
        n_done = int(writer.done_mask.sum())
        dtype = np.float32 if precision == 32 else np.float64
        self.held = {name: np.full((writer.n_samples, n_steps), np.nan, dtype=dtype)
                     for name in in_memory}
        self.filled = np.zeros(writer.n_samples, dtype=bool) if self.held else None
        for name in self.names:
            base = f"channels/{name}/running"
            if n_done == 0:
                self.moments[name] = WeightedMoments(n_steps)
                self.maxima[name] = np.full(writer.n_samples, np.nan)
                if hist_steps is not None:
                    self.hist[name] = AlignedHistogram(hist_steps.size, n_bins)
                continue
            if not writer.has(f"{base}/mean") or int(writer.attr("count", -1, f"{base}/mean")) \
                    != n_done or (hist_steps is not None and not writer.has(f"{base}/hist")):
                raise ResultFileError(f"cannot resume {writer.path}: its running statistics of "
                                      f"{name} do not match its {n_done} finished samples "
                                      "(written by an older version or damaged); use "
                                      "`overwrite` or another `out`")
            self.moments[name] = WeightedMoments.from_state({
                "mean": writer.read(f"{base}/mean"), "m2": writer.read(f"{base}/m2"),
                "weight": writer.attr("weight", 0.0, f"{base}/mean"), "count": n_done})
            self.maxima[name] = writer.read(f"{base}/maxima")
            if hist_steps is not None:
                state = {key: writer.attr(key, None, f"{base}/hist")
                         for key in ("count", "k", "j0", "lo", "hi")}
                state["counts"] = writer.read(f"{base}/hist")
                if state["counts"].shape != (hist_steps.size, n_bins):
                    raise ResultFileError(
                        f"cannot resume {writer.path}: its histogram of {name} has "
                        f"{state['counts'].shape} instants x bins, these settings "
                        f"{(hist_steps.size, n_bins)} (the `pdf_every` and `grid` of the "
                        "first run)")
                self.hist[name] = AlignedHistogram.from_state(state)

    def __call__(self, index: int, outputs: Mapping[str, np.ndarray]) -> None:
        self.writer.write_sample(index, outputs, mark_done=False)
        p = float(self.probabilities[index])
        for name in self.names:
            x = np.asarray(outputs[name], dtype=float)
            self.moments[name].add(x, p)
            self.maxima[name][index] = indices.peak_over_passage(name, x[None, :])[0]
            if self.hist_steps is not None:
                self.hist[name].add(x[self.hist_steps])
        for name, held in self.held.items():  # the stochastic and the basis channels
            held[index] = outputs[name]
        if self.held:
            self.filled[index] = True
        self.pending.append(int(index))
        if time.perf_counter() - self.last >= CHECKPOINT_SECONDS:
            self.checkpoint()

    def checkpoint(self) -> None:
        """Write the running state and mark the samples it includes done."""
        w = self.writer
        for name in self.names:
            base = f"channels/{name}/running"
            m = self.moments[name]
            w.store(f"{base}/mean", m.mean, weight=m.weight, count=m.count)
            w.store(f"{base}/m2", m.m2)
            w.store(f"{base}/maxima", self.maxima[name])
            if self.hist_steps is not None:
                state = self.hist[name].state()
                w.store(f"{base}/hist", state.pop("counts"), **state)
        w.mark_done(self.pending)
        self.pending = []
        self.last = time.perf_counter()

    def history(self, name: str) -> np.ndarray | None:
        """Every sample's history of ``name`` as stored, if all were computed in this run
        (None: some were computed before a resume, or the channel is not held)."""
        if name not in self.held or not self.filled.all():
            return None
        return self.held[name]

    def statistics(self, name: str, times: np.ndarray, front: np.ndarray) -> dict:
        """Mean, std, maxima and (MCS) the histogram of one channel from the running state."""
        m = self.moments[name]
        out = {"moments": (m.mean.copy(), m.std()), "maxima": self.maxima[name].copy()}
        if self.hist_steps is not None:
            h = self.hist[name]
            out["hist"] = {"hist": h.density(), "hist_edges": h.edges(),
                           "hist_time": times[self.hist_steps],
                           "hist_front_position": front[self.hist_steps]}
        return out


def run_plan(plan: StochasticPlan, *, out: str | Path, workers: int = 1, scheduler=None,
             figures: str | Path | None = None, overwrite: bool = False, progress: bool = True,
             pool: WorkerPool | None = None) -> StochasticOutcome:
    """Run a plan into ``out`` under the output's lock (parameters of
    :func:`~orchestrator.analysis.stochastic.run_pdem`)."""
    path = Path(out)
    with output_lock(path, "out"):
        return _run_locked(plan, path, workers=int(workers), scheduler=scheduler,
                           figures=figures, overwrite=overwrite, progress=progress, pool=pool)


def _run_locked(plan: StochasticPlan, path: Path, *, workers: int, scheduler, figures,
                overwrite: bool, progress: bool, pool) -> StochasticOutcome:
    study, n = plan.study, plan.n_samples
    attrs = dict(plan.meta)
    if plan.vehicle_fmu is not None:
        attrs["vehicle_fmu"] = plan.vehicle_fmu
    if plan.bridge_fmu is not None:
        attrs["bridge_fmu"] = plan.bridge_fmu
    if path.exists() and not overwrite:
        check_resumable(path, study.stored_toml_text, plan.meta, plan.points)
    own_pool = pool is None and scheduler is None and workers > 1
    if own_pool:  # start the workers now: they import while this process opens the file
        pool = WorkerPool(workers, preload=(__name__,))
    grid = plan.grid
    writer = ResultWriter(path, study_toml=study.stored_toml_text, engine=plan.engine,
                          coupling=plan.engine_cls.coupling_label(study),
                          time=grid.times, front_position=grid.front_positions,
                          channels=dict(plan.units), n_samples=n, attrs=attrs,
                          resume=not overwrite, precision=study.output.precision,
                          keep_samples=plan.keep_samples, basis=plan.basis_channels)
    outcome = StochasticOutcome(path=path, n_samples=n)
    try:
        writer.write_points(plan.points, plan.probabilities)
        if plan.joint is not None:  # each sample's parameter values (parameters.parameter_table)
            write_parameter_table(writer, plan)
        pending = writer.pending()
        logger.info("%s: %d of %d samples to compute (%s engine)", plan.method, len(pending),
                    n, plan.engine)
        n_workers = 1 if scheduler is not None else (pool.workers if pool else workers)
        config = DriverConfig(workers=workers, scheduler=scheduler,
                              batch_size=plan.batch_size(len(pending), n_workers),
                              progress=progress, description=f"{plan.method} ({plan.engine})",
                              pool=pool)
        hist_steps = pdf_steps(grid.times.size, plan.settings.pdf_every) \
            if plan.method == "mcs" else None
        sink = RunningStatistics(writer, plan.channels, plan.probabilities, grid.times.size,
                                 hist_steps, plan.settings.n_grid, in_memory=plan.in_memory,
                                 precision=study.output.precision)
        t0 = time.perf_counter()
        try:
            report = run_samples(TrainBridgeFactory.from_plan(plan), plan.points, pending, sink,
                                 config, total=n)
        finally:
            sink.checkpoint()
            elapsed = time.perf_counter() - t0
            writer.set_attrs(samples_wall_time=float(
                writer.attr("samples_wall_time", 0.0)) + elapsed)
        outcome.report = report
        outcome.computed = len(report.completed)
        outcome.samples_wall_time = elapsed
        if not report.ok:
            raise SampleFailureError(report.failures)
        t1 = time.perf_counter()
        computed = write_statistics(writer, plan, sink,
                                    pool=pool if scheduler is None else None,
                                    histories=sink.history)
        if plan.joint is not None and plan.joint.design == "product":
            write_variance_split(writer, plan, histories=sink.history)
        outcome.statistics_wall_time = time.perf_counter() - t1
        if computed:
            writer.set_attrs(statistics_wall_time=outcome.statistics_wall_time)
    except BaseException:
        writer.close()
        if own_pool:
            pool.close()
        raise
    writer.close()
    try:
        if figures is not None:  # the channels' figures shared between the workers
            outcome.figures = plot_stochastic(path, figures,
                                              pool=pool if scheduler is None else None)
    finally:
        if own_pool:
            pool.close()
    return outcome
