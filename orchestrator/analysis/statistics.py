"""The statistics of a PDEM or MCS study's channels, written to its result file.

Per channel (:func:`channel_statistics`): the moments and maxima from the running (float64)
statistics of :class:`~orchestrator.analysis.running.RunningStatistics`; for PDEM the GPDEE
density of the channels the plan names (rates by ``numpy.gradient``, solved for the response
centred on its mean and shifted back, :func:`pdem.gpdee.shift_density`); the extreme value
over the passage with the Eurocode limits' exceedance probabilities (the points' own maxima
or, when the plan says so, the Gaussian closure (a derived index's closure evaluates the
index on the Gaussian paths of its inputs, :mod:`.index_tails`; with random parameters a
mixture, one Gaussian process per parameter point) or, for a Hertz study, the
linear companion as control variate: :mod:`orchestrator.analysis.companion`,
:mod:`pdem.control_variate`). :func:`write_statistics` swaps each channel's
statistics into the file at once and marks it final.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

import numpy as np

from pdem.control_variate import control_variate_extreme
from pdem.extremes import gaussian_closure_maxima, histogram_extreme_value
from pdem.gpdee import ExtremeValueResult, extreme_value, shift_density, solve, uniform_grid
from pdem.study import weighted_moments

from ..coupling import indices
from ..io.results import ResultWriter
from .index_tails import index_path_maxima
from .limits import channel_limits
from .plan import StochasticPlan, StochasticSettings

logger = logging.getLogger(__name__)

__all__ = ["pdf_steps", "channel_statistics", "write_statistics", "CONTROL_LEVELS"]

#: Quantile levels of the maximum stored by the control-variate estimator, with intervals.
CONTROL_LEVELS = (0.5, 0.9, 0.99)


def pdf_steps(n_steps: int, pdf_every: int) -> np.ndarray:
    """Indices of the stored density instants: every ``pdf_every``-th step and the last."""
    keep = np.arange(0, n_steps, pdf_every)
    if keep[-1] != n_steps - 1:
        keep = np.append(keep, n_steps - 1)
    return keep


def channel_statistics(name: str, values: np.ndarray | None, times: np.ndarray,
                       front: np.ndarray, probabilities: np.ndarray,
                       settings: StochasticSettings, *, density: bool, closure: bool,
                       limits: Sequence[tuple[str, float]] | None = None,
                       moments: tuple | None = None,
                       maxima: np.ndarray | None = None,
                       control: tuple | None = None,
                       closure_maxima: np.ndarray | None = None,
                       groups: np.ndarray | None = None) -> tuple[dict, dict]:
    """Moments, GPDEE density and extreme value of one channel.

    Parameters
    ----------
    values : ndarray, shape (n_samples, n_steps), or None
        The stored histories (any float type; the GPDEE runs in float64); only needed for the
        density and the closure, or when ``moments`` or ``maxima`` are not given.
    times, front : ndarray, shape (n_steps,)
    probabilities : ndarray, shape (n_samples,)
    settings : StochasticSettings
        The GPDEE grid, limiter, centring, density decimation, closure paths.
    density : bool
        Solve the GPDEE (:attr:`StochasticPlan.densities`).
    closure : bool
        Estimate the maximum by the Gaussian closure (:meth:`StochasticPlan.closure`).
    limits : sequence of (str, float), optional
        Default :func:`channel_limits` of ``name``.
    moments : (ndarray, ndarray), each shape (n_steps,), optional
        The weighted mean and std, accumulated in float64 as the samples arrived (default:
        computed from ``values``).
    maxima : ndarray, shape (n_samples,), optional
        ``max_t |X_q|`` of every sample (default: from ``values``).
    control : (ndarray, ndarray, int), optional
        Estimate the maximum with the linear companion as control variate: its maxima on the
        samples' own points (n_samples,), on independent extra points (n_extra,), and the
        companion's engine runs (:class:`~orchestrator.analysis.companion.LinearCompanion`).
    closure_maxima : ndarray, shape (n_paths,), optional
        The closure's maxima computed elsewhere (a derived index's, on the Gaussian paths of
        its inputs: :func:`~orchestrator.analysis.index_tails.index_path_maxima`); default:
        :func:`pdem.extremes.gaussian_closure_maxima` of ``values``.
    groups : ndarray of int, shape (n_samples,), optional
        The samples' parameter points (:attr:`StochasticPlan.closure_groups`): the closure is
        then the mixture of one Gaussian process per parameter point.

    Returns
    -------
    arrays : dict
        Dataset name (relative to ``channels/<name>/``) → array.
    attrs : dict
        Attributes of ``extreme`` and the GPDEE figures.
    """
    h = float(times[1] - times[0])
    keep = pdf_steps(times.size, settings.pdf_every)
    if values is not None:
        values = np.asarray(values, dtype=float)
    mean, std = weighted_moments(values, probabilities) if moments is None else moments
    stats = {"mean": mean, "std": std}
    attrs: dict = {}
    if density:
        t0 = time.perf_counter()
        offset = mean if settings.center else np.zeros_like(mean)
        centred = values - offset
        rates = np.gradient(centred, h, axis=1)
        dens = solve(centred, rates, times, probabilities, n_grid=settings.n_grid,
                     margin=settings.margin, limiter=settings.limiter)
        attrs["gpdee_seconds"] = time.perf_counter() - t0
        attrs["gpdee_max_substeps"] = int(dens.substeps.max())
        if settings.center:
            grid, pdf = shift_density(dens.grid, dens.pdf[keep], offset[keep], settings.n_grid)
        else:
            grid, pdf = dens.grid, dens.pdf[keep]
        stats.update(pdf=pdf, pdf_grid=grid, pdf_time=times[keep],
                     pdf_front_position=front[keep], pdf_absorbed=dens.absorbed[keep],
                     pdf_mean=dens.mean + offset, pdf_std=dens.std)
    if maxima is None:
        maxima = indices.peak_over_passage(name, values)
    limits = channel_limits(name) if limits is None else limits
    lim = np.array([v for _, v in limits], dtype=float)
    attrs["n_runs"] = int(np.asarray(probabilities).size)  # one engine run per sample
    cv = None
    if control is not None:
        x_pairs, x_extra, n_linear = control
        lo, hi = min(0.0, float(np.min(maxima))), max(0.0, float(np.max(maxima)))
        grid = uniform_grid(lo, hi, settings.n_grid, settings.margin)
        dx = float(grid[1] - grid[0])
        cv = control_variate_extreme(maxima, x_pairs, x_extra, probabilities,
                                     levels=CONTROL_LEVELS, limits=lim, grid=grid + 0.5 * dx)
        ev = _control_variate_density(grid, cv.cdf)
        stats.update({"extreme/companion_maxima": np.asarray(x_pairs),
                      "extreme/companion_extra_maxima": np.asarray(x_extra),
                      "extreme/quantile_levels": cv.levels, "extreme/quantiles": cv.quantiles,
                      "extreme/quantiles_low": cv.quantiles_low,
                      "extreme/quantiles_high": cv.quantiles_high,
                      "extreme/exceedance_low": cv.exceedance_low,
                      "extreme/exceedance_high": cv.exceedance_high})
        attrs.update(estimator="control-variate", n_linear_runs=int(n_linear),
                     closure_paths=int(np.size(x_extra)), correlation=cv.correlation)
        exceedance = cv.exceedance
    elif closure:
        paths = closure_maxima if closure_maxima is not None else \
            gaussian_closure_maxima(values, probabilities, int(settings.closure_paths),
                                    groups=groups)
        stats["extreme/closure_maxima"] = paths
        attrs.update(estimator="gaussian-closure", closure_paths=int(paths.size))
        ev = histogram_extreme_value(paths, n_grid=settings.n_grid, margin=settings.margin)
        exceedance = np.array([float(np.mean(paths > v)) for v in lim])  # the paths' own
    else:
        attrs["estimator"] = "samples"
        ev = extreme_value(maxima, probabilities, n_grid=settings.n_grid, margin=settings.margin,
                           limiter=settings.limiter)
        exceedance = np.array([ev.exceedance(v) for v in lim])
    stats.update({
        "extreme/maxima": maxima, "extreme/grid": ev.grid, "extreme/pdf": ev.pdf,
        "extreme/cdf": ev.cdf, "extreme/limits": lim, "extreme/exceedance": exceedance,
        "extreme/exceedance_samples": np.array(
            [float(probabilities @ (maxima > v)) for v in lim]),
    })
    attrs.update(mean=ev.mean, std=ev.std, absorbed=ev.absorbed)
    return stats, attrs


def _control_variate_density(grid: np.ndarray, cdf: np.ndarray) -> ExtremeValueResult:
    """The control-variate distribution of the maximum on the extreme-value grid of the other
    estimators (:func:`pdem.gpdee.uniform_grid` over the samples' maxima, cells centred on the
    nodes), from ``F̂`` at the cells' upper edges; the density is its differences."""
    dx = float(grid[1] - grid[0])
    pdf = np.diff(np.concatenate([[0.0], cdf])) / dx
    mean = float(dx * pdf @ grid)
    std = float(np.sqrt(max(dx * pdf @ (grid - mean) ** 2, 0.0)))
    return ExtremeValueResult(grid=grid, pdf=pdf, cdf=cdf, mean=mean, std=std,
                              absorbed=float(1.0 - cdf[-1]), limit=None,
                              exceedance_probability=None)


def _group_contexts(plan: StochasticPlan) -> list | None:
    """The index context of each parameter point of the closure's mixture (its cars' static
    wheel loads follow their masses, A188), or None without one."""
    groups = plan.closure_groups
    if groups is None:
        return None
    first = np.searchsorted(groups, np.arange(int(groups.max()) + 1))  # ordered by point
    u = plan.points[first, plan.joint.n_irr:]
    return [indices.IndexContext.from_study(plan.random.apply(plan.study, row))
            for row in plan.random.values(u)]


def _channel_task(args: tuple, kwargs: dict) -> tuple[dict, dict]:
    """:func:`channel_statistics` as one picklable pool task."""
    return channel_statistics(*args, **kwargs)


def _companion_maxima(plan: StochasticPlan, names: Sequence[str]) -> dict:
    """Per channel, the linear companion's maxima on the plan's points and on
    ``closure_paths`` independent points, and its run count (the control variate's inputs)."""
    from .companion import LinearCompanion

    t0 = time.perf_counter()
    companion = LinearCompanion(plan.study, plan.irregularity_model, names)
    pairs = companion.maxima(plan.points)
    extra = companion.exact_maxima(int(plan.settings.closure_paths), seed=0)
    logger.info("linear companion: %d runs, maxima on %d + %d points, %.1f s",
                companion.n_runs, plan.n_samples, int(plan.settings.closure_paths),
                time.perf_counter() - t0)
    return {n: (pairs[n], extra[n], companion.n_runs) for n in names}


def write_statistics(writer: ResultWriter, plan: StochasticPlan, running, pool=None,
                     histories=None) -> int:
    """Statistics of the plan's channels not yet final; the GPDEE of one channel per worker
    of ``pool`` if given.

    The moments, maxima and MCS histogram come from ``running``
    (:class:`~orchestrator.analysis.running.RunningStatistics`); histories are needed only for
    the GPDEE and the closure, one channel at a time: from ``histories(name)`` when it has
    them (the run's in memory), else read from the file. Each channel's statistics are
    swapped in at once and marked final (:meth:`ResultWriter.swap_statistics`); channels
    already final for these settings are skipped, so a rerun after an interruption computes
    only the others. Returns the number of channels computed.
    """
    key = plan.statistics_key
    times, front = plan.grid.times, plan.grid.front_positions
    if writer.attr("statistics_settings") != key:
        writer.set_attrs(statistics_settings=key, statistics_complete=False)
        writer.flush()
    names = [n for n in plan.channels
             if writer.attr("statistics_complete", path=f"channels/{n}") != key]
    if not names:
        writer.set_attrs(statistics_complete=True)
        return 0

    def store(name: str, stats: dict, attrs: dict) -> None:
        if "gpdee_seconds" in attrs:
            logger.info("GPDEE %s: %.1f s, up to %d sub-steps per step", name,
                        attrs["gpdee_seconds"], attrs["gpdee_max_substeps"])
        node_attrs = {"extreme": {k: attrs[k] for k in ("mean", "std", "absorbed",
                                                        "estimator", "closure_paths", "n_runs",
                                                        "n_linear_runs", "correlation")
                                  if k in attrs},
                      "extreme/limits": {"labels": ";".join(
                          label for label, _ in plan.limits[name])}}
        if "gpdee_seconds" in attrs:
            node_attrs["pdf"] = {"gpdee_seconds": attrs["gpdee_seconds"]}
        writer.swap_statistics(name, stats, node_attrs, key)

    companion = _companion_maxima(plan, names) if plan.control_variate else {}

    def history(name: str) -> np.ndarray:
        values = histories(name) if histories is not None else None
        if values is None:
            group = "basis" if name in plan.basis_channels else "channels"
            values = writer.read(f"{group}/{name}/samples")
        return values

    # the indices' maxima on the Gaussian paths of their inputs, all at once (same paths)
    tails = [n for n in names if n in plan.index_channels and plan.closure(n)]
    index_maxima: dict = {}

    def compute_tails() -> None:
        if not tails:
            return
        t0 = time.perf_counter()
        inputs = indices.engine_channels(tails)
        index_maxima.update(index_path_maxima(
            tails, {c: history(c) for c in inputs}, plan.probabilities,
            indices.IndexContext.from_study(plan.study), int(plan.settings.closure_paths),
            groups=plan.closure_groups, group_contexts=_group_contexts(plan)))
        elapsed = time.perf_counter() - t0
        logger.info("indices on %d Gaussian paths: %.1f s", plan.settings.closure_paths, elapsed)
        writer.set_attrs(index_tail_seconds=elapsed)

    def job(name: str) -> tuple:
        density, closure = name in plan.densities, plan.closure(name)
        values = None
        if density or (closure and name not in index_maxima):
            values = history(name)
        run = running.statistics(name, times, front)
        return ((name, values, times, front, plan.probabilities, plan.settings),
                dict(density=density, closure=closure, limits=plan.limits[name],
                     moments=run["moments"], maxima=run["maxima"],
                     control=companion.get(name),
                     closure_maxima=index_maxima.get(name),
                     groups=plan.closure_groups if closure else None), run.get("hist", {}))

    if pool is None or plan.method != "pdem" or len(names) < 2:
        compute_tails()
        for name in names:
            args, kwargs, extra = job(name)
            stats, attrs = channel_statistics(*args, **kwargs)
            store(name, {**stats, **extra}, attrs)
    else:
        import concurrent.futures as cf

        # the workers start on the channels that need no index paths, the GPDEE ones first,
        # while this process evaluates the indices on their paths
        first = sorted((n for n in names if n not in tails), key=lambda n: n not in
                       plan.densities)
        futures = {}

        def submit(name: str) -> None:
            args, kwargs, extra = job(name)
            futures[pool.submit(_channel_task, args, kwargs)] = (name, extra)

        for name in first:
            submit(name)
        compute_tails()
        for name in tails:
            submit(name)
        for fut in cf.as_completed(futures):
            name, extra = futures[fut]
            stats, attrs = fut.result()
            store(name, {**stats, **extra}, attrs)
    writer.set_attrs(statistics_complete=True)
    writer.flush()
    return len(names)
