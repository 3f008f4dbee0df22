"""PDEM and Monte Carlo studies of the train–bridge system, and their comparison.

The entry points. Each builds one :class:`~orchestrator.analysis.plan.StochasticPlan` from the
study and its settings (every check made there, before anything is computed) and runs it
(:func:`orchestrator.analysis.running.run_plan`). The pieces: :mod:`.plan` (settings, checks,
the plan), :mod:`.model` (the train–bridge system as a model for the generic driver
:func:`pdem.study.run_samples`), :mod:`.running` (the result file, the driver, the streaming
sink), :mod:`.statistics` (GPDEE, moments, extreme values per channel).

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
  for PDEM; for MCS every sample up to 1000 and the first 1000 beyond, unless
  ``StochasticSettings.keep_samples`` says otherwise: :func:`default_keep_samples`);
* ``channels/<name>/running/`` — the running statistics (:class:`~orchestrator.analysis.running.RunningStatistics`) of the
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
  ``Σ_q P_q [W_q > limit]``; group attributes ``mean``, ``std``, ``absorbed``, ``estimator``
  and ``n_runs``. Under the Gaussian closure also ``closure_maxima`` ``(closure_paths,)``, and
  ``exceedance`` is the fraction of those paths beyond each limit;
* PDEM with the closure and derived indices: ``basis/<name>/samples`` ``(n_samples, n_steps)``,
  the indices' inputs that are not stochastic channels (:mod:`.index_tails`).

The limits whose exceedance is reported are :func:`orchestrator.analysis.limits.channel_limits`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pdem.study import WorkerPool

from ..config.study import Study
from .model import BatchedTrainBridgeModel, TrainBridgeFactory, TrainBridgeModel
from .plan import DEFAULT_CHANNELS, DEFAULT_INDEX_CHANNELS, DEFAULT_SAMPLES, EXTREME_ESTIMATORS, \
    StochasticPlan, StochasticSettings, check_figure_folder, default_keep_samples, plan_mcs, \
    plan_pdem
from .running import StochasticOutcome, run_plan

__all__ = [
    "DEFAULT_CHANNELS",
    "DEFAULT_INDEX_CHANNELS",
    "EXTREME_ESTIMATORS",
    "StochasticSettings",
    "StochasticPlan",
    "StochasticOutcome",
    "TrainBridgeFactory",
    "TrainBridgeModel",
    "BatchedTrainBridgeModel",
    "check_figure_folder",
    "default_keep_samples",
    "run_pdem",
    "run_mcs",
]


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
    plan = plan_pdem(study, out=out, n_points=n_points, point_set_name=point_set_name,
                     seed=seed, engine=engine, workers=workers, scheduler=scheduler,
                     figures=figures, settings=settings)
    return run_plan(plan, out=out, workers=workers, scheduler=scheduler, figures=figures,
                    overwrite=overwrite, progress=progress, pool=pool)


def run_mcs(study: Study, *, out: str | Path, n_samples: int = DEFAULT_SAMPLES, seed: int = 0,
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
    plan = plan_mcs(study, out=out, n_samples=n_samples, seed=seed, engine=engine,
                    workers=workers, scheduler=scheduler, figures=figures, settings=settings)
    return run_plan(plan, out=out, workers=workers, scheduler=scheduler, figures=figures,
                    overwrite=overwrite, progress=progress, pool=pool)
