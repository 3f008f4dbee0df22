"""Exact tails of the derived indices of a linear model, from the points' own runs.

The running-safety and comfort indices (:mod:`orchestrator.coupling.indices`) are nonlinear
functionals — ratios, the larger of two wheels, absolute values, running RMS values — of
recorded channels that are linear in the irregularity: the wheelset forces ``Fz``, ``Fy``,
``Mx`` and the car-body accelerations ``ay``, ``az``. When the points reproduce the second
moments exactly and the irregularity is Gaussian, those inputs are jointly the Gaussian process
of :mod:`pdem.tails`, so exact sample paths of all of them are matrix products on the points'
histories (the basis), and each index is evaluated on the paths (:func:`index_path_maxima`).

Every linear step of an index is applied to the basis before the paths are formed, since it
commutes with the paths' linear combination: the Sperling frequency weighting and the EN 12299
filters (zero initial state) act on the 301 histories once instead of on every path. What is
evaluated on the paths is only the nonlinear rest, by the functions
:func:`~orchestrator.coupling.indices.compute_indices` itself calls
(:func:`~orchestrator.coupling.indices.sperling_of_weighted`,
:func:`~orchestrator.coupling.indices.comfort_of_weighted`,
:func:`~orchestrator.coupling.indices.wheelset_index` of the two wheel loads, which are linear
in the wheelset's forces). On the points' own coefficients the paths are the points'
histories, and the indices equal those computed by the run (tests). The paths are formed in
float32 (round-off about 1e-7 of each input's level, far below the paths' sampling noise).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pdem.tails import GaussianBasis, mixture_path_functionals, path_functionals

from ..coupling import indices

__all__ = ["index_features", "indices_from_features", "index_path_maxima"]


def _features_of(name: str) -> dict[str, tuple[str, ...]]:
    """An index's features: key → what it is (the input channels and the linear operation)."""
    base, suffix = name.rsplit(".", 1)
    if suffix in ("sperling_z", "sperling_y"):
        channel = f"{base}.a{suffix[-1]}"
        return {f"{channel}:sperling": (channel, "sperling", suffix[-1])}
    if suffix == "comfort":
        return {f"{base}.ay:Wd": (f"{base}.ay", "Wd"), f"{base}.az:Wb": (f"{base}.az", "Wb")}
    if suffix == "lateral_force":
        return {f"{base}.Fy": ("Fy",)}
    return {f"{base}:P_L": ("P_L",), f"{base}:P_R": ("P_R",), f"{base}.Fy": ("Fy",)}


def _car(name: str) -> int:
    return int(name.split(".", 1)[0][3:])


def index_features(names: Sequence[str], histories: Mapping[str, np.ndarray],
                   context: indices.IndexContext) -> dict[str, np.ndarray]:
    """The linear features the indices ``names`` are computed from.

    Parameters
    ----------
    names : sequence of str
        Derived index channels.
    histories : mapping of str to ndarray, each shape (..., n_steps)
        The recorded inputs (:func:`~orchestrator.coupling.indices.index_inputs`).
    context : IndexContext
        Of a linear model (``no_pull`` false: a wheel load clipped at zero is not linear).

    Returns
    -------
    dict of str to ndarray, each shape (..., n_steps)
        Per wheelset ``"<wheelset>:P_L"``, ``"<wheelset>:P_R"`` (the wheel loads,
        :meth:`~orchestrator.coupling.indices.IndexContext.wheel_loads`) and its lateral force
        ``"<wheelset>.Fy"``; per body index the acceleration weighted as the index weights it,
        ``"<channel>:sperling"``, ``"<channel>:Wd"``, ``"<channel>:Wb"``.
    """
    if context.no_pull:
        raise ValueError("the indices' Gaussian paths need a linear model; these wheel loads "
                         "are clipped at zero (Hertz contact)")
    out: dict[str, np.ndarray] = {}
    for name in names:
        if not indices.is_index(name):
            raise KeyError(f"{name!r} is not a derived index channel")
        features = _features_of(name)
        if all(key in out for key in features):
            continue
        if name.rsplit(".", 2)[1] != "body":
            base = name.rsplit(".", 1)[0]
            fy = np.asarray(histories[f"{base}.Fy"], dtype=float)
            out[f"{base}.Fy"] = fy
            if f"{base}:P_L" in features:
                fz, mx = (np.asarray(histories[f"{base}.{c}"], dtype=float) for c in ("Fz", "Mx"))
                out[f"{base}:P_L"], out[f"{base}:P_R"] = context.wheel_loads(_car(name), fz, fy,
                                                                             mx)
            continue
        for key, (channel, weighting, *direction) in features.items():
            acc = np.asarray(histories[channel], dtype=float)
            out[key] = indices.sperling_weighted(acc, context.dt, direction[0]) \
                if weighting == "sperling" else indices.weighted(acc, weighting, context.dt)
    return out


def indices_from_features(names: Sequence[str], features: Mapping[str, np.ndarray],
                          context: indices.IndexContext) -> dict[str, np.ndarray]:
    """The indices ``names`` from their features (:func:`index_features`, or paths of them).

    Returns
    -------
    dict of str to ndarray, each shape (..., n_steps)
        Equal to :func:`~orchestrator.coupling.indices.compute_indices` of the inputs the
        features came from.
    """
    out: dict[str, np.ndarray] = {}
    for name in names:
        base, suffix = name.rsplit(".", 1)
        keys = list(_features_of(name))
        if suffix == "comfort":
            out[name] = indices.comfort_of_weighted(features[keys[0]], features[keys[1]],
                                                    context.dt, context.window)
        elif suffix in ("sperling_z", "sperling_y"):
            out[name] = indices.sperling_of_weighted(features[keys[0]], context.dt,
                                                     context.window)
        elif suffix == "lateral_force":
            out[name] = np.abs(features[keys[0]])
        else:
            out[name] = indices.wheelset_index(
                suffix, features[keys[0]], features[keys[1]], features[keys[2]],
                context.static_wheel_load[_car(name) - 1], context.no_pull)
    return out


def index_path_maxima(names: Sequence[str], histories: Mapping[str, np.ndarray],
                      probabilities: np.ndarray, context: indices.IndexContext,
                      n_paths: int, seed: int = 0, chunk: int = 200,
                      groups: np.ndarray | None = None,
                      group_contexts: Sequence[indices.IndexContext] | None = None
                      ) -> dict[str, np.ndarray]:
    """The extreme value over the passage of every index on ``n_paths`` exact Gaussian paths.

    Parameters
    ----------
    names : sequence of str
        Derived index channels.
    histories : mapping of str to ndarray, each shape (n_points, n_steps)
        The points' histories of the indices' inputs.
    probabilities : ndarray, shape (n_points,)
        Points that reproduce the inputs' second moments exactly (the random-function points).
    context : IndexContext
    n_paths, seed, chunk
        As :func:`pdem.tails.path_functionals` (with the seed of the stored channels'
        closure, :func:`pdem.extremes.gaussian_closure_maxima`, the paths are the same
        Gaussian paths of the whole response).
    groups : ndarray of int, shape (n_points,), optional
        The points' parameter points with random parameters: the inputs are then a mixture of
        Gaussian processes, one per parameter point (:func:`pdem.tails.mixture_path_functionals`,
        as the stored channels' closure).
    group_contexts : sequence of IndexContext, optional
        With ``groups``: each parameter point's own context (its cars' static wheel loads,
        A188), default ``context`` for all.

    Returns
    -------
    dict of str to ndarray, each shape (n_paths,)
        :func:`~orchestrator.coupling.indices.peak_over_passage` of each index on each path.
    """
    def maxima_of(ctx: indices.IndexContext):
        def maxima(paths: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
            values = indices_from_features(names, paths, ctx)
            return {n: indices.peak_over_passage(n, values[n]) for n in names}
        return maxima

    # the features depend on the context through the contact geometry only (half_span, the
    # wheel radius), which no random parameter changes (A183): one set for every group; the
    # groups' static wheel loads enter the indices, evaluated per group on its paths
    features = index_features(names, histories, context)
    if groups is None:
        return path_functionals(GaussianBasis(features, probabilities, dtype=np.float32),
                                maxima_of(context), n_paths, seed=seed, chunk=chunk)
    contexts = list(group_contexts) if group_contexts is not None \
        else [context] * (int(np.max(groups)) + 1)
    return mixture_path_functionals(features, probabilities, groups,
                                    [maxima_of(ctx) for ctx in contexts], n_paths, seed=seed,
                                    chunk=chunk, dtype=np.float32)
