"""The distribution of a nonlinear model's output from few runs, with a cheap correlated control.

The situation: an expensive model gives ``Y`` (e.g. the maximum of a response over a passage)
on ``n`` points drawn from the input distribution, and a cheap companion gives a correlated
``X`` on the same points and on ``M >> n`` further points (e.g. the same model linearised,
whose samples are a matrix product). The distribution of ``Y`` is wanted, with intervals.

**The estimator: a control variate for the distribution function** (:func:`control_variate_cdf`,
the default ``method="cdf"`` of :func:`control_variate_extreme`; after Hesterberg & Nelson,
Management Science 1998, with a regression control as in multi-fidelity Monte Carlo,
Peherstorfer, Willcox & Gunzburger, SIAM J. Sci. Comput. 2016). Fit ``Y ≈ g(X)`` on the pairs
(weighted least squares, a polynomial of low degree), keep the residuals ``e_i = Y_i − g(X_i)``
and their weighted distribution function ``F_e``. The control of the event ``{Y ≤ y}`` is
``h(x; y) = F_e(y − g(x))``, the fitted model's probability of the event given ``X = x``. Then

    F̂(y) = Σ_i P_i 1{Y_i ≤ y}  −  β(y) [Σ_i P_i h(X_i; y) − (1/M) Σ_j h(X̃_j; y)],

the pairs' own distribution corrected by the control's error on them against its mean over
the ``M`` companion points, with the variance-minimising ``β(y) = Cov(1{Y ≤ y}, h)/Var(h)``
estimated on the pairs (``β = 1``: the model's distribution over the companion points plus the
model's error measured on the pairs). For any fixed ``g`` and ``β`` the estimate is unbiased,
whatever the model's quality, and with the estimated ``β`` never worse than Monte Carlo on the
same pairs but for terms of order ``1/n`` (the bias of fitting ``g`` and ``β`` on the same
pairs). A good model makes the variance small: with ``Y = g(X) + e`` and ``e`` independent of ``X`` it is
``E[F_c(1 − F_c)]/n`` with ``F_c`` the conditional distribution of ``Y`` given ``X``, against
``F(1 − F)/n`` for plain Monte Carlo. The runs saved grow with ``σ_Y / σ_e`` (``σ_e`` the
residuals' spread): measured 12–17 times at ``σ_e / σ_Y = 0.1`` on the toy of
``tests/pdem/test_control_variate.py``, 50–69 times for a Hertz study's car-body acceleration
and 1–11 times for its deck acceleration (``σ_e / σ_Y = 0.22``; ``docs/validation.md``). The first term's variance is at most ``F(1 − F)/M``. Where
``Y`` does not depend on ``X`` (a cap ``X`` does not have) nothing is gained, and nothing lost
but the ``1/n`` bias. The estimate of ``F`` is clipped to ``[0, 1]`` and made non-decreasing by sorting its values
(monotone rearrangement);
quantiles are its inverse, linearly interpolated between grid nodes, exceedance probabilities
``1 − F̂``.

**The measured alternative: local regression transport** (:func:`transport_samples`,
``method="transport"``). Each companion point ``X̃_j`` takes the window of the ``k`` pairs
nearest to it in rank and their local least-squares slope ``b``, and gives the ``k`` values
``Y_i + b (X̃_j − X_i)``, each of probability ``P_i / (M Σ_window P)``; the pooled values are the
estimate. With one window of all pairs its mean is the classical regression estimator
``Ȳ + b (μ_X − X̄)``. It is as accurate as the control variate where ``Y`` follows ``X`` but is
biased where the conditional distribution changes across a window, as it does near a cap in
the tail: on the toy of ``tests/pdem/test_control_variate.py`` its 99 % quantile is off by half
its own error, systematically (``docs/validation.md``).

Intervals are percentile bootstraps over the pairs and the companion points, the estimate
redone in each replicate.

This module knows nothing of the models; :mod:`orchestrator.analysis.companion` gives the
train–bridge study's companion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ControlVariateResult", "default_window", "transport_samples",
           "control_variate_cdf", "control_variate_extreme", "cdf_quantiles",
           "weighted_quantile"]


def default_window(n: int) -> int:
    """Pairs per window of :func:`transport_samples`: ``max(5, round(√n / 2))`` (16 for 1000
    pairs), at most ``n``."""
    return int(min(n, max(5, round(0.5 * np.sqrt(n)))))


def transport_samples(y: ArrayLike, x: ArrayLike, x_extra: ArrayLike,
                      probabilities: ArrayLike | None = None, window: int | None = None,
                      seed: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The pooled values ``Ỹ_ji`` of the module docstring and their probabilities.

    Parameters
    ----------
    y, x : array_like, shape (n,)
        The expensive and the cheap output on the same ``n >= 2`` points.
    x_extra : array_like, shape (M,)
        The cheap output on ``M`` further independent points (equally likely).
    probabilities : array_like, shape (n,), optional
        Of the ``n`` points (default ``1/n``).
    window : int, optional
        ``k``, pairs per window (default :func:`default_window`), ``2 <= k <= n``.
    seed : int
        Of the random tie-breaking among equal ``X``.

    Returns
    -------
    values, weights : ndarray, shape (M k,)
        The weights sum to one.
    """
    y, x, x_extra, w = _check(y, x, x_extra, probabilities, least=2)
    n = y.size
    k = default_window(n) if window is None else int(window)
    if not 2 <= k <= n:
        raise ValueError(f"window must lie in [2, n = {n}], got {window}")
    order = np.argsort(x, kind="stable")
    xs, ys, ws = x[order], y[order], w[order]

    def window_sums(v):
        c = np.concatenate([[0.0], np.cumsum(v)])
        return c[k:] - c[:-k]

    # weighted least-squares slope of every window of k consecutive pairs
    W, Sx, Sy = window_sums(ws), window_sums(ws * xs), window_sums(ws * ys)
    Sxx, Sxy = window_sums(ws * xs * xs), window_sums(ws * xs * ys)
    var = Sxx / W - (Sx / W) ** 2
    cov = Sxy / W - (Sx / W) * (Sy / W)
    scale = np.finfo(float).eps * max(1.0, float(np.max(np.abs(xs)))) ** 2 * 16
    slope = np.where(var > scale, cov / np.where(var > scale, var, 1.0), 0.0)
    lo = np.searchsorted(xs, x_extra, side="left")
    hi = np.searchsorted(xs, x_extra, side="right")
    u = np.random.default_rng(seed).random(x_extra.size)
    pos = lo + np.floor(u * (hi - lo + 1)).astype(int)  # ties: anywhere in the tied block
    start = np.clip(pos - k // 2, 0, n - k)
    idx = start[:, None] + np.arange(k)
    values = ys[idx] + slope[start][:, None] * (x_extra[:, None] - xs[idx])
    weights = ws[idx] / W[start][:, None] / x_extra.size
    return values.ravel(), weights.ravel()


def weighted_quantile(values: NDArray, weights: NDArray, levels: ArrayLike) -> NDArray:
    """``inf{v : Σ_{v_i ≤ v} w_i ≥ p}`` of a weighted sample (weights summing to one)."""
    order = np.argsort(values, kind="stable")
    v, cum = values[order], np.cumsum(weights[order])
    levels = np.atleast_1d(np.asarray(levels, dtype=float))
    return v[np.minimum(np.searchsorted(cum, levels * cum[-1] * (1 - 1e-12), side="left"),
                        v.size - 1)]


def _check(y, x, x_extra, probabilities, least: int = 3):
    y = np.asarray(y, dtype=float)
    x = np.asarray(x, dtype=float)
    x_extra = np.asarray(x_extra, dtype=float)
    n = y.size
    if x.shape != y.shape or y.ndim != 1 or n < least:
        raise ValueError(f"y and x must be 1-D of one length >= {least}, got {y.shape}, "
                         f"{x.shape}")
    if x_extra.ndim != 1 or x_extra.size < 1:
        raise ValueError("x_extra must be a non-empty 1-D array")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(x)) and np.all(np.isfinite(x_extra))):
        raise ValueError("y, x and x_extra must be finite")
    w = np.full(n, 1.0 / n) if probabilities is None else np.asarray(probabilities, float)
    if w.shape != (n,) or np.any(w < 0) or not np.isclose(w.sum(), 1.0):
        raise ValueError("probabilities must be n non-negative weights summing to 1")
    return y, x, x_extra, w


def _fit(x: NDArray, y: NDArray, w: NDArray, degree: int):
    """Weighted least-squares polynomial ``g`` of ``y`` on ``x`` (in standardised ``x``)."""
    mu = float(w @ x)
    sd = float(np.sqrt(w @ (x - mu) ** 2)) or 1.0
    degree = min(degree, max(0, np.unique(x).size - 1))
    V = np.vander((x - mu) / sd, degree + 1)
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(V * sw[:, None], y * sw, rcond=None)
    return lambda z: np.vander((np.asarray(z) - mu) / sd, degree + 1) @ coef


def _weighted_cdf(values: NDArray, weights: NDArray):
    """``F(z) = Σ w_i [v_i ≤ z]`` as a vectorised function."""
    order = np.argsort(values, kind="stable")
    v = values[order]
    cum = np.concatenate([[0.0], np.cumsum(weights[order])])
    return lambda z: cum[np.searchsorted(v, z, side="right")]


def _mix(F, grid: NDArray, shifts: NDArray, w: NDArray, chunk: int = 256) -> NDArray:
    """``Σ_i w_i F(t − s_i)`` at every ``t`` of ``grid``."""
    out = np.empty(grid.size)
    for lo in range(0, grid.size, chunk):
        out[lo:lo + chunk] = F(grid[lo:lo + chunk, None] - shifts[None, :]) @ w
    return out


def control_variate_cdf(grid: ArrayLike, y: ArrayLike, x: ArrayLike, x_extra: ArrayLike,
                        probabilities: ArrayLike | None = None, degree: int = 2,
                        beta: str = "one") -> NDArray[np.float64]:
    """``F̂(y)`` of the module docstring at the nodes of ``grid``.

    Parameters
    ----------
    grid : array_like, shape (n_grid,)
        Increasing values of ``Y`` where the distribution function is wanted.
    y, x : array_like, shape (n,)
        The expensive and the cheap output on the same ``n`` points.
    x_extra : array_like, shape (M,)
        The cheap output on ``M`` further independent points of the input distribution
        (equally likely).
    probabilities : array_like, shape (n,), optional
        Weights of the ``n`` points (default ``1/n``): ``1/n`` for Monte Carlo points, the
        point set's own for a quasi-random set.
    degree : int
        Degree of the regression ``g``.
    beta : {"one", "optimal"}
        ``β = 1`` (default), or ``Cov(1{Y ≤ y}, h)/Var(h)`` estimated on the pairs at each node.

    Returns
    -------
    ndarray, shape (n_grid,)
        Non-decreasing, in ``[0, 1]``.
    """
    grid = np.asarray(grid, dtype=float)
    y, x, x_extra, w = _check(y, x, x_extra, probabilities)
    if beta not in ("one", "optimal"):
        raise ValueError(f"beta must be 'one' or 'optimal', got {beta!r}")
    g = _fit(x, y, w, degree)
    gx, gx_extra = g(x), g(x_extra)
    e = y - gx
    F_e = _weighted_cdf(e, w)
    # model term: (1/M) Σ_j F_e(y − g(X̃_j)) = Σ_i w_i F_gx̃(y − e_i)
    F_gx = _weighted_cdf(gx_extra, np.full(gx_extra.size, 1.0 / gx_extra.size))
    model = _mix(F_gx, grid, e, w)
    # on the pairs: the indicators I = 1{Y_k ≤ y}, the controls H = F_e(y − g(X_k)), and the
    # coefficient β = Cov(I, H) / Var(H) per node (1 for a perfect model)
    F = np.empty(grid.size)
    for lo in range(0, grid.size, 256):
        t = grid[lo:lo + 256, None]
        H = F_e(t - gx[None, :])
        I = (y[None, :] <= t).astype(float)
        mH, mI = H @ w, I @ w
        dH = H - mH[:, None]
        var = (dH * dH) @ w
        cov = ((I - mI[:, None]) * dH) @ w
        b = (np.where(var > 1e-12, cov / np.where(var > 1e-12, var, 1.0), 0.0)
             if beta == "optimal" else 1.0)
        F[lo:lo + 256] = mI - b * (mH - model[lo:lo + 256])
    # monotone rearrangement (Chernozhukov, Fernández-Val & Galichon, Econometrica 2010): sorting
    # the values keeps each quantile's error as it is, where a running maximum would bias the
    # quantiles low wherever noise makes the estimate dip
    return np.sort(np.clip(F, 0.0, 1.0))


def cdf_quantiles(grid: NDArray, cdf: NDArray, levels: ArrayLike) -> NDArray[np.float64]:
    """``inf{y : F(y) ≥ p}`` of a distribution function on a grid, linear between nodes (the
    first node where ``F(node) ≥ p`` already holds there: an atom at the grid's start)."""
    levels = np.atleast_1d(np.asarray(levels, dtype=float))
    out = np.empty(levels.size)
    for i, p in enumerate(levels):
        k = int(np.searchsorted(cdf, p, side="left"))
        if k == 0:
            out[i] = grid[0]
        elif k >= grid.size:
            out[i] = grid[-1]
        else:
            f0, f1 = cdf[k - 1], cdf[k]
            s = 0.0 if f1 <= f0 else (p - f0) / (f1 - f0)
            out[i] = grid[k - 1] + s * (grid[k] - grid[k - 1])
    return out


@dataclass(frozen=True)
class ControlVariateResult:
    """:func:`control_variate_extreme`'s estimate and its bootstrap intervals.

    Attributes
    ----------
    grid, cdf : ndarray, shape (n_grid,)
        The distribution function ``F̂`` on the grid.
    levels : ndarray, shape (n_levels,)
    quantiles, quantiles_low, quantiles_high : ndarray, shape (n_levels,)
        ``F̂⁻¹(p)`` and the bounds of its percentile-bootstrap interval.
    limits : ndarray, shape (n_limits,)
    exceedance, exceedance_low, exceedance_high : ndarray, shape (n_limits,)
        ``1 − F̂(limit)`` and its interval.
    correlation : float
        Weighted correlation of ``Y`` and ``X`` on the pairs.
    n_boot : int
    confidence : float
    """

    grid: NDArray[np.float64]
    cdf: NDArray[np.float64]
    levels: NDArray[np.float64]
    quantiles: NDArray[np.float64]
    quantiles_low: NDArray[np.float64]
    quantiles_high: NDArray[np.float64]
    limits: NDArray[np.float64]
    exceedance: NDArray[np.float64]
    exceedance_low: NDArray[np.float64]
    exceedance_high: NDArray[np.float64]
    correlation: float
    n_boot: int
    confidence: float


def _grid(y: NDArray, n_grid: int) -> NDArray:
    """``n_grid`` equally spaced nodes from ``min y`` to ``max y`` plus a tenth of the range, and
    every value ``y`` takes more than once: the atoms of ``Y`` fall on nodes."""
    lo, hi = float(y.min()), float(y.max())
    span = (hi - lo) or max(abs(hi), 1.0)
    values, counts = np.unique(y, return_counts=True)
    return np.unique(np.concatenate([values[counts > 1], [lo, hi],
                                     np.linspace(lo, hi + 0.1 * span, n_grid)]))


def control_variate_extreme(y: ArrayLike, x: ArrayLike, x_extra: ArrayLike,
                            probabilities: ArrayLike | None = None,
                            levels: ArrayLike = (0.5, 0.9, 0.99),
                            limits: ArrayLike = (), grid: ArrayLike | None = None,
                            method: str = "cdf", window: int | None = None,
                            n_boot: int = 100, confidence: float = 0.95, degree: int = 2,
                            beta: str = "one", n_grid: int = 600,
                            seed: int = 0) -> ControlVariateResult:
    """Quantiles, exceedance probabilities and distribution function of ``Y``, with
    percentile-bootstrap intervals (pairs and companion points resampled, the estimate redone).

    Parameters
    ----------
    y, x, x_extra, probabilities
        As :func:`transport_samples`.
    levels : array_like
        Probabilities of the quantiles.
    limits : array_like
        Values whose exceedance probability ``P(Y > limit)`` is wanted.
    grid : array_like, optional
        Increasing values where the distribution function is returned (default: ``n_grid``
        equally spaced nodes over the range of ``y`` plus a tenth, and its repeated values).
    method : {"cdf", "transport"}
        :func:`control_variate_cdf` (default) or :func:`transport_samples`.
    window : int, optional
        Of ``"transport"`` (default :func:`default_window`).
    n_boot : int
        Bootstrap replicates (0: no intervals, the bounds equal the estimate).
    confidence : float
        Of the intervals.
    degree, beta
        Of ``"cdf"`` (:func:`control_variate_cdf`).
    n_grid : int
        See ``grid``; also the nodes on which ``"cdf"`` finds its quantiles (linear between
        them).
    seed : int
        Of the bootstrap and the tie-breaking.
    """
    y, x, x_extra, w = _check(y, x, x_extra, probabilities, least=2)
    n = y.size
    levels = np.atleast_1d(np.asarray(levels, dtype=float))
    limits = np.atleast_1d(np.asarray(limits, dtype=float))
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if method not in ("transport", "cdf"):
        raise ValueError(f"method must be 'transport' or 'cdf', got {method!r}")
    grid = _grid(y, n_grid) if grid is None else np.asarray(grid, dtype=float)

    if method == "transport":
        def estimate(yy, xx, xe, ww, s):
            v, p = transport_samples(yy, xx, xe, ww, window, seed=s)
            order = np.argsort(v, kind="stable")
            v, cum = v[order], np.cumsum(p[order])
            cum /= cum[-1]

            def F(t):
                i = np.searchsorted(v, t, side="right")
                return np.where(i > 0, cum[np.maximum(i - 1, 0)], 0.0)
            q = v[np.minimum(np.searchsorted(cum, levels * (1 - 1e-12), side="left"),
                             v.size - 1)]
            return F(grid), q, 1.0 - F(limits)
    else:
        nodes = np.unique(np.concatenate([_grid(y, n_grid), limits]))

        def estimate(yy, xx, xe, ww, s):
            Fn = control_variate_cdf(nodes, yy, xx, xe, ww, degree, beta)
            return (np.interp(grid, nodes, Fn, left=0.0), cdf_quantiles(nodes, Fn, levels),
                    1.0 - np.interp(limits, nodes, Fn))

    F, q, exc = estimate(y, x, x_extra, w, seed)
    rng = np.random.default_rng(seed)
    qb, eb = [], []
    for b in range(int(n_boot)):
        i = rng.choice(n, size=n, p=w)
        j = rng.integers(0, x_extra.size, x_extra.size)
        _, qq, ee = estimate(y[i], x[i], x_extra[j], np.full(n, 1.0 / n), seed + 1 + b)
        qb.append(qq)
        eb.append(ee)
    a = 0.5 * (1.0 - confidence)
    if n_boot:
        q_lo, q_hi = np.quantile(np.array(qb), [a, 1 - a], axis=0)
        e_lo, e_hi = (np.quantile(np.array(eb), [a, 1 - a], axis=0) if limits.size
                      else (np.zeros(0), np.zeros(0)))
    else:
        q_lo = q_hi = q
        e_lo = e_hi = exc
    mx, my = w @ x, w @ y
    cov = w @ ((x - mx) * (y - my))
    sx, sy = np.sqrt(w @ (x - mx) ** 2), np.sqrt(w @ (y - my) ** 2)
    corr = float(cov / (sx * sy)) if sx > 0 and sy > 0 else float("nan")
    return ControlVariateResult(grid=grid, cdf=F, levels=levels, quantiles=q,
                                quantiles_low=q_lo, quantiles_high=q_hi, limits=limits,
                                exceedance=exc, exceedance_low=e_lo, exceedance_high=e_hi,
                                correlation=corr, n_boot=int(n_boot), confidence=confidence)
