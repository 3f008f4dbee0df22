"""Exact Gaussian sample paths of several jointly Gaussian responses, and functionals of them.

Why. When weighted points reproduce the mean and every covariance of a linear response exactly
(:mod:`pdem.extremes`), they reproduce the *cross*-covariances between any two such responses
too: discrete orthogonality holds for every product of two coefficients, whichever response
and instant each one multiplies. Under a Gaussian excitation the responses ``X_c(t)``,
``c = 1 … C``, are then jointly the Gaussian process

    X̃_c(t) = m_c(t) + Σ_q ζ_q √P_q (X_{c,q}(t) − m_c(t)),    ζ_q ~ N(0, 1) independent,

with the *same* ``ζ`` for every ``c``: the weighted deviations ``√P_q (X_{c,q} − m_c)`` are a
basis, and a batch of exact sample paths of every response is one matrix product per response,
with no model run. Any functional of the responses — a nonlinear index computed from several
of them, its maximum over time — is evaluated on those paths, so its distribution carries only
the paths' sampling noise (that of a Monte Carlo of as many samples), whatever the functional.

:class:`GaussianBasis` holds the basis; :func:`path_functionals` draws ``n_paths`` paths in
chunks and returns the functional's values. The point ``q`` itself is the path with
``ζ = e_q / √P_q`` (:meth:`GaussianBasis.point_coefficients`), which checks a functional of the
paths against its direct evaluation on the points' own histories.

With random parameters the response is Gaussian only *given* the parameters: a product design
(parameter points ``θ_k`` with probabilities ``P_k``, each with the exact irregularity points)
makes it a mixture of those Gaussian processes, ``F(w) = Σ_k P_k F_k(w)``.
:func:`mixture_path_functionals` draws each path from one parameter point's own basis (the
point's samples, their probabilities over ``P_k``), ``n_k`` paths of point ``k``
(:func:`group_path_counts`), so that the paths are a sample of the mixture; the only
approximation beyond the paths' noise is the quadrature over the parameters, as for the
mixture's moments.

Small exceedance probabilities of a response, ``P(max_t |X̃(t)| > level)`` down to 1e-6 and
below, come from :func:`first_excursion_probability` (importance sampling with the closed-form
design points of the linear Gaussian paths) at a few thousand path evaluations;
:func:`exceedance_by_paths` is the plain Monte Carlo of as many paths as one asks, in chunks of
fresh coefficients, the reference it is checked against.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GaussianBasis", "standard_normal_coefficients", "path_functionals",
           "group_path_counts", "mixture_path_functionals", "ExceedanceEstimate",
           "first_excursion_probability", "exceedance_by_paths"]


def _check_probabilities(p: NDArray, n_points: int) -> None:
    if p.shape != (n_points,):
        raise ValueError(f"probabilities must have shape ({n_points},), got {p.shape}")
    if np.any(p < 0) or not np.isclose(p.sum(), 1.0, rtol=0, atol=1e-9):
        raise ValueError("probabilities must be non-negative and sum to 1")


class GaussianBasis:
    """The weighted mean and deviations of several responses on the same points.

    Parameters
    ----------
    samples : mapping of str to array_like, each shape (n_points, n_steps_c)
        Histories ``X_{c,q}(t)`` of every response ``c`` on the same points (any float type;
        the basis is held in float64). The step counts may differ between responses.
    probabilities : array_like, shape (n_points,)
        ``P_q``, non-negative, summing to 1.
    dtype : {numpy.float64, numpy.float32}
        Precision of the paths: the mean and deviations are computed in float64 and stored
        in ``dtype``; float32 halves the matrix products' cost, with a relative round-off of
        about 1e-7 of each response's level.
    """

    def __init__(self, samples: Mapping[str, ArrayLike], probabilities: ArrayLike,
                 dtype=np.float64):
        if not samples:
            raise ValueError("samples must hold at least one response")
        p = np.asarray(probabilities, dtype=float)
        self.mean: dict[str, NDArray] = {}
        self.deviations: dict[str, NDArray] = {}
        root = None
        for name, values in samples.items():
            x = np.asarray(values, dtype=float)
            if x.ndim != 2:
                raise ValueError(f"samples[{name!r}] must be (n_points, n_steps), got {x.shape}")
            if root is None:
                _check_probabilities(p, x.shape[0])
                root = np.sqrt(p)[:, None]
            elif x.shape[0] != p.size:
                raise ValueError(f"samples[{name!r}] has {x.shape[0]} points, the others "
                                 f"{p.size}")
            mean = p @ x
            self.mean[name] = mean.astype(dtype)
            self.deviations[name] = (root * (x - mean)).astype(dtype)
        self.probabilities = p
        self.dtype = np.dtype(dtype)

    @property
    def n_points(self) -> int:
        return int(self.probabilities.size)

    def paths(self, zeta: ArrayLike) -> dict[str, NDArray]:
        """Sample paths ``m_c + ζ · basis_c`` of every response.

        Parameters
        ----------
        zeta : array_like, shape (n_paths, n_points)
            Coefficients (independent standard normals for Gaussian paths).

        Returns
        -------
        dict of str to ndarray, each shape (n_paths, n_steps_c), of the basis' ``dtype``
        """
        z = np.atleast_2d(np.asarray(zeta, dtype=self.dtype))
        if z.shape[1] != self.n_points:
            raise ValueError(f"zeta must have {self.n_points} columns, got {z.shape[1]}")
        out = {}
        for name, dev in self.deviations.items():
            x = z @ dev
            x += self.mean[name]
            out[name] = x
        return out

    def point_coefficients(self, q: int) -> NDArray[np.float64]:
        """The ``ζ`` whose path is point ``q``'s own history: ``e_q / √P_q``, shape (n_points,)."""
        if self.probabilities[q] <= 0:
            raise ValueError(f"point {q} has probability 0: no path reproduces it")
        zeta = np.zeros(self.n_points)
        zeta[q] = 1.0 / np.sqrt(self.probabilities[q])
        return zeta


def standard_normal_coefficients(n_paths: int, n_points: int, seed: int = 0) -> NDArray:
    """The ``ζ`` of ``n_paths`` Gaussian paths, shape (n_paths, n_points), drawn at once from
    :func:`numpy.random.default_rng` (``seed``), so that they do not depend on the chunking."""
    if isinstance(n_paths, bool) or int(n_paths) != n_paths or n_paths < 1:
        raise ValueError(f"n_paths must be a positive integer, got {n_paths!r}")
    return np.random.default_rng(seed).standard_normal((int(n_paths), int(n_points)))


def path_functionals(basis: GaussianBasis,
                     functional: Callable[[dict[str, NDArray]], Mapping[str, ArrayLike]],
                     n_paths: int, seed: int = 0, chunk: int = 500) -> dict[str, NDArray]:
    """Scalar functionals of ``n_paths`` exact Gaussian paths of the basis' responses.

    Parameters
    ----------
    basis : GaussianBasis
    functional : callable
        Takes a dict of paths (response name → ndarray ``(n, n_steps_c)``, as
        :meth:`GaussianBasis.paths`) and returns a mapping of output name → ndarray ``(n,)``,
        one value per path (e.g. the maximum over time of an index computed from the paths).
    n_paths : int
        Paths, ``>= 1``.
    seed : int
        Seed of :func:`standard_normal_coefficients` (same seed, same values, for any chunk).
    chunk : int
        Paths formed at once (memory ``chunk · Σ_c n_steps_c`` values of the basis' dtype,
        plus the functional's own).

    Returns
    -------
    dict of str to ndarray, each shape (n_paths,)
    """
    if int(chunk) < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    zeta = standard_normal_coefficients(n_paths, basis.n_points, seed)
    out: dict[str, NDArray] = {}
    for start in range(0, zeta.shape[0], int(chunk)):
        rows = zeta[start:start + int(chunk)]
        for name, values in functional(basis.paths(rows)).items():
            v = np.asarray(values, dtype=float)
            if v.shape != (rows.shape[0],):
                raise ValueError(f"functional output {name!r} must have shape "
                                 f"({rows.shape[0]},), got {v.shape}")
            if name not in out:
                out[name] = np.empty(zeta.shape[0])
            out[name][start:start + rows.shape[0]] = v
    return out


def group_path_counts(group_probabilities: ArrayLike, n_paths: int,
                      seed: int = 0) -> NDArray[np.int64]:
    """How many of ``n_paths`` paths each mixture component gets: systematic sampling.

    The ``n_paths`` positions ``(i + u) / n_paths``, ``u`` uniform on ``[0, 1)`` (drawn from
    ``default_rng(seed)``), fall into the cumulative probabilities ``P_1, P_1 + P_2, …``; the
    count of component ``k`` is ``⌊n P_k⌋`` or ``⌈n P_k⌉``, with expectation ``n P_k``
    exactly.
    Equally weighted paths are then an unbiased sample of the mixture, with less noise than
    independent draws of the component (no multinomial spread of the counts).

    Returns
    -------
    ndarray of int, shape (K,)
        Summing to ``n_paths``.
    """
    p = np.asarray(group_probabilities, dtype=float)
    _check_probabilities(p, p.size)
    if isinstance(n_paths, bool) or int(n_paths) != n_paths or n_paths < 1:
        raise ValueError(f"n_paths must be a positive integer, got {n_paths!r}")
    n = int(n_paths)
    u = np.random.default_rng(seed).random()
    edges = np.concatenate([[0.0], np.cumsum(p)]) * n - u
    counts = np.diff(np.clip(np.ceil(edges), 0, n).astype(np.int64))
    counts[-1] += n - counts.sum()  # the last edge is n - u up to round-off
    return counts


def mixture_path_functionals(samples: Mapping[str, ArrayLike], probabilities: ArrayLike,
                             groups: ArrayLike, functional: Callable | Sequence[Callable],
                             n_paths: int, seed: int = 0, chunk: int = 500,
                             dtype=np.float64) -> dict[str, NDArray]:
    """:func:`path_functionals` of a mixture of Gaussian processes, one per group of points.

    Group ``k`` (the points with ``groups == k``, e.g. those of one parameter point) is a basis
    of its own (:class:`GaussianBasis` of its samples, with probabilities ``P_q / P_k``, where
    ``P_k`` is the group's total); it gets :func:`group_path_counts` ``n_k`` of the paths,
    its coefficients drawn from ``default_rng([seed, k])``.

    Parameters
    ----------
    samples : mapping of str to array_like, each shape (n_points, n_steps_c)
    probabilities : array_like, shape (n_points,)
        Non-negative, summing to 1.
    groups : array_like of int, shape (n_points,)
        Each point's group, ``0 … K − 1``, every group with positive probability.
    functional : callable, or sequence of K callables
        As :func:`path_functionals`; one per group where the functional depends on the group
        (an index relative to the group's own static wheel load).
    n_paths, seed, chunk, dtype
        As :func:`path_functionals` and :class:`GaussianBasis`.

    Returns
    -------
    dict of str to ndarray, each shape (n_paths,)
        The paths of group 0 first, then group 1, …; equally weighted.
    """
    p = np.asarray(probabilities, dtype=float)
    g = np.asarray(groups)
    _check_probabilities(p, p.size)
    if g.shape != p.shape or not np.issubdtype(g.dtype, np.integer) or g.min() < 0:
        raise ValueError(f"groups must be non-negative integers of shape {p.shape}, got "
                         f"{g.dtype} {g.shape}")
    pk = np.bincount(g, weights=p)
    if np.any(pk <= 0):
        raise ValueError(f"every group 0 … {pk.size - 1} must hold points of positive "
                         f"probability; group {int(np.argmin(pk))} has {pk.min()}")
    functionals = [functional] * pk.size if callable(functional) else list(functional)
    if len(functionals) != pk.size:
        raise ValueError(f"functional must be one callable or one per group ({pk.size}), got "
                         f"{len(functionals)}")
    counts = group_path_counts(pk / pk.sum(), n_paths, seed)
    parts: list[dict[str, NDArray]] = []
    for k, n_k in enumerate(counts):
        if n_k == 0:
            continue
        rows = g == k
        basis = GaussianBasis({c: np.asarray(x)[rows] for c, x in samples.items()},
                              p[rows] / pk[k], dtype=dtype)
        parts.append(path_functionals(basis, functionals[k], int(n_k), seed=[seed, k],
                                      chunk=chunk))
    return {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}


@dataclass(frozen=True)
class ExceedanceEstimate:
    """A probability ``P(max_t |X(t)| > level)`` with its 95 % interval.

    Attributes
    ----------
    probability : float
    low, high : float
        The 95 % interval (normal approximation of the estimator's own sampling error, from the
        sample variance of its terms; clipped at 0 and 1).
    n_samples : int
        Path evaluations the estimate rests on.
    method : str
    cov : float
        Coefficient of variation of the estimate (its standard error over itself).
    """

    probability: float
    low: float
    high: float
    n_samples: int
    method: str
    cov: float


def _interval(terms: NDArray, method: str) -> ExceedanceEstimate:
    n = terms.size
    p = float(terms.mean())
    se = float(terms.std(ddof=1) / np.sqrt(n)) if n > 1 else float("inf")
    return ExceedanceEstimate(p, max(0.0, p - 1.96 * se), min(1.0, p + 1.96 * se), int(n),
                              method, se / p if p > 0 else float("inf"))


def first_excursion_probability(basis: GaussianBasis, name: str, level: float,
                                n_samples: int = 2000, seed: int = 0,
                                two_sided: bool = True) -> ExceedanceEstimate:
    """``P(max_t |X̃(t)| > level)`` of a response's exact Gaussian paths, by importance sampling
    of the first excursion (Au & Beck, Prob. Eng. Mech. 16, 2001).

    The paths are ``X̃(t) = m(t) + ζ · d(t)`` with ``ζ ~ N(0, I)`` (:class:`GaussianBasis`).
    The failure event is the union of the elementary events ``E_j = {s X̃(t) > level}`` over
    the instants ``t`` and the sides ``s = ±1``: half-spaces ``ζ · u_j > β_j`` with
    ``u_j = s d(t)/‖d(t)‖``, ``β_j = (level − s m(t))/‖d(t)‖`` and ``P(E_j) = Φ(−β_j)``, each
    with its design point ``β_j u_j`` in closed form. The samples come from the mixture of
    the standard normal conditioned on each ``E_j``, weighted by ``P(E_j)``; with
    ``n(ζ)`` the number of elementary events a sample lies in (at least one),

        P = (Σ_j Φ(−β_j)) · E_q[1 / n(ζ)],

    exactly, and the estimate is the sample mean with its standard error. Its coefficient of
    variation stays of order ``1/√n_samples`` however small ``P`` is (the terms lie between
    ``Σ_j Φ(−β_j) / J`` and ``Σ_j Φ(−β_j)``).

    Parameters
    ----------
    basis : GaussianBasis
    name : str
        The response of ``basis``.
    level : float
        The threshold (in the response's unit), above the mean's largest ``|m(t)|``.
    n_samples : int
        Samples (each one path evaluation), ``>= 2``.
    seed : int
    two_sided : bool
        ``max_t |X̃|`` (both sides, the default) or ``max_t X̃``.

    Returns
    -------
    ExceedanceEstimate
    """
    from scipy.special import log_ndtr, ndtr, ndtri

    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 2:
        raise ValueError(f"n_samples must be an integer >= 2, got {n_samples!r}")
    mean = np.asarray(basis.mean[name], dtype=float)
    dev = np.asarray(basis.deviations[name], dtype=float)
    sides = (1.0, -1.0) if two_sided else (1.0,)
    if np.max(np.abs(mean) if two_sided else mean) >= level:
        raise ValueError(f"level must exceed the mean response's largest "
                         f"{'|m(t)|' if two_sided else 'm(t)'} (the event is then certain at "
                         f"that instant), got {level!r}")
    sigma = np.sqrt(np.sum(dev * dev, axis=0))
    live = sigma > 0  # instants with no randomness cannot exceed (the mean does not)
    u = np.concatenate([s * dev[:, live] / sigma[live] for s in sides], axis=1)
    beta = np.concatenate([(level - s * mean[live]) / sigma[live] for s in sides])
    log_pj = log_ndtr(-beta)
    total = float(np.exp(log_pj).sum())
    rng = np.random.default_rng(seed)
    weights = np.exp(log_pj - log_pj.max())
    j = rng.choice(beta.size, size=int(n_samples), p=weights / weights.sum())
    z = rng.standard_normal((int(n_samples), dev.shape[0]))
    tail = ndtr(-beta[j]) * rng.random(int(n_samples))
    v = -ndtri(np.maximum(tail, np.finfo(float).tiny))  # N(0, 1) beyond β_j
    uj = u[:, j].T
    z += (v - np.sum(z * uj, axis=1))[:, None] * uj      # ζ · u_j = v exactly
    reach = z @ u - beta                                  # > 0: in E_j
    counts = np.count_nonzero(reach > 0, axis=1)
    counts[counts == 0] = 1  # only by round-off at the boundary of the sampled E_j
    return _interval(total / counts, "importance sampling of the first excursion")


def exceedance_by_paths(basis: GaussianBasis, name: str, level: float, n_paths: int,
                        seed: int = 0, chunk: int = 20000,
                        two_sided: bool = True) -> ExceedanceEstimate:
    """``P(max_t |X̃(t)| > level)`` by plain Monte Carlo of ``n_paths`` exact Gaussian paths.

    The coefficients are drawn chunk by chunk, each chunk from its own child of
    ``SeedSequence(seed)`` (memory: one chunk of paths; 10⁷ paths never exist at once). The
    interval is the normal approximation of the binomial count (exceedances ``k``:
    ``p ± 1.96 √(p(1 − p)/n)``); with ``k = 0`` it is ``[0, 3/n]`` (the rule of three).
    """
    if isinstance(n_paths, bool) or int(n_paths) != n_paths or n_paths < 1:
        raise ValueError(f"n_paths must be a positive integer, got {n_paths!r}")
    n_chunks = -(-int(n_paths) // int(chunk))
    hits = 0
    for k, child in enumerate(np.random.SeedSequence(seed).spawn(n_chunks)):
        rows = min(int(chunk), int(n_paths) - k * int(chunk))
        zeta = np.random.default_rng(child).standard_normal((rows, basis.n_points))
        x = basis.paths(zeta.astype(basis.dtype, copy=False))[name]
        peak = np.abs(x).max(axis=1) if two_sided else x.max(axis=1)
        hits += int(np.count_nonzero(peak > level))
    p = hits / int(n_paths)
    half = 1.96 * np.sqrt(p * (1 - p) / int(n_paths))
    return ExceedanceEstimate(p, max(0.0, p - half), p + half if hits else 3.0 / int(n_paths),
                              int(n_paths), "Monte Carlo of exact Gaussian paths",
                              float(np.sqrt((1 - p) / hits)) if hits else float("inf"))
