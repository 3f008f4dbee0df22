"""PDEM and Monte Carlo studies of the train–bridge system, and their comparison.

The train–bridge system is one model for the generic driver :func:`pdem.study.run_samples`:
:class:`TrainBridgeFactory` (picklable: the study and the engine name) builds, once per worker,
an engine and the study's SHF irregularity model; the model maps a representative point ``θ`` to
``irregularity_model(study).sample(θ)`` → ``engine.run(...)`` → the stochastic channels. With the
monolithic engine the model also offers ``run_batch`` (many samples in one integration).

:func:`run_pdem` and :func:`run_mcs` write the result file sample by sample through
:class:`~orchestrator.io.results.ResultWriter`, so rerunning the same command resumes: only the
samples not yet marked ``done`` are computed. An existing file written for another study, point
set, point count or seed is refused with the differing settings named (``overwrite=True``
replaces it).

File layout added to ``docs/interfaces.md``'s (all under the same file):

* root attributes: ``method`` (``"pdem"`` or ``"mcs"``), ``point_set``, ``n_samples``,
  ``point_seed`` (-1: none), ``samples_wall_time`` [s] (the deterministic runs, summed over
  sessions), ``statistics_wall_time`` [s] (GPDEE and extreme values), ``wall_time`` [s] (total);
* ``points`` ``(n_samples, n_dim)`` in ``[0, 1)``, ``probabilities`` ``(n_samples,)``;
* ``channels/<name>/samples`` ``(keep_samples, n_steps)`` — the stochastic channels only, float32
  unless the study's ``output.precision`` is 64 (root attribute ``keep_samples``: every sample
  for PDEM; for MCS every sample up to 5000 and the first 1000 beyond, unless
  ``StochasticSettings.keep_samples`` says otherwise: :func:`default_keep_samples`);
* ``channels/<name>/running/`` — the running statistics (:class:`_RunningStatistics`) of the
  samples marked ``done``, from which a resumed run continues;
* MCS only: ``channels/<name>/hist`` ``(n_times, n_bins)``, ``hist_edges``, ``hist_time``,
  ``hist_front_position`` — the histogram of every sample at the density instants;
* ``channels/<name>/mean``, ``std`` ``(n_steps,)``: the probability-weighted moments of every
  sample (for MCS with ``P = 1/n``: the sample mean and the population standard deviation),
  accumulated in float64 as the samples arrive, before their histories are rounded for storage;
* PDEM only: ``channels/<name>/pdf`` ``(n_times, n_grid)`` [1/unit], ``pdf_grid`` ``(n_grid,)``
  [unit] (attribute ``gpdee_seconds``: the solve's wall time), ``pdf_time`` ``(n_times,)`` [s]
  (every ``pdf_every``-th analysis step; the GPDEE itself is solved on every step, by default
  for the response centred on its mean and shifted back: :class:`StochasticSettings`), ``pdf_front_position`` ``(n_times,)`` [m], ``pdf_absorbed``
  ``(n_times,)`` (mass that left the grid), and the density's own moments ``pdf_mean``,
  ``pdf_std`` ``(n_steps,)`` (they agree with ``mean``/``std`` up to the scheme's error);
* ``channels/<name>/extreme/`` — the extreme value ``W = max_t |X|`` over the passage:
  ``maxima`` ``(n_samples,)``; ``grid``, ``pdf``, ``cdf`` ``(n_grid,)`` of the equivalent
  extreme-value process (:func:`pdem.gpdee.extreme_value`); ``limits`` ``(n_limits,)`` [unit]
  with attribute ``labels`` (``;``-separated) and ``exceedance`` ``(n_limits,)`` =
  ``P(W > limit)`` from that density, ``exceedance_samples`` ``(n_limits,)`` =
  ``Σ_q P_q [W_q > limit]``; group attributes ``mean``, ``std``, ``absorbed``.

The limits whose exceedance is reported are :func:`orchestrator.analysis.limits.channel_limits`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any

import numpy as np

from pdem.extremes import gaussian_closure_maxima, histogram_extreme_value
from pdem.gpdee import extreme_value, solve
from pdem.points import mc_points, point_set
from pdem.study import DriverConfig, DriverReport, SampleFailureError, WorkerPool, \
    run_samples, weighted_moments

from ..config.study import Study
from ..coupling import indices
from ..coupling.interface import irregularity_model
from ..coupling.layout import time_grid, train_layout
from ..coupling.observers import channel_catalogue
from ..engines.registry import engine_class, make_engine
from ..errors import StudyError
from ..fmi.locate import fmu_record, locate_fmus
from ..fmi.vehicle_fmus import bridge_choice, vehicle_plan
from ..io.filelock import check_output_folder, output_lock
from ..io.results import ResultFileError, ResultWriter, check_resumable
from ..report.figures import plot_stochastic
from .budget import check_budget, estimate, step_setting
from .limits import channel_limits

logger = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_CHANNELS",
    "DEFAULT_INDEX_CHANNELS",
    "StochasticSettings",
    "StochasticOutcome",
    "TrainBridgeFactory",
    "TrainBridgeModel",
    "BatchedTrainBridgeModel",
    "run_pdem",
    "run_mcs",
]

#: The stochastic channels by default (the paper's Figs. 4–7).
DEFAULT_CHANNELS: tuple[str, ...] = ("bridge.span1.mid.az", "bridge.span1.mid.z",
                                     "car1.body.az", "car1.body.z")

#: The running-safety and comfort indices of car 1 analysed by default (:mod:`orchestrator.coupling.indices`).
DEFAULT_INDEX_CHANNELS: tuple[str, ...] = (
    "car1.wheelset*.Q_over_P", "car1.wheelset*.unloading", "car1.wheelset*.lateral_force",
    "car1.body.sperling_z", "car1.body.sperling_y", "car1.body.comfort")

@dataclass(frozen=True)
class StochasticSettings:
    """What is analysed and how, beyond the point set and the executor.

    Parameters
    ----------
    channels : tuple of str
        Channel names or ``fnmatch`` patterns (from the study's channel catalogue) treated as
        random responses: their samples are stored and their statistics computed.
    n_grid : int
        GPDEE grid nodes per channel (the grid spans the sample extremes plus ``margin``).
    margin : float
        Relative widening of the GPDEE grid on each side.
    limiter : str
        GPDEE flux limiter (``pdem.gpdee.LIMITERS``).
    pdf_every : int
        Store the density at every ``pdf_every``-th analysis step (the GPDEE is solved on every
        step; 6000 steps × 401 nodes would be 19 MB per channel).
    center : bool
        Solve the GPDEE for the centred response ``Y_q(t) = X_q(t) − m(t)`` (``m`` the weighted
        sample mean, deterministic, so ``Y`` is as valid a response as ``X``; rate
        ``Ẏ_q = Ẋ_q − ṁ``) and shift the density back, ``p_X(x, t) = p_Y(x − m(t), t)``. The
        grid then spans only the random part: a mid-span deflection whose mean drift (the moving
        loads, ~1 mm) is fifty times its standard deviation is otherwise resolved by a few cells
        and smeared by the scheme (std off by 70 % on the default case). The shifted density is
        stored on one fixed grid by a mass-conserving cell-average remap.
    densities : tuple of str, optional
        Channel names or patterns whose density is solved with the GPDEE (the others get their
        moments and extreme values only); default: every channel except the derived indices
        (:mod:`orchestrator.coupling.indices`), which get a density only when named here.
    batch_size : int, optional
        Samples per task; default 1 for the co-simulation, and for the monolithic engine
        ``min(50, ceil(n / workers))`` so that every worker gets work.
    fmu_dir : str, optional
        FMU directory for the co-simulation (default: the study's, then the build cache).
    keep_samples : int, optional
        Store the histories of the first ``keep_samples`` samples only (MCS; default: all for
        PDEM, whose GPDEE needs them; for MCS, :func:`default_keep_samples`). Moments, maxima
        and the MCS histogram always include every sample.
    extreme : {"auto", "samples", "gaussian"}
        Estimator of the distribution of the maximum over the passage (PDEM): ``"samples"``, the
        representative points' own maxima with their probabilities; ``"gaussian"``, the Gaussian
        closure (:func:`pdem.extremes.gaussian_closure_maxima`: maxima of ``closure_paths``
        Gaussian paths with the points' mean and covariance, exact when the points reproduce the
        covariance, the model is linear and the irregularity Gaussian); ``"auto"``: the closure
        for the random-function representation, whose points reproduce the covariance exactly,
        else the samples. Derived indices (nonlinear in the irregularity) always use their
        samples; an MCS always uses its samples.
    closure_paths : int
        Gaussian paths of the closure (its own sampling noise is that of an MCS of as many
        samples).
    """

    channels: tuple[str, ...] = DEFAULT_CHANNELS + DEFAULT_INDEX_CHANNELS
    n_grid: int = 201
    margin: float = 0.1
    limiter: str = "superbee"
    pdf_every: int = 10
    center: bool = True
    densities: tuple[str, ...] | None = None
    batch_size: int | None = None
    fmu_dir: str | None = None
    keep_samples: int | None = None
    extreme: str = "auto"
    closure_paths: int = 20000

    def __post_init__(self) -> None:
        if not self.channels:
            raise StudyError("channels", "must name at least one channel")
        if int(self.n_grid) != self.n_grid or self.n_grid < 11:
            raise StudyError("n_grid", f"must be an integer >= 11, got {self.n_grid!r}")
        if int(self.pdf_every) != self.pdf_every or self.pdf_every < 1:
            raise StudyError("pdf_every", f"must be a positive integer, got {self.pdf_every!r}")
        if not (0.0 <= self.margin <= 2.0):
            raise StudyError("margin", f"must lie in [0, 2], got {self.margin!r}")
        if self.batch_size is not None and (int(self.batch_size) != self.batch_size
                                            or self.batch_size < 1):
            raise StudyError("batch_size", f"must be a positive integer, got {self.batch_size!r}")
        if self.keep_samples is not None and (isinstance(self.keep_samples, bool)
                                              or int(self.keep_samples) != self.keep_samples
                                              or self.keep_samples < 0):
            raise StudyError("keep_samples", f"must be a non-negative integer, got "
                                               f"{self.keep_samples!r}")
        if self.extreme not in EXTREME_ESTIMATORS:
            raise StudyError("extreme", f"must be one of {', '.join(EXTREME_ESTIMATORS)}, "
                                          f"got {self.extreme!r}")
        if (isinstance(self.closure_paths, bool) or int(self.closure_paths) != self.closure_paths
                or self.closure_paths < 100):
            raise StudyError("closure_paths", f"must be an integer >= 100, got "
                                                f"{self.closure_paths!r}")


#: Values of :attr:`StochasticSettings.extreme`.
EXTREME_ESTIMATORS = ("auto", "samples", "gaussian")

KEEP_ALL_UP_TO = 5000
"""An MCS of at most this many samples keeps every history by default."""
KEEP_BEYOND = 1000
"""A larger MCS keeps the first this many by default: its figures and ``compare`` use the
streamed statistics, histograms and maxima, and the histories are kept for inspection only. At
the paper's case with the 19 default channels a kept history costs about 0.31 MB (float32, gzip),
so 5000 of them would be 1.6 GB."""


def default_keep_samples(method: str, n_samples: int) -> int:
    """How many sample histories a study stores when ``keep_samples`` is not given.

    Every one for PDEM (the GPDEE reads them all) and for an MCS of at most
    :data:`KEEP_ALL_UP_TO` samples; :data:`KEEP_BEYOND` for a larger MCS.
    """
    if method == "pdem" or n_samples <= KEEP_ALL_UP_TO:
        return int(n_samples)
    return KEEP_BEYOND


@dataclass
class StochasticOutcome:
    """What :func:`run_pdem` / :func:`run_mcs` did.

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


# --------------------------------------------------------------------------------------------
# the train–bridge model for the generic driver
# --------------------------------------------------------------------------------------------


class TrainBridgeModel:
    """A representative point → the stochastic channels' histories (one engine run).

    Parameters
    ----------
    study : Study
        Its ``output.channels`` must include ``indices.engine_channels(channels)``.
    engine : str
        A name of :data:`orchestrator.engines.registry.ENGINES`.
    channels : sequence of str
        Recorded channels and derived indices (:mod:`orchestrator.coupling.indices`, computed from the
        recorded histories after each run).
    fmu_dir : str, optional
    """

    def __init__(self, study: Study, engine: str, channels: Sequence[str],
                 fmu_dir: str | None = None):
        self.study = study
        self.channels = list(channels)
        self.engine_channels = indices.engine_channels(self.channels)
        self.derived = [c for c in self.channels if indices.is_index(c)]
        self.index_context = indices.IndexContext.from_study(study) if self.derived else None
        self.irregularity = irregularity_model(study)
        options = {"fmu_dir": fmu_dir} if engine_class(engine).runs_fmus else {}
        self.engine = make_engine(study, engine, **options)

    def __call__(self, point: np.ndarray) -> dict[str, np.ndarray]:
        """Histories of one sample: dict name → ndarray (n_steps,)."""
        result = self.engine.run(self.irregularity.sample(point))
        return self._select(result.channels)

    def _select(self, recorded: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The stochastic channels from the recorded ones, the derived indices computed."""
        out = {c: recorded[c] for c in self.channels if c in recorded}
        if self.derived:
            out.update(indices.compute_indices(self.derived, recorded, self.index_context))
        return out

    def close(self) -> None:
        self.engine.close()


class BatchedTrainBridgeModel(TrainBridgeModel):
    """:class:`TrainBridgeModel` for an engine that integrates samples together
    (``Engine.supports_batch``)."""

    def run_batch(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """Histories of many samples: dict name → ndarray (n, n_steps)."""
        samples = [self.irregularity.sample(p) for p in np.asarray(points)]
        return self._select(self.engine.run_batch(samples, channels=self.engine_channels))


@dataclass(frozen=True)
class TrainBridgeFactory:
    """Picklable factory of :class:`TrainBridgeModel` (one per worker process)."""

    study: Study
    engine: str
    channels: tuple[str, ...]
    fmu_dir: str | None = None

    def __call__(self) -> TrainBridgeModel:
        cls = BatchedTrainBridgeModel if engine_class(self.engine).supports_batch \
            else TrainBridgeModel
        return cls(self.study, self.engine, self.channels, self.fmu_dir)


# --------------------------------------------------------------------------------------------
# running a study
# --------------------------------------------------------------------------------------------


def _resolve_channels(study: Study, patterns: Sequence[str]) -> list[str]:
    catalogue = list(_catalogue(study))
    names: list[str] = []
    for pattern in patterns:
        hits = [n for n in catalogue if fnmatchcase(n, pattern)]
        if not hits:
            raise StudyError("channels", f"pattern {pattern!r} matches no channel of this train "
                                         f"and bridge (e.g. {catalogue[0]!r}, 'car1.body.az')")
        names += [n for n in hits if n not in names]
    return names


def _catalogue(study: Study) -> dict:
    """Recorded and derived channels of a study, name → ChannelSpec."""
    return {**channel_catalogue(study.train.n_cars, study.bridge.n_spans),
            **indices.index_catalogue(study.train.n_cars)}


def _prepare(study: Study, engine: str | None, settings: StochasticSettings):
    engine = engine or study.engine.name
    if irregularity_model(study) is None:
        raise StudyError("track.irregularity",
                         "is 'none': a stochastic study needs a random irregularity "
                         "(vertical, alignment, cross-level or all)")
    names = _resolve_channels(study, settings.channels)
    study = study.with_overrides({"output.channels": indices.engine_channels(names),
                                  "engine.name": engine})
    return study, engine, names


def _vehicle_fmu_label(study: Study, fmu_dir: str | None) -> str:
    """The vehicle FMUs the co-simulation will run (``VehiclePlan.label``), checked now."""
    vehicle, _ = locate_fmus(fmu_dir or study.engine.fmu_dir or None,
                             n_contacts=train_layout(study.train.cars).n_contacts,
                             fmi=study.engine.fmi)
    return vehicle_plan(study, vehicle).label


def _bridge_fmu_label(study: Study, fmu_dir: str | None) -> str:
    """The bridge FMU the co-simulation will run (``"native"`` or ``"python"``), checked now."""
    _, bridge = locate_fmus(fmu_dir or study.engine.fmu_dir or None,
                            n_contacts=train_layout(study.train.cars).n_contacts,
                            fmi=study.engine.fmi)
    return bridge_choice(study, bridge)[1]


def _check_size(study: Study, engine: str | None, settings: StochasticSettings | None,
                n_samples: int, n_dim: int, setting: str, out) -> None:
    """Refuse, before the points are drawn, a study that cannot fit (:mod:`.budget`).

    ``setting`` is ``points`` for PDEM (every history kept, the GPDEE reads them) and
    ``samples`` for MCS (histories of the first ``keep_samples``, statistics streamed)."""
    check_output_folder(out, "out")
    settings = settings or StochasticSettings()
    study, engine, names = _prepare(study, engine, settings)
    batch = settings.batch_size or (min(50, n_samples) if engine_class(engine).supports_batch
                                    else 1)
    pdem = setting == "points"
    kept = n_samples if pdem else default_keep_samples("mcs", n_samples) \
        if settings.keep_samples is None else min(n_samples, int(settings.keep_samples))
    check_budget(estimate(study, n_samples=n_samples, n_dim=n_dim, n_channels=len(names),
                          n_grid=settings.n_grid if pdem else 0, batch=batch, engine=engine,
                          kept=kept, value_bytes=study.output.precision // 8),
                 steps=step_setting(study), samples=setting, out=out)


#: Seconds between checkpoints of a study's running statistics and ``done`` marks (a killed
#: run recomputes at most the samples of the last few seconds).
CHECKPOINT_SECONDS = 2.0


def _pdf_steps(n_steps: int, pdf_every: int) -> np.ndarray:
    """Indices of the stored density instants: every ``pdf_every``-th step and the last."""
    keep = np.arange(0, n_steps, pdf_every)
    if keep[-1] != n_steps - 1:
        keep = np.append(keep, n_steps - 1)
    return keep


class _RunningStatistics:
    """The sink of a study: every arriving sample is folded into float64 running statistics.

    Per channel: the weighted moments (:class:`pdem.streaming.WeightedMoments`), the maximum
    ``max_t |X|`` of every sample and, for MCS, the histogram at the density instants
    (:class:`pdem.streaming.AlignedHistogram`); the history itself is handed to the writer,
    which stores it (rounded to the file's precision) for the first ``keep_samples`` samples.
    The state lives in ``channels/<name>/running/`` and is rewritten, together with the
    ``done`` marks of the samples it includes, every :data:`CHECKPOINT_SECONDS` and when the
    run stops for any reason; a resumed run restores it, so its statistics equal those of an
    uninterrupted run.
    """

    def __init__(self, writer: ResultWriter, names: Sequence[str], probabilities: np.ndarray,
                 n_steps: int, hist_steps: np.ndarray | None, n_bins: int):
        from pdem.streaming import AlignedHistogram, WeightedMoments

        self.writer = writer
        self.names = list(names)
        self.probabilities = probabilities
        self.hist_steps = hist_steps
        self.moments, self.maxima, self.hist = {}, {}, {}
        self.pending: list[int] = []
        self.last = time.perf_counter()
        n_done = int(writer.done_mask.sum())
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


def _run(study: Study, method: str, points: np.ndarray, probabilities: np.ndarray,
         meta: dict, *, engine: str | None, workers: int, scheduler, out, figures,
         settings: StochasticSettings | None, overwrite: bool, progress: bool,
         pool=None) -> StochasticOutcome:
    """Check everything that can be checked, then run under the output's lock."""
    settings = settings or StochasticSettings()
    study, engine, names = _prepare(study, engine, settings)
    settings = replace(settings, extreme=extreme_estimator(study, method, settings.extreme))
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise StudyError("workers", f"must be a positive integer, got {workers!r}")
    path = Path(out)
    if path.suffix not in (".h5", ".hdf5"):
        raise StudyError("out", f"must be an HDF5 file name ending in .h5, got {out}")
    if figures is not None:
        check_figure_folder(figures, "figures")
    check_output_folder(path, "out")
    fmus = fmu_record(study, settings.fmu_dir) if engine_class(engine).runs_fmus else "[]"
    meta = dict(meta, fmus=fmus)
    with output_lock(path, "out"):
        return _run_locked(study, method, points, probabilities, meta, engine=engine,
                           workers=workers, scheduler=scheduler, out=out, figures=figures,
                           settings=settings, overwrite=overwrite, progress=progress, pool=pool)


def check_figure_folder(folder, setting: str) -> Path:
    """Refuse, before any computation, a figure folder that is a file or cannot be made."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise StudyError(setting, f"{folder} is an existing file, not a folder for figures")
    check_output_folder(folder / "figure.png", setting)
    return folder


def _run_locked(study: Study, method: str, points: np.ndarray, probabilities: np.ndarray,
                meta: dict, *, engine: str | None, workers: int, scheduler, out, figures,
                settings: StochasticSettings | None, overwrite: bool, progress: bool,
                pool=None) -> StochasticOutcome:
    settings = settings or StochasticSettings()
    study, engine, names = _prepare(study, engine, settings)
    path = Path(out)
    n = points.shape[0]
    attrs = dict(meta)
    if engine_class(engine).runs_fmus:  # which vehicle FMUs; a bad [train.fmus] stops here
        attrs["vehicle_fmu"] = _vehicle_fmu_label(study, settings.fmu_dir)
        attrs["bridge_fmu"] = _bridge_fmu_label(study, settings.fmu_dir)
    keep = settings.keep_samples
    if keep is None:
        keep = default_keep_samples(method, n)
    if method == "pdem" and keep != n:
        raise StudyError("keep_samples", f"a PDEM study keeps every history (its GPDEE needs "
                                           f"them): {n}, got {keep}")
    keep = min(int(keep), n)
    meta = {**meta, "keep_samples": keep}
    attrs["keep_samples"] = keep
    if path.exists() and not overwrite:
        check_resumable(path, study.stored_toml_text, meta, points)
    grid = time_grid(study)
    catalogue = _catalogue(study)
    own_pool = pool is None and scheduler is None and int(workers) > 1
    if own_pool:  # start the workers now: they import while this process opens the file
        pool = WorkerPool(int(workers), preload=(__name__,))
    writer = ResultWriter(path, study_toml=study.stored_toml_text, engine=engine,
                          coupling=engine_class(engine).coupling_label(study),
                          time=grid.times, front_position=grid.front_positions,
                          channels={c: (catalogue[c].unit, catalogue[c].description)
                                    for c in names},
                          n_samples=n, attrs=attrs, resume=not overwrite,
                          precision=study.output.precision, keep_samples=keep)
    outcome = StochasticOutcome(path=path, n_samples=n)
    try:
        writer.write_points(points, probabilities)
        pending = writer.pending()
        logger.info("%s: %d of %d samples to compute (%s engine)", method, len(pending), n,
                    engine)
        n_workers = 1 if scheduler is not None else (pool.workers if pool else int(workers))
        if settings.batch_size is not None:
            batch = int(settings.batch_size)
        elif engine_class(engine).supports_batch:
            batch = max(1, min(50, math.ceil(len(pending) / n_workers))) if pending else 1
        else:
            batch = 1
        config = DriverConfig(workers=int(workers), scheduler=scheduler, batch_size=batch,
                              progress=progress, description=f"{method} ({engine})", pool=pool)
        factory = TrainBridgeFactory(study, engine, tuple(names), settings.fmu_dir)
        hist_steps = _pdf_steps(grid.times.size, settings.pdf_every) if method == "mcs" \
            else None
        sink = _RunningStatistics(writer, names, probabilities, grid.times.size, hist_steps,
                                  settings.n_grid)
        t0 = time.perf_counter()
        try:
            report = run_samples(factory, points, pending, sink, config, total=n)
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
        computed = _write_statistics(writer, method, names, grid.times, grid.front_positions,
                                     probabilities, settings, running=sink,
                                     pool=pool if scheduler is None else None,
                                     limits={n: channel_limits(n, study) for n in names})
        outcome.statistics_wall_time = time.perf_counter() - t1
        if computed:
            writer.set_attrs(statistics_wall_time=outcome.statistics_wall_time)
    finally:
        writer.close()
        if own_pool:
            pool.close()
    if figures is not None:
        outcome.figures = plot_stochastic(path, figures)
    return outcome


def _channel_statistics(name: str, values: np.ndarray | None, times: np.ndarray,
                        front: np.ndarray, probabilities: np.ndarray, method: str,
                        settings: StochasticSettings,
                        limits: Sequence[tuple[str, float]] | None = None,
                        moments: tuple | None = None,
                        maxima: np.ndarray | None = None) -> tuple[dict, dict]:
    """Moments, GPDEE density (PDEM) and extreme value of one channel.

    Parameters
    ----------
    values : ndarray, shape (n_samples, n_steps), or None
        The stored histories (any float type; the GPDEE runs in float64); only needed for the
        density, or when ``moments`` or ``maxima`` are not given.
    times, front : ndarray, shape (n_steps,)
    probabilities : ndarray, shape (n_samples,)
    limits : sequence of (str, float), optional
        Default :func:`channel_limits` of ``name``.
    moments : (ndarray, ndarray), each shape (n_steps,), optional
        The weighted mean and std, accumulated in float64 as the samples arrived (default:
        computed from ``values``).
    maxima : ndarray, shape (n_samples,), optional
        ``max_t |X_q|`` of every sample (default: from ``values``).

    Returns
    -------
    arrays : dict
        Dataset name (relative to ``channels/<name>/``) → array.
    attrs : dict
        Attributes of ``extreme`` and the GPDEE figures.
    """
    h = float(times[1] - times[0])
    keep = _pdf_steps(times.size, settings.pdf_every)
    if values is not None:
        values = np.asarray(values, dtype=float)
    mean, std = weighted_moments(values, probabilities) if moments is None else moments
    stats = {"mean": mean, "std": std}
    attrs: dict = {}
    if settings.densities is None:
        wants_density = not indices.is_index(name)
    else:
        wants_density = any(fnmatchcase(name, pattern) for pattern in settings.densities)
    if method == "pdem" and wants_density:
        t0 = time.perf_counter()
        offset = mean if settings.center else np.zeros_like(mean)
        centred = values - offset
        rates = np.gradient(centred, h, axis=1)
        dens = solve(centred, rates, times, probabilities, n_grid=settings.n_grid,
                     margin=settings.margin, limiter=settings.limiter)
        attrs["gpdee_seconds"] = time.perf_counter() - t0
        attrs["gpdee_max_substeps"] = int(dens.substeps.max())
        if settings.center:
            grid, pdf = _shift_density(dens.grid, dens.pdf[keep], offset[keep], settings.n_grid)
        else:
            grid, pdf = dens.grid, dens.pdf[keep]
        stats.update(pdf=pdf, pdf_grid=grid, pdf_time=times[keep],
                     pdf_front_position=front[keep], pdf_absorbed=dens.absorbed[keep],
                     pdf_mean=dens.mean + offset, pdf_std=dens.std)
    if maxima is None:
        maxima = indices.peak_over_passage(name, values)
    limits = channel_limits(name) if limits is None else limits
    lim = np.array([v for _, v in limits], dtype=float)
    if _closure(name, method, settings):
        closure = gaussian_closure_maxima(values, probabilities, int(settings.closure_paths))
        stats["extreme/closure_maxima"] = closure
        attrs.update(estimator="gaussian-closure", closure_paths=int(settings.closure_paths))
        ev = histogram_extreme_value(closure, n_grid=settings.n_grid, margin=settings.margin)
    else:
        attrs["estimator"] = "samples"
        ev = extreme_value(maxima, probabilities, n_grid=settings.n_grid, margin=settings.margin,
                           limiter=settings.limiter)
    stats.update({
        "extreme/maxima": maxima, "extreme/grid": ev.grid, "extreme/pdf": ev.pdf,
        "extreme/cdf": ev.cdf, "extreme/limits": lim,
        "extreme/exceedance": np.array([ev.exceedance(v) for v in lim]),
        "extreme/exceedance_samples": np.array(
            [float(probabilities @ (maxima > v)) for v in lim]),
    })
    attrs.update(mean=ev.mean, std=ev.std, absorbed=ev.absorbed)
    return stats, attrs


def _closure(name: str, method: str, settings: StochasticSettings) -> bool:
    """Whether the channel's maximum is estimated by the Gaussian closure."""
    return method == "pdem" and settings.extreme == "gaussian" and not indices.is_index(name)


def _shift_density(grid: np.ndarray, pdf: np.ndarray, offset: np.ndarray,
                   n_grid: int) -> tuple[np.ndarray, np.ndarray]:
    """``p(x − offset_k)`` on one fixed grid covering every shifted support, mass-conserving.

    Parameters
    ----------
    grid : ndarray, shape (n_src,)
        Uniform grid of the centred density (cells centred on the nodes).
    pdf : ndarray, shape (n_times, n_src)
    offset : ndarray, shape (n_times,)
    n_grid : int
        Nodes of the output grid.

    Returns
    -------
    out_grid : ndarray, shape (n_grid,)
    out_pdf : ndarray, shape (n_times, n_grid)
        Cell averages of the shifted density: the cumulative mass at the source cell edges is
        interpolated linearly at the target cell edges, so every target row holds exactly the
        source row's mass (the target covers the source support).
    """
    ds = float(grid[1] - grid[0])
    lo = float(offset.min()) + grid[0] - ds
    hi = float(offset.max()) + grid[-1] + ds
    out = np.linspace(lo, hi, int(n_grid))
    dx = float(out[1] - out[0])
    out_edges = np.concatenate([out - 0.5 * dx, [out[-1] + 0.5 * dx]])
    src_edges = np.concatenate([grid - 0.5 * ds, [grid[-1] + 0.5 * ds]])
    res = np.empty((pdf.shape[0], out.size))
    for k in range(pdf.shape[0]):
        cum = np.concatenate([[0.0], np.cumsum(pdf[k]) * ds])
        c = np.interp(out_edges - offset[k], src_edges, cum)
        res[k] = np.diff(c) / dx
    return out, res


def extreme_estimator(study: Study, method: str, extreme: str) -> str:
    """``"samples"`` or ``"gaussian"``: what :attr:`StochasticSettings.extreme` means here.

    Raises
    ------
    StudyError
        The closure asked for where it is not exact: an MCS (its maxima are its estimate), or a
        model whose equations are not declared linear in the irregularity (the monolithic
        engine's :attr:`~orchestrator.engines.base.Engine.linear_in_irregularity`, the
        declaration PEM relies on too).
    """
    if extreme == "auto":
        return "gaussian" if method == "pdem" and \
            study.track.representation == "random-function" else "samples"
    if extreme == "gaussian":
        if method != "pdem":
            raise StudyError("extreme", "the Gaussian closure estimates the maximum from "
                                        "PDEM points; an MCS's own maxima are its estimate")
        if not engine_class("monolithic").linear_in_irregularity:
            raise StudyError("extreme", "'gaussian' needs a model linear in the irregularity, "
                                        "and the monolithic engine does not declare it")
    return extreme


def statistics_key(method: str, settings: StochasticSettings) -> str:
    """The settings that statistics depend on, as JSON (root ``statistics_settings``)."""
    import json

    return json.dumps({"method": method, "n_grid": int(settings.n_grid),
                       "margin": float(settings.margin), "limiter": settings.limiter,
                       "pdf_every": int(settings.pdf_every), "center": bool(settings.center),
                       "densities": None if settings.densities is None
                       else list(settings.densities),
                       # only when used, so that files written before the closure keep their key
                       **({"extreme": "gaussian", "closure_paths": int(settings.closure_paths)}
                          if settings.extreme == "gaussian" else {})}, sort_keys=True)


def _write_statistics(writer: ResultWriter, method: str, names: Sequence[str],
                      times: np.ndarray, front: np.ndarray, probabilities: np.ndarray,
                      settings: StochasticSettings, running: "_RunningStatistics",
                      pool=None,
                      limits: Mapping[str, Sequence[tuple[str, float]]] | None = None) -> int:
    """Statistics of the channels not yet final; the GPDEE of one channel per worker of
    ``pool`` if given.

    The moments, maxima and MCS histogram come from the running (float64) statistics; the
    stored histories are read only for the GPDEE, one channel at a time. Each channel's
    statistics are swapped in at once and marked final (:meth:`ResultWriter.swap_statistics`);
    channels already final for these settings are skipped, so a rerun after an interruption
    computes only the others. ``limits``: channel name → its limits (default
    :func:`channel_limits` of the name). Returns the number of channels computed.
    """
    limits = {n: (channel_limits(n) if limits is None or n not in limits else tuple(limits[n]))
              for n in names}
    key = statistics_key(method, settings)
    if writer.attr("statistics_settings") != key:
        writer.set_attrs(statistics_settings=key, statistics_complete=False)
        writer.flush()
    names = [n for n in names
             if writer.attr("statistics_complete", path=f"channels/{n}") != key]
    if not names:
        writer.set_attrs(statistics_complete=True)
        return 0

    def store(name: str, stats: dict, attrs: dict) -> None:
        if "gpdee_seconds" in attrs:
            logger.info("GPDEE %s: %.1f s, up to %d sub-steps per step", name,
                        attrs["gpdee_seconds"], attrs["gpdee_max_substeps"])
        node_attrs = {"extreme": {k: attrs[k] for k in ("mean", "std", "absorbed",
                                                        "estimator", "closure_paths")
                                  if k in attrs},
                      "extreme/limits": {"labels": ";".join(
                          label for label, _ in limits[name])}}
        if "gpdee_seconds" in attrs:
            node_attrs["pdf"] = {"gpdee_seconds": attrs["gpdee_seconds"]}
        writer.swap_statistics(name, stats, node_attrs, key)

    def job(name: str) -> tuple:
        wants_density = method == "pdem" and (settings.densities is None or any(
            fnmatchcase(name, pattern) for pattern in settings.densities))
        needs = wants_density or _closure(name, method, settings)
        values = writer.read(f"channels/{name}/samples") if needs else None
        run = running.statistics(name, times, front)
        return (name, values, times, front, probabilities, method, settings, limits[name],
                run["moments"], run["maxima"]), run.get("hist", {})

    if pool is None or method != "pdem" or len(names) < 2:
        for name in names:
            args, extra = job(name)
            stats, attrs = _channel_statistics(*args)
            store(name, {**stats, **extra}, attrs)
    else:
        import concurrent.futures as cf

        futures = {}
        for name in names:
            args, extra = job(name)
            futures[pool.submit(_channel_statistics, *args)] = (name, extra)
        for fut in cf.as_completed(futures):
            name, extra = futures[fut]
            stats, attrs = fut.result()
            store(name, {**stats, **extra}, attrs)
    writer.set_attrs(statistics_complete=True)
    writer.flush()
    return len(names)


def _pdem_points(model, n_points, point_set_name, seed):
    """Points and probabilities of a PDEM run (``theta``: the random-function points)."""
    rf = getattr(model, "representation", "shf") == "random-function"
    name = point_set_name or ("theta" if rf else "gp")
    if name == "theta":
        if not rf:
            raise StudyError("point_set", "'theta' needs track.representation = "
                                            "'random-function'")
        n = model.exact_points if n_points is None else n_points
        if isinstance(n, bool) or int(n) != n or n < 2:
            raise StudyError("points", f"must be an integer >= 2, got {n!r}")
        points, prob = model.theta_points(int(n))
        return name, points, prob
    n = 300 if n_points is None else n_points
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise StudyError("points", f"must be an integer >= 2, got {n!r}")
    try:
        points, prob = point_set(name, int(n), model.n_dim, rng=seed)
    except ValueError as exc:
        raise StudyError("point_set", str(exc)) from None
    if rf and np.any(points <= 0.0):
        raise StudyError("point_set", f"{name!r} has coordinates at 0, which the "
                                        "random-function representation's normal coordinates "
                                        "cannot take")
    return name, points, prob


def run_pdem(study: Study, *, out: str | Path, n_points: int | None = None,
             point_set_name: str | None = None,
             seed: int | None = None, engine: str | None = None, workers: int = 1,
             scheduler: Any = None, figures: str | Path | None = None,
             settings: StochasticSettings | None = None, overwrite: bool = False,
             progress: bool = True, pool: WorkerPool | None = None) -> StochasticOutcome:
    """The PDEM analysis: representative points → engine runs → GPDEE per channel.

    Parameters
    ----------
    study : Study
        Its track irregularity must be random; the point dimension is that of its SHF model.
    out : str or Path
        Result file (``.h5``); an existing compatible file is resumed.
    n_points : int, optional
        Number of representative points; default 300 (the paper), and ``2 N_total + 1`` for
        the ``theta`` points.
    point_set_name : str, optional
        A name of :data:`pdem.points.POINT_SETS` (``"gp"``: the paper's set, the default of
        the SHF representation) or ``"theta"`` (the random-function points, the default of
        ``track.representation = "random-function"``).
    seed : int, optional
        Seed of randomised point sets (sobol, gf, mc); unused by gp and rank-gp.
    engine : {"cosim", "monolithic"}, optional
        Default: the study's (cosim).
    workers : int
        Local worker processes (1: in-process).
    scheduler : str or distributed.Client, optional
        A dask.distributed scheduler to run the samples on instead.
    figures : str or Path, optional
        Also write the stochastic figures there.
    settings : StochasticSettings, optional
        Channels, GPDEE grid, pdf decimation, batching.
    overwrite : bool
        Replace an existing file instead of resuming it.
    progress : bool
        Progress bar.
    pool : pdem.study.WorkerPool, optional
        Live local workers to run on (a sweep passes one for all its studies); default: with
        ``workers > 1`` a pool is started for this call, for the samples and the GPDEE.

    Returns
    -------
    StochasticOutcome

    Raises
    ------
    StudyError, ResultFileError
        Bad input, or an existing file for other settings (names what differs).
    SampleFailureError
        Some samples failed (the others are written; a rerun retries the failed ones).
    """
    if seed is not None and (isinstance(seed, bool) or int(seed) != seed or seed < 0):
        raise StudyError("seed", f"must be a non-negative integer, got {seed!r}")
    model = irregularity_model(study)
    if model is None:
        raise StudyError("track.irregularity", "is 'none': PDEM needs a random irregularity")
    theta = point_set_name in (None, "theta") and \
        getattr(model, "representation", "shf") == "random-function"
    n_check = n_points if n_points is not None else (model.exact_points if theta else 300)
    if isinstance(n_check, bool) or int(n_check) != n_check or n_check < 2:
        raise StudyError("points", f"must be an integer >= 2, got {n_check!r}")
    _check_size(study, engine, settings, int(n_check), model.n_dim, "points", out)
    point_set_name, points, prob = _pdem_points(model, n_points, point_set_name, seed)
    meta = {"method": "pdem", "point_set": point_set_name, "n_samples": int(points.shape[0]),
            "point_seed": -1 if seed is None else int(seed)}
    return _run(study, "pdem", points, prob, meta, engine=engine, workers=workers,
                scheduler=scheduler, out=out, figures=figures, settings=settings,
                overwrite=overwrite, progress=progress, pool=pool)


def run_mcs(study: Study, *, out: str | Path, n_samples: int = 5000, seed: int = 0,
            engine: str | None = None, workers: int = 1, scheduler: Any = None,
            figures: str | Path | None = None, settings: StochasticSettings | None = None,
            overwrite: bool = False, progress: bool = True,
            pool: WorkerPool | None = None) -> StochasticOutcome:
    """Monte Carlo with the same model: independent uniform points, probabilities ``1/n``.

    Parameters are those of :func:`run_pdem`, with ``n_samples`` samples drawn from
    :func:`pdem.points.mc_points` with ``seed`` (block-seeded: the same seed and ``n`` give the
    same points on any number of workers). No GPDEE: the moments, the extreme values and a
    histogram of every channel at the density instants (``channels/<name>/hist`` ``(n_times,
    n_bins)`` [1/unit], ``hist_edges`` ``(n_bins + 1,)``, ``hist_time``,
    ``hist_front_position``: :class:`pdem.streaming.AlignedHistogram`) are accumulated over
    every sample; the histories of the first ``settings.keep_samples`` (default:
    :func:`default_keep_samples`) are stored.

    Returns
    -------
    StochasticOutcome
    """
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 2:
        raise StudyError("samples", f"must be an integer >= 2, got {n_samples!r}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise StudyError("seed", f"must be a non-negative integer, got {seed!r}")
    model = irregularity_model(study)
    if model is None:
        raise StudyError("track.irregularity", "is 'none': MCS needs a random irregularity")
    _check_size(study, engine, settings, int(n_samples), model.n_dim, "samples", out)
    points, prob = mc_points(int(n_samples), model.n_dim, rng=int(seed))
    meta = {"method": "mcs", "point_set": "mc", "n_samples": int(n_samples),
            "point_seed": int(seed)}
    return _run(study, "mcs", points, prob, meta, engine=engine, workers=workers,
                scheduler=scheduler, out=out, figures=figures, settings=settings,
                overwrite=overwrite, progress=progress, pool=pool)


# --------------------------------------------------------------------------------------------
# comparison
# --------------------------------------------------------------------------------------------
