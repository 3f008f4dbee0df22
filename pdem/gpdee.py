"""The generalized probability density evolution equation (GPDEE), paper Eqs. 26–31.

For each representative point ``θ_q`` with response history ``X_q(t)`` and rate
``Ẋ_q(t)``, :func:`solve` integrates ``∂p_q/∂t + Ẋ_q(t) ∂p_q/∂x = 0`` from
``p_q(x, t₀) = δ(x − X_q(t₀))`` and sums ``p = Σ_q P_q p_q`` (Eq. 31).

Scheme (``docs/pdem.md``): the two-sided TVD form of the modified Lax–Wendroff
scheme, with ``λ = Δt/Δx``, ``c = λ a`` (the rate at the start of the (sub-)step),
``Δ_{j+½} = p_{j+1} − p_j``::

    p_j ← p_j − ½(c − |c|) Δ_{j+½} − ½(c + |c|) Δ_{j−½}
              − ½(|c| − c²) [ψ(r_{j+½}) Δ_{j+½} − ψ(r_{j−½}) Δ_{j−½}]

with the smoothness ratio on the upwind side (``a > 0``: ``r_{j+½} = Δ_{j−½}/Δ_{j+½}``;
``a < 0``: ``r_{j+½} = Δ_{j+3/2}/Δ_{j+½}``; ``r = 1`` where the denominator is 0).
The update is in conservation form, so mass changes only by the flux leaving the grid
through its ends, where two ghost nodes are held at zero (absorbing boundaries); the
lost mass is reported as ``absorbed``.

Stability: ``|c| ≤ cfl ≤ 1`` always. Each analysis step is split into the smallest
number of equal sub-steps that keeps every point's Courant number within ``cfl``, the
rate being interpolated linearly across the analysis step. A Courant number above 1
is an error, never a warning.

Cost: the sub-step count grows with ``max|Ẋ| Δt / Δx``: a channel with content at f Hz
needs about ``2π f Δt n_grid / 2.4`` sub-steps per step, so high-frequency acceleration
channels cost proportionally more. The time loop runs in the compiled stepper of
:mod:`pdem.kernel` (``tvd.c``: the same arithmetic on each point's support) where a C
compiler is found, else in :class:`_Stepper` (NumPy, about fifteen passes over every point's
whole grid per sub-step, ten times slower).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kernel import LIMITER_CODES, kernel_problem, tvd_kernel

logger = logging.getLogger(__name__)

__all__ = [
    "LIMITERS",
    "limiter_function",
    "DensityResult",
    "ExtremeValueResult",
    "solve",
    "extreme_value",
    "weighted_kde",
    "uniform_grid",
    "shift_density",
]


# Every limiter ψ(r, out=None) writes into ``out`` when given (the solver's preallocated buffer)
# and returns it; called with ``r`` alone it returns a new array. ``r`` is never modified. The
# solver and the tests call these same functions (one implementation per limiter).


def _superbee(r: NDArray, out: NDArray | None = None) -> NDArray:
    # max(0, min(2r, 1), min(r, 2)) written as clip(max(min(2r, 1), r), 0, 2): the same value
    # for every r (both are 0 for r ≤ 0, 2r, 1, r, 2 on the pieces split at ½, 1, 2), with one
    # buffer and no temporary; min, max and 2r are exact, so the result is bit-for-bit the same.
    out = np.multiply(r, 2.0, out=out)
    np.minimum(out, 1.0, out=out)
    np.maximum(out, r, out=out)
    return np.clip(out, 0.0, 2.0, out=out)


def _minmod(r: NDArray, out: NDArray | None = None) -> NDArray:
    out = np.minimum(r, 1.0, out=out)
    return np.maximum(out, 0.0, out=out)


def _van_leer(r: NDArray, out: NDArray | None = None) -> NDArray:
    ar = np.abs(r)
    out = np.add(r, ar, out=out)
    ar += 1.0
    return np.divide(out, ar, out=out)


def _upwind(r: NDArray, out: NDArray | None = None) -> NDArray:
    if out is None:
        return np.zeros_like(r)
    out.fill(0.0)
    return out


def _lax_wendroff(r: NDArray, out: NDArray | None = None) -> NDArray:
    if out is None:
        return np.ones_like(r)
    out.fill(1.0)
    return out


#: Flux limiters ψ(r) by name. "upwind" (ψ ≡ 0) and "lax-wendroff" (ψ ≡ 1, not TVD)
#: are the two unlimited ends, kept for tests and comparisons.
LIMITERS: dict[str, Callable[..., NDArray]] = {
    "superbee": _superbee,
    "minmod": _minmod,
    "van-leer": _van_leer,
    "upwind": _upwind,
    "lax-wendroff": _lax_wendroff,
}


def limiter_function(name: str) -> Callable[..., NDArray]:
    """The limiter ψ registered under ``name`` (underscores read as hyphens).

    It is called as ``psi(r)`` or ``psi(r, out=buffer)`` (``r`` and ``buffer`` of one shape); the
    solver uses the second form, the same function.
    """
    key = str(name).lower().replace("_", "-")
    if key == "vanleer":
        key = "van-leer"
    try:
        return LIMITERS[key]
    except KeyError:
        raise ValueError(f"limiter must be one of {sorted(LIMITERS)}, got {name!r}") from None


@dataclass(frozen=True)
class DensityResult:
    """Solution of the GPDEE for one response channel.

    Attributes
    ----------
    grid : ndarray, shape (n_grid,)
        Uniform response grid [unit of the channel].
    times : ndarray, shape (n_times,)
        Analysis times [s].
    pdf : ndarray, shape (n_times, n_grid)
        ``p(x, t)`` [1/unit]; non-negative for a TVD limiter; integrates to
        ``1 − absorbed``.
    mean, std : ndarray, shape (n_times,)
        Mean and standard deviation of the density (normalised by its retained mass).
    absorbed : ndarray, shape (n_times,)
        Probability mass that has left the grid.
    substeps : ndarray, shape (n_times - 1,)
        Largest number of GPDEE sub-steps used in each analysis step.
    """

    grid: NDArray[np.float64]
    times: NDArray[np.float64]
    pdf: NDArray[np.float64]
    mean: NDArray[np.float64]
    std: NDArray[np.float64]
    absorbed: NDArray[np.float64]
    substeps: NDArray[np.int64]

    @property
    def dx(self) -> float:
        """Grid spacing."""
        return float(self.grid[1] - self.grid[0])

    def pdf_at(self, time: float) -> NDArray[np.float64]:
        """Density at ``time`` [s], linear in time between analysis times.

        Returns
        -------
        ndarray, shape (n_grid,)
        """
        t = float(time)
        if not self.times[0] <= t <= self.times[-1]:
            raise ValueError(f"time must lie in [{self.times[0]}, {self.times[-1]}] s, got {t}")
        k = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.times.size - 2))
        w = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        return (1.0 - w) * self.pdf[k] + w * self.pdf[k + 1]


def uniform_grid(lo: float, hi: float, n_grid: int, margin: float) -> NDArray[np.float64]:
    """Uniform grid over ``[lo, hi]`` widened by ``margin × (hi − lo)`` on each side.

    A degenerate range (``hi == lo``) is widened by ``max(|lo|, 1) × margin`` instead.

    Returns
    -------
    ndarray, shape (n_grid,)
    """
    if n_grid < 3:
        raise ValueError(f"n_grid must be at least 3, got {n_grid}")
    if margin < 0:
        raise ValueError(f"margin must be non-negative, got {margin}")
    span = hi - lo
    pad = margin * span if span > 0 else max(abs(lo), 1.0) * max(margin, 1e-3)
    return np.linspace(lo - pad, hi + pad, int(n_grid))


def _check_grid(grid: ArrayLike) -> NDArray[np.float64]:
    g = np.asarray(grid, dtype=float)
    if g.ndim != 1 or g.size < 3 or not np.all(np.isfinite(g)):
        raise ValueError("grid must be a finite 1-D array of at least 3 nodes")
    d = np.diff(g)
    if np.any(d <= 0) or np.ptp(d) > 1e-9 * abs(d[0]) + 1e-12 * np.max(np.abs(g)):
        raise ValueError("grid must be uniform and ascending")
    return g


class _Stepper:
    """In-place TVD update of every row of a padded density array (two zero ghosts each side).

    Work buffers are allocated once per chunk; one call of :meth:`step` costs about
    fifteen passes over the (n_rows, n_grid) array.
    """

    def __init__(self, n_rows: int, n_grid: int, psi: Callable[..., NDArray]):
        self.g = n_grid
        self.state = np.zeros((n_rows, n_grid + 4))
        self.d = np.empty((n_rows, n_grid + 3))
        self.num = np.empty((n_rows, n_grid + 1))
        self.r = np.empty((n_rows, n_grid + 1))
        self.t1 = np.empty((n_rows, n_grid + 1))
        self.t2 = np.empty((n_rows, n_grid))
        self.psi = psi

    @property
    def p(self) -> NDArray:
        return self.state[:, 2:self.g + 2]

    def _limit(self, r: NDArray, out: NDArray) -> NDArray:
        return self.psi(r, out=out)

    def step(self, c: NDArray) -> None:
        g = self.g
        d = self.d
        np.subtract(self.state[:, 1:], self.state[:, :-1], out=d)
        den = d[:, 1:g + 2]  # den[:, j] = Δ_{j−½} for node j = 0..G
        pos = (c >= 0.0)[:, None]
        np.copyto(self.num, d[:, 2:g + 3])
        np.copyto(self.num, d[:, 0:g + 1], where=pos)
        self.r.fill(1.0)
        np.divide(self.num, den, out=self.r, where=den != 0.0)
        flux = self._limit(self.r, self.t1)
        flux *= den
        cc = c[:, None]
        ac = np.abs(cc)
        lim = 0.5 * (ac - cc * cc)
        up = 0.5 * (cc - ac)
        down = 0.5 * (cc + ac)
        p = self.p
        t2 = self.t2
        np.subtract(flux[:, 1:], flux[:, :-1], out=t2)
        t2 *= lim
        p -= t2
        np.multiply(den[:, 1:], up, out=t2)
        p -= t2
        np.multiply(den[:, :-1], down, out=t2)
        p -= t2


def solve(
    values: ArrayLike,
    rates: ArrayLike,
    times: ArrayLike,
    probabilities: ArrayLike,
    grid: ArrayLike | None = None,
    limiter: str = "superbee",
    n_grid: int = 401,
    margin: float = 0.1,
    cfl: float = 0.95,
    max_memory_bytes: int = 64 * 2**20,
    kernel: str = "auto",
) -> DensityResult:
    """Solve the GPDEE for one channel and sum over the representative points.

    Parameters
    ----------
    values : array_like, shape (n_points, n_steps)
        ``X(θ_q, t_k)`` of the channel.
    rates : array_like, shape (n_points, n_steps)
        ``Ẋ(θ_q, t_k)`` (for an acceleration channel, the time derivative of the
        acceleration).
    times : array_like, shape (n_steps,)
        Strictly increasing analysis times [s].
    probabilities : array_like, shape (n_points,)
        Assigned probabilities, non-negative, summing to one.
    grid : array_like, shape (n_grid,), optional
        Uniform ascending response grid. Default: from the extremes of ``values`` over
        all points and times, widened by ``margin`` of the range on each side.
    limiter : str
        "superbee" (default), "minmod", "van-leer", or "upwind" / "lax-wendroff".
    n_grid : int
        Nodes of the default grid.
    margin : float
        Relative widening of the default grid on each side.
    cfl : float
        Largest Courant number allowed, ``0 < cfl ≤ 1``; analysis steps are
        sub-stepped to respect it.
    max_memory_bytes : int
        Bound on the working arrays; points are processed in chunks to respect it.
    kernel : {"auto", "c", "numpy"}
        The stepper: the compiled one (:mod:`pdem.kernel`; ``"auto"`` falls back to NumPy
        where it cannot be built, ``"c"`` requires it) or the NumPy one. Both perform the same
        arithmetic; the densities differ by the order of the sum over the points.

    Returns
    -------
    DensityResult
    """
    x = np.asarray(values, dtype=float)
    a = np.asarray(rates, dtype=float)
    t = np.asarray(times, dtype=float)
    prob = np.asarray(probabilities, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"values must have shape (n_points, n_steps), got {x.shape}")
    if a.shape != x.shape:
        raise ValueError(f"rates must have the shape of values {x.shape}, got {a.shape}")
    n_pts, n_steps = x.shape
    if t.shape != (n_steps,) or n_steps < 2:
        raise ValueError(f"times must have shape ({n_steps},) with at least 2 steps, got {t.shape}")
    if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise ValueError("times must be finite and strictly increasing")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(a))):
        raise ValueError("values and rates must be finite")
    if prob.shape != (n_pts,):
        raise ValueError(f"probabilities must have shape ({n_pts},), got {prob.shape}")
    if np.any(prob < 0) or abs(prob.sum() - 1.0) > 1e-8:
        raise ValueError(f"probabilities must be non-negative and sum to one, sum = {prob.sum()!r}")
    if not (0.0 < cfl <= 1.0):
        raise ValueError(f"cfl must lie in (0, 1], got {cfl!r}")
    psi = limiter_function(limiter)
    fn = _stepper_kernel(kernel, limiter)
    g = uniform_grid(x.min(), x.max(), n_grid, margin) if grid is None else _check_grid(grid)
    n_g = g.size
    dx = float(g[1] - g[0])

    chunk = max(1, int(max_memory_bytes // (8 * 16 * (n_g + 4))))
    pdf = np.zeros((n_steps, n_g))
    substeps = np.zeros(n_steps - 1, dtype=np.int64)
    dt = np.diff(t)
    for start in range(0, n_pts, chunk):
        sl = slice(start, min(start + chunk, n_pts))
        xs, as_, ps = x[sl], a[sl], prob[sl]
        m = xs.shape[0]
        stepper = _Stepper(m, n_g, psi)
        idx = np.rint((xs[:, 0] - g[0]) / dx).astype(np.int64)
        inside = (idx >= 0) & (idx < n_g)
        stepper.p[np.flatnonzero(inside), idx[inside]] = 1.0 / dx
        pdf[0] += ps @ stepper.p
        amax = np.maximum(np.abs(as_[:, :-1]), np.abs(as_[:, 1:])).max(axis=0)  # (n_steps-1,)
        n_sub = np.maximum(1, np.ceil(amax * dt / (dx * cfl) - 1e-9)).astype(np.int64)
        substeps = np.maximum(substeps, n_sub)
        if fn is not None:
            _advance_compiled(fn, stepper.state, as_, n_sub, dt, dx, ps, limiter, pdf, t)
            continue
        for k in range(n_steps - 1):
            ms = int(n_sub[k])
            lam = dt[k] / ms / dx
            a0, a1 = as_[:, k], as_[:, k + 1]
            for s in range(ms):
                c = lam * (a0 + (a1 - a0) * (s / ms))
                cmax = float(np.max(np.abs(c)))
                if cmax > 1.0:
                    raise RuntimeError(
                        f"Courant number {cmax:.6g} > 1 at step {k} (t = {t[k]:g} s): "
                        "the sub-stepping failed to respect the CFL bound"
                    )
                stepper.step(c)
            pdf[k + 1] += ps @ stepper.p

    mass = pdf.sum(axis=1) * dx
    absorbed = 1.0 - mass
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (pdf @ g) * dx / mass
        var = (pdf @ (g * g)) * dx / mass - mean**2
    std = np.sqrt(np.maximum(var, 0.0))
    logger.debug(
        "GPDEE: %d points, %d steps, %d nodes, up to %d sub-steps, final absorbed mass %.3g",
        n_pts, n_steps, n_g, int(substeps.max()), absorbed[-1],
    )
    return DensityResult(g, t, pdf, mean, std, absorbed, substeps)


def _stepper_kernel(kernel: str, limiter: str):
    """The compiled stepper for ``kernel`` ("auto", "c", "numpy"), or None for NumPy's."""
    if kernel not in ("auto", "c", "numpy"):
        raise ValueError(f"kernel must be 'auto', 'c' or 'numpy', got {kernel!r}")
    if kernel == "numpy" or limiter.replace("_", "-") not in LIMITER_CODES:
        return None
    fn = tvd_kernel()
    if fn is None and kernel == "c":
        raise RuntimeError(f"the compiled GPDEE stepper is not available: {kernel_problem()}")
    return fn


def _advance_compiled(fn, state: NDArray, rates: NDArray, n_sub: NDArray, dt: NDArray,
                      dx: float, prob: NDArray, limiter: str, pdf: NDArray, t: NDArray) -> None:
    """:func:`solve`'s time loop for one chunk of points in ``tvd.c`` (same arithmetic)."""
    rates = np.ascontiguousarray(rates, dtype=float)
    n_sub = np.ascontiguousarray(n_sub, dtype=np.int64)
    dt = np.ascontiguousarray(dt, dtype=float)
    prob = np.ascontiguousarray(prob, dtype=float)
    cmax = np.zeros(1)
    m, n_steps = rates.shape
    rc = fn(m, n_steps, state.shape[1] - 4, state.ctypes.data, rates.ctypes.data,
            n_sub.ctypes.data, dt.ctypes.data, dx, prob.ctypes.data,
            LIMITER_CODES[limiter.replace("_", "-")], pdf.ctypes.data, cmax.ctypes.data)
    if rc == -1:
        raise MemoryError("the compiled GPDEE stepper could not allocate its work buffers")
    if rc > 0:
        k = rc - 1
        raise RuntimeError(f"Courant number {cmax[0]:.6g} > 1 at step {k} (t = {t[k]:g} s): "
                           "the sub-stepping failed to respect the CFL bound")


@dataclass(frozen=True)
class ExtremeValueResult:
    """Distribution of the extreme value over the time of a run.

    Attributes
    ----------
    grid : ndarray, shape (n_grid,)
    pdf : ndarray, shape (n_grid,)
        Density of the extreme (the equivalent process at τ = 1).
    cdf : ndarray, shape (n_grid,)
        ``P(W ≤ x_j + Δx/2)`` (cells centred on the nodes).
    mean, std : float
        Moments of the density.
    absorbed : float
        Mass lost through the grid ends.
    limit : float or None
        The limit asked for, if any.
    exceedance_probability : float or None
        ``P(W > limit)`` from the density, if a limit was given.
    """

    grid: NDArray[np.float64]
    pdf: NDArray[np.float64]
    cdf: NDArray[np.float64]
    mean: float
    std: float
    absorbed: float
    limit: float | None
    exceedance_probability: float | None

    def exceedance(self, limit: float) -> float:
        """``P(W > limit)`` from the density (cells centred on the nodes)."""
        dx = self.grid[1] - self.grid[0]
        edges = np.concatenate([[self.grid[0] - 0.5 * dx], self.grid + 0.5 * dx])
        cdf = np.concatenate([[0.0], self.cdf])
        return float(cdf[-1] - np.interp(limit, edges, cdf))


def extreme_value(
    maxima: ArrayLike,
    probabilities: ArrayLike,
    limit: float | None = None,
    grid: ArrayLike | None = None,
    limiter: str = "superbee",
    n_grid: int = 401,
    margin: float = 0.1,
    cfl: float = 0.95,
) -> ExtremeValueResult:
    """Density of the extreme value through the equivalent extreme-value process.

    The virtual process ``Z(τ) = W_max(θ_q) τ``, τ ∈ [0, 1], has the constant rate
    ``W_max(θ_q)``; its GPDEE is solved by :func:`solve` from ``Z(0) = 0`` and the
    density at ``τ = 1`` is that of the extreme ``W``.

    Parameters
    ----------
    maxima : array_like, shape (n_points,)
        ``W_max(θ_q)``, e.g. the largest |response| over the time of each run.
    probabilities : array_like, shape (n_points,)
    limit : float, optional
        Threshold for ``P(W > limit)``.
    grid, limiter, n_grid, margin, cfl
        As in :func:`solve`; the default grid spans ``[min(0, W), max(0, W)]``.

    Returns
    -------
    ExtremeValueResult
    """
    w = np.asarray(maxima, dtype=float)
    if w.ndim != 1 or w.size < 1 or not np.all(np.isfinite(w)):
        raise ValueError(f"maxima must be a finite array of shape (n_points,), got shape {w.shape}")
    tau = np.array([0.0, 1.0])
    values = w[:, None] * tau[None, :]
    rates = np.repeat(w[:, None], 2, axis=1)
    if grid is None:
        grid = uniform_grid(min(0.0, w.min()), max(0.0, w.max()), n_grid, margin)
    res = solve(values, rates, tau, probabilities, grid=grid, limiter=limiter, cfl=cfl)
    pdf = res.pdf[-1]
    cdf = np.cumsum(pdf) * res.dx
    out = ExtremeValueResult(
        res.grid, pdf, cdf, float(res.mean[-1]), float(res.std[-1]), float(res.absorbed[-1]),
        None if limit is None else float(limit), None,
    )
    if limit is not None:
        out = ExtremeValueResult(**{**out.__dict__, "exceedance_probability": out.exceedance(limit)})
    return out


def shift_density(grid: NDArray, pdf: NDArray, offset: NDArray,
                  n_grid: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``p(x − offset_k)`` on one fixed grid covering every shifted support, mass-conserving.

    The density of ``X(t) = Y(t) + m(t)`` from that of ``Y`` (``m`` deterministic): a GPDEE
    solved for a centred response is shifted back by its mean.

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


def weighted_kde(
    samples: ArrayLike,
    probabilities: ArrayLike,
    grid: ArrayLike,
    bandwidth: float | None = None,
) -> NDArray[np.float64]:
    """Gaussian kernel density of weighted samples, for checking GPDEE densities.

    Parameters
    ----------
    samples : array_like, shape (n_points,)
    probabilities : array_like, shape (n_points,)
        Weights summing to one.
    grid : array_like, shape (n_grid,)
    bandwidth : float, optional
        Kernel standard deviation; default Silverman's rule
        ``1.06 σ n_eff^(−1/5)`` with the weighted σ and ``n_eff = 1/Σ P²``.

    Returns
    -------
    ndarray, shape (n_grid,)
    """
    s = np.asarray(samples, dtype=float)
    w = np.asarray(probabilities, dtype=float)
    x = np.asarray(grid, dtype=float)
    if s.ndim != 1 or w.shape != s.shape:
        raise ValueError(f"samples and probabilities must share shape (n_points,), got {s.shape}, {w.shape}")
    if np.any(w < 0) or abs(w.sum() - 1.0) > 1e-8:
        raise ValueError("probabilities must be non-negative and sum to one")
    if bandwidth is None:
        mu = w @ s
        sigma = math.sqrt(max(w @ (s - mu) ** 2, 0.0))
        n_eff = 1.0 / float(w @ w)
        bandwidth = 1.06 * sigma * n_eff ** (-0.2) if sigma > 0 else 1.0
    if not bandwidth > 0:
        raise ValueError(f"bandwidth must be positive, got {bandwidth!r}")
    z = (x[:, None] - s[None, :]) / bandwidth
    return (np.exp(-0.5 * z * z) @ w) / (bandwidth * math.sqrt(2.0 * math.pi))
