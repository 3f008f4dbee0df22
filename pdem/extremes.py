"""The distribution of the maximum of a response over time: a Gaussian closure, and its quantiles.

Why a closure. With points that reproduce the excitation's second moments exactly (e.g. those of
a fixed-frequency random-function representation of a Gaussian field) the weighted
samples reproduce every second moment of a linear response *exactly*, the covariance
``C(t, s)`` between any two instants included (discrete orthogonality holds for every pair of
coefficients, whatever instants they multiply). They do not reproduce the distribution of the
maximum ``W = max_t |X(t)|``: the samples are one-parameter family ``X(t; Θ)``, and the maximum
of such a family differs from that of the Gaussian process by a few per cent at the 99 %
quantile, however many Θ points are taken (``docs/validation.md``, "The maximum over the
passage"). When the excitation is Gaussian and the model linear, the response *is* the Gaussian
process with that mean and covariance, so its maximum can be sampled directly:

    X̃(t) = m(t) + Σ_q ζ_q √P_q (X_q(t) − m(t)),    ζ_q ~ N(0, 1) independent,

has mean ``m = Σ_q P_q X_q`` and covariance ``Σ_q P_q (X_q − m)(X_q − m)ᵀ`` — the points' own
weighted moments, which for exact points are the true ones. :func:`gaussian_closure_maxima`
returns the maxima of ``n_paths`` such paths (a matrix product per chunk of paths; no model
run). Their own sampling noise is that of a Monte Carlo of ``n_paths`` samples; it is the only
approximation when the points are exact, the model is linear and the excitation Gaussian. For a
nonlinear model, or a non-Gaussian excitation, the closure is wrong by construction and the
sample maxima (``extreme_value`` of :mod:`pdem.gpdee` on them) are the estimate. With random
parameters on a product design the response is Gaussian given the parameters only: the closure
is then a mixture, one Gaussian process per parameter point (``groups``).

:func:`weighted_quantiles` and :func:`bootstrap_quantiles` give the quantiles of a weighted
sample and a Monte Carlo sample's percentile-bootstrap interval, as a comparison of two
studies reports them. :func:`histogram_extreme_value` turns the closure's maxima into the distribution
of the extreme on a grid: with tens of thousands of equally likely paths the GPDEE of the
equivalent extreme-value process (:func:`pdem.gpdee.extreme_value`, whose cost grows with the
number of points times the grid's Courant number) would only smooth their histogram, at a
minute per channel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .gpdee import ExtremeValueResult, uniform_grid
from .tails import GaussianBasis, mixture_path_functionals, path_functionals

__all__ = ["gaussian_closure_maxima", "histogram_extreme_value", "weighted_quantiles",
           "bootstrap_quantiles"]


def gaussian_closure_maxima(samples: ArrayLike, probabilities: ArrayLike, n_paths: int,
                            seed: int = 0, chunk: int = 1000,
                            groups: ArrayLike | None = None) -> NDArray[np.float64]:
    """``max_t |X̃(t)|`` of Gaussian paths with the weighted mean and covariance of ``samples``.

    Parameters
    ----------
    samples : array_like, shape (n_points, n_steps)
        Histories ``X_q(t)`` of the representative points (any float type; the paths are formed
        in float64).
    probabilities : array_like, shape (n_points,)
        ``P_q``, non-negative, summing to 1.
    n_paths : int
        Number of Gaussian paths, ``>= 1``.
    seed : int
        Seed of :func:`numpy.random.default_rng` for the ``ζ`` (same seed, same maxima; the
        result does not depend on ``chunk``).
    chunk : int
        Paths formed at once (memory ``8 · chunk · n_steps`` bytes).
    groups : array_like of int, shape (n_points,), optional
        The points' mixture components (the parameter points of a product design with random
        parameters): each component is a Gaussian process of its own, with the weighted
        moments of its points, and the paths are a sample of the mixture
        (:func:`pdem.tails.mixture_path_functionals`). Default: one Gaussian process.

    Returns
    -------
    ndarray, shape (n_paths,)
        The maxima over the steps of ``|X̃|``, in the unit of ``samples``, equally weighted.
    """
    x = np.asarray(samples, dtype=float)
    p = np.asarray(probabilities, dtype=float)
    if x.ndim != 2 or p.shape != (x.shape[0],):
        raise ValueError(f"samples must be (n_points, n_steps) and probabilities (n_points,), "
                         f"got {x.shape} and {p.shape}")
    if np.any(p < 0) or not np.isclose(p.sum(), 1.0, rtol=0, atol=1e-9):
        raise ValueError("probabilities must be non-negative and sum to 1")
    if isinstance(n_paths, bool) or int(n_paths) != n_paths or n_paths < 1:
        raise ValueError(f"n_paths must be a positive integer, got {n_paths!r}")
    if int(chunk) < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    def peak(paths: dict) -> dict:
        return {"x": np.abs(paths["x"]).max(axis=1)}

    if groups is not None:
        return mixture_path_functionals({"x": x}, p, groups, peak, n_paths, seed=seed,
                                        chunk=int(chunk))["x"]
    return path_functionals(GaussianBasis({"x": x}, p), peak, n_paths, seed=seed,
                            chunk=int(chunk))["x"]


def histogram_extreme_value(maxima: ArrayLike, n_grid: int = 201,
                            margin: float = 0.1) -> ExtremeValueResult:
    """The distribution of an equally weighted sample of maxima, as a histogram on a grid.

    Parameters
    ----------
    maxima : array_like, shape (n,)
    n_grid : int
        Nodes of the grid, :func:`pdem.gpdee.uniform_grid` over ``[min(0, W), max(0, W)]`` (the
        same grid :func:`pdem.gpdee.extreme_value` would use); each node is the centre of a cell.
    margin : float

    Returns
    -------
    ExtremeValueResult
        ``pdf`` the fraction of the maxima in each cell over the cell width, ``cdf`` the
        fraction up to each cell's upper edge, ``mean`` and ``std`` those of the sample,
        ``absorbed`` 0.
    """
    w = np.asarray(maxima, dtype=float)
    if w.ndim != 1 or w.size < 1 or not np.all(np.isfinite(w)):
        raise ValueError(f"maxima must be a finite array of shape (n,), got shape {w.shape}")
    grid = uniform_grid(min(0.0, w.min()), max(0.0, w.max()), n_grid, margin)
    dx = grid[1] - grid[0]
    edges = np.concatenate([grid - 0.5 * dx, [grid[-1] + 0.5 * dx]])
    counts, _ = np.histogram(w, bins=edges)
    pdf = counts / (w.size * dx)
    return ExtremeValueResult(grid, pdf, np.cumsum(counts) / w.size, float(w.mean()),
                              float(w.std()), 0.0, None, None)


def weighted_quantiles(values: ArrayLike, probabilities: ArrayLike,
                       q: ArrayLike) -> NDArray[np.float64]:
    """Quantiles of a weighted sample: the inverse of its CDF taken at the middle of each step.

    The sorted values ``v_(i)`` are placed at the cumulative probabilities
    ``F_i = Σ_{j<i} P_(j) + P_(i)/2`` and ``q`` is interpolated linearly between them (held
    constant beyond the first and last). With equal weights ``1/n`` this is Hazen's rule,
    ``F_i = (i − ½)/n``.

    Parameters
    ----------
    values : array_like, shape (n,)
    probabilities : array_like, shape (n,)
    q : array_like, shape (m,)
        Probabilities in [0, 1].

    Returns
    -------
    ndarray, shape (m,)
    """
    v = np.asarray(values, dtype=float)
    p = np.asarray(probabilities, dtype=float)
    if v.ndim != 1 or p.shape != v.shape or v.size < 1:
        raise ValueError(f"values and probabilities must be (n,) arrays, got {v.shape} and {p.shape}")
    order = np.argsort(v, kind="stable")
    v, p = v[order], p[order] / p.sum()
    return np.interp(np.asarray(q, dtype=float), np.cumsum(p) - 0.5 * p, v)


def bootstrap_quantiles(values: ArrayLike, q: ArrayLike, n_boot: int = 1000, seed: int = 1,
                        level: float = 0.95) -> tuple[NDArray, NDArray, NDArray]:
    """Quantiles of an equally weighted (Monte Carlo) sample and their bootstrap interval.

    Parameters
    ----------
    values : array_like, shape (n,)
    q : array_like, shape (m,)
    n_boot : int
        Resamples with replacement.
    seed : int
    level : float
        Two-sided level of the percentile interval.

    Returns
    -------
    quantiles, low, high : ndarray, each shape (m,)
        :func:`weighted_quantiles` with weights ``1/n``, and the percentile-bootstrap interval.
    """
    v = np.asarray(values, dtype=float)
    qq = np.asarray(q, dtype=float)
    w = np.full(v.size, 1.0 / v.size)
    rng = np.random.default_rng(seed)
    boot = np.array([weighted_quantiles(v[rng.integers(0, v.size, v.size)], w, qq)
                     for _ in range(int(n_boot))])
    alpha = 0.5 * (1.0 - level)
    return (weighted_quantiles(v, w, qq), np.quantile(boot, alpha, axis=0),
            np.quantile(boot, 1.0 - alpha, axis=0))
