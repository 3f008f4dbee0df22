"""Representative points over random parameters and the irregularity together, and the
variance split.

A study with ``[random.parameters]`` (:mod:`orchestrator.config.random_parameters`) has points
in ``n_irr + n_par`` coordinates: the irregularity's first (``irregularity_model.n_dim``,
none on a smooth rail), the parameters' after, one per entry, each a uniform coordinate that
the entry's inverse CDF maps to its values. Two designs:

``product`` (the ``theta`` points of the random-function representation)
    ``K`` parameter points (:data:`PARAMETER_POINT_SETS`, with their assigned probabilities
    ``P_k``) times the ``M = 2 N + 1`` Θ points of the irregularity (``1/M`` each): sample
    ``(k, j)`` has probability ``P_k / M``. For each parameter point the Θ points reproduce the
    irregularity's second moments exactly, so the conditional mean and variance given the
    parameters are those of PEM, and the law of total variance splits the variance exactly on
    the discrete measure (:func:`variance_split`). The samples are ordered parameter point by
    parameter point, so an engine that integrates samples together batches those that share
    parameters.
``joint`` (any other point set of :data:`pdem.points.POINT_SETS`, and Monte Carlo)
    ``n`` points of the set in the joint ``n_irr + n_par`` dimensions, with its probabilities.
    Every sample has its own parameters; no conditional moments, so no variance split.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy import stats

from pdem.points import point_set

from ..config.random_parameters import RandomParameters
from ..errors import StudyError

__all__ = [
    "PARAMETER_POINT_SETS",
    "DEFAULT_PARAMETER_POINTS",
    "JointPoints",
    "parameter_design",
    "parameter_points",
    "product_points",
    "joint_points",
    "variance_split",
    "mixture_moments",
    "parameter_table",
    "write_parameter_table",
    "write_variance_split",
    "SPLIT_KEYS",
]

#: The datasets of ``channels/<name>/variance_split/`` (:func:`write_variance_split`): the
#: total variance and its two parts [unit²].
SPLIT_KEYS = ("total", "irregularity", "parameters")

#: Point sets of the parameter points of a product design: ``grid``, the tensor product of the
#: ``m`` midpoints ``(i + ½)/m`` per coordinate (``K = m^d``; in one dimension the midpoint
#: rule); ``gauss-hermite``, the tensor product of the ``m``-point Gauss–Hermite rule in each
#: parameter's standard normal variable ``ξ`` (``u = Φ(ξ)``, ``K = m^d``: the mean and variance
#: of a response that is a polynomial of degree ≤ ``2m − 1`` in the ``ξ`` are exact); or a set
#: of :data:`pdem.points.POINT_SETS`.
PARAMETER_POINT_SETS = ("grid", "gauss-hermite", "sobol", "gf", "gp", "mc")

#: Parameter points of a product design by default.
DEFAULT_PARAMETER_POINTS = 16


@dataclass(frozen=True)
class JointPoints:
    """Points over the irregularity and the parameters, and how they were built.

    Attributes
    ----------
    points : ndarray, shape (n, n_irr + n_par)
    probabilities : ndarray, shape (n,)
    design : {"product", "joint"}
    groups : ndarray of int, shape (n,), or None
        Product design: the parameter point of each sample.
    group_probabilities : ndarray, shape (K,), or None
        Product design: the parameter points' probabilities ``P_k``.
    n_irr : int
        Coordinates of the irregularity (the first ones).
    """

    points: np.ndarray
    probabilities: np.ndarray
    design: str
    groups: np.ndarray | None
    group_probabilities: np.ndarray | None
    n_irr: int

    @property
    def closure_groups(self) -> np.ndarray | None:
        """The parameter point of each sample when each is a Gaussian process of its own (a
        product design over a random irregularity), whose closures the maximum mixes; None
        for a joint design or a smooth rail."""
        return self.groups if self.design == "product" and self.n_irr > 0 else None


def parameter_design(random: RandomParameters, k: int | None, name: str | None,
                     default_k: int = DEFAULT_PARAMETER_POINTS) -> tuple[str, int]:
    """The point set and ``K`` of the parameter points: the command line's (``name``, ``k``),
    else the study's ``[random]`` ``parameter_point_set`` and ``parameter_points``, else
    ``"grid"`` for one parameter and ``"sobol"`` for more, and ``default_k``."""
    if k is None:
        k = random.parameter_points if random.parameter_points is not None else default_k
    name = name or random.parameter_point_set or ("grid" if random.n_dim == 1 else "sobol")
    return name, k


def parameter_points(name: str, k: int, d: int, seed: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``K`` points in the parameters' ``d`` coordinates and their probabilities.

    ``seed`` seeds the randomised sets (sobol, gf, mc); None is seed 0, so that the same
    settings give the same points (a PDEM run resumes, a PEM mixture matches it).

    Returns
    -------
    points : ndarray, shape (k, d)
        In ``(0, 1)``.
    probabilities : ndarray, shape (k,)

    Raises
    ------
    StudyError
        ``parameter_point_set``, ``parameter_points``.
    """
    if name not in PARAMETER_POINT_SETS:
        raise StudyError("parameter_point_set", f"must be one of {list(PARAMETER_POINT_SETS)}, "
                                                f"got {name!r}")
    if isinstance(k, bool) or int(k) != k or k < 2:
        raise StudyError("parameter_points", f"must be an integer >= 2, got {k!r}")
    k = int(k)
    if name in ("grid", "gauss-hermite"):
        m = round(k ** (1.0 / d))
        if m ** d != k:
            raise StudyError("parameter_points", f"must be m^{d} for the {name} of {d} random "
                                                 f"parameters (e.g. {max(2, m) ** d}), got {k}")
        if name == "grid":
            return _product_rule((np.arange(m) + 0.5) / m, np.full(m, 1.0 / m), d)
        # Gauss–Hermite in the standard normal variable ξ of each parameter, u = Φ(ξ): the
        # mean and variance of any response linear (or cubic) in the ξ are exact
        xi, w = np.polynomial.hermite_e.hermegauss(m)
        return _product_rule(stats.norm.cdf(xi), w / w.sum(), d)
    u, p = point_set(name, k, d, rng=0 if seed is None else seed)  # reproducible: resumable
    if np.any(u <= 0.0) or np.any(u >= 1.0):
        raise StudyError("parameter_point_set", f"{name!r} has coordinates at 0 or 1, where the "
                                                "inverse CDFs are infinite")
    return u, p


def _product_rule(nodes: np.ndarray, weights: np.ndarray, d: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The tensor product of a one-dimensional rule (nodes in ``(0, 1)``) over ``d`` axes."""
    u = np.stack([g.ravel() for g in np.meshgrid(*([nodes] * d), indexing="ij")], axis=1)
    p = np.prod(np.stack([g.ravel() for g in np.meshgrid(*([weights] * d), indexing="ij")],
                         axis=1), axis=1)
    return u, p


def product_points(theta: np.ndarray, theta_prob: np.ndarray, u: np.ndarray,
                   u_prob: np.ndarray) -> JointPoints:
    """The product design: every parameter point with every irregularity point.

    Parameters
    ----------
    theta : ndarray, shape (m, n_irr)
    theta_prob : ndarray, shape (m,)
    u : ndarray, shape (k, n_par)
    u_prob : ndarray, shape (k,)
    """
    m, k = theta.shape[0], u.shape[0]
    points = np.concatenate([np.tile(theta, (k, 1)), np.repeat(u, m, axis=0)], axis=1)
    prob = np.repeat(u_prob, m) * np.tile(theta_prob, k)
    return JointPoints(points=points, probabilities=prob / prob.sum(), design="product",
                       groups=np.repeat(np.arange(k), m), group_probabilities=np.asarray(u_prob),
                       n_irr=theta.shape[1])


def joint_points(points: np.ndarray, probabilities: np.ndarray, n_irr: int) -> JointPoints:
    """A point set drawn in the joint dimensions (first ``n_irr`` the irregularity's)."""
    return JointPoints(points=points, probabilities=probabilities, design="joint", groups=None,
                       group_probabilities=None, n_irr=int(n_irr))


def variance_split(samples: np.ndarray, probabilities: np.ndarray, groups: np.ndarray
                   ) -> dict[str, np.ndarray]:
    """The law of total variance on a product design's discrete measure.

    ``Var X = E[Var(X | θ)] + Var(E[X | θ])``: with ``P_k`` the parameter points'
    probabilities and ``m_k(t)``, ``v_k(t)`` the weighted mean and variance of the samples of
    point ``k``, ``E[Var | θ] = Σ P_k v_k`` (the irregularity's share) and ``Var[E | θ] =
    Σ P_k (m_k − m)²`` (the parameters' share). Both are computed from deviations about the
    group means, so they sum to the total ``Σ_q P_q (x_q − m)²`` to round-off.

    Parameters
    ----------
    samples : ndarray, shape (n, n_steps)
    probabilities : ndarray, shape (n,)
    groups : ndarray of int, shape (n,)

    Returns
    -------
    dict
        ``"total"``, ``"irregularity"`` (``E[Var | θ]``), ``"parameters"`` (``Var[E | θ]``),
        ``"group_mean"`` ``(K, n_steps)``, ``"group_variance"`` ``(K, n_steps)``: each
        ``(n_steps,)`` but the last two.
    """
    x = np.asarray(samples, dtype=float)
    p = np.asarray(probabilities, dtype=float)
    g = np.asarray(groups)
    k = int(g.max()) + 1
    pk = np.bincount(g, weights=p, minlength=k)
    mean = p @ x
    gm = np.zeros((k, x.shape[1]))
    np.add.at(gm, g, p[:, None] * x)
    gm /= pk[:, None]
    dev = x - gm[g]
    gv = np.zeros_like(gm)
    np.add.at(gv, g, p[:, None] * dev * dev)
    within = gv.sum(axis=0)
    gv /= pk[:, None]
    between = pk @ (gm - mean) ** 2
    total = p @ (x - mean) ** 2
    return {"total": total, "irregularity": within, "parameters": between,
            "group_mean": gm, "group_variance": gv}


def mixture_moments(means: np.ndarray, variances: np.ndarray, weights: np.ndarray
                    ) -> dict[str, np.ndarray]:
    """Moments of the mixture ``Σ_k P_k N(μ_k, σ_k²)`` and its variance split.

    Parameters
    ----------
    means, variances : ndarray, shape (K, n_steps)
        The conditional means and variances given each parameter point.
    weights : ndarray, shape (K,)

    Returns
    -------
    dict
        ``"mean"``, ``"total"``, ``"irregularity"`` (``Σ P_k σ_k²``), ``"parameters"``
        (``Σ P_k (μ_k − μ)²``), each ``(n_steps,)``.
    """
    w = np.asarray(weights, dtype=float) / np.sum(weights)
    mean = w @ means
    within = w @ variances
    between = w @ (means - mean) ** 2
    return {"mean": mean, "total": within + between, "irregularity": within,
            "parameters": between}


def parameter_table(random: RandomParameters, joint: JointPoints) -> Mapping[str, np.ndarray]:
    """What a result file records of the parameters: ``values`` ``(n, n_settings)`` of every
    sample, ``coordinates`` ``(n, n_par)``, and for a product design ``groups`` ``(n,)`` and
    ``group_probabilities`` ``(K,)``."""
    u = joint.points[:, joint.n_irr:]
    out = {"values": random.values(u), "coordinates": u}
    if joint.groups is not None:
        out["groups"] = joint.groups
        out["group_probabilities"] = joint.group_probabilities
    return out


def write_parameter_table(writer, plan) -> None:
    """Write :func:`parameter_table` under ``parameters/`` of a result file (attribute
    ``settings`` of ``parameters/values``: the settings of its columns, ``;``-separated; root
    attribute ``random_parameters``: the entries' paths)."""
    table = parameter_table(plan.random, plan.joint)
    for key, values in table.items():
        writer.write_array(f"parameters/{key}", values)
    writer.set_attrs("parameters/values", settings=";".join(plan.random.settings))
    writer.set_attrs("parameters", design=plan.joint.design, n_irregularity=plan.joint.n_irr,
                     entries=";".join(e.path for e in plan.random.entries))


def write_variance_split(writer, plan, histories=None) -> None:
    """The variance split of every channel of a product design, into the result file.

    ``channels/<name>/variance_split/`` gets ``total``, ``irregularity`` (``E[Var | θ]``) and
    ``parameters`` (``Var[E | θ]``) ``(n_steps,)`` [unit²] and ``group_mean``,
    ``group_std`` ``(K, n_steps)`` (:func:`variance_split`), from the samples as stored
    (``histories(name)`` when the run holds them, else the file's).
    """
    for name in plan.channels:
        x = histories(name) if histories is not None else None
        if x is None:
            x = writer.read(f"channels/{name}/samples")
        split = variance_split(x, plan.probabilities, plan.joint.groups)
        base = f"channels/{name}/variance_split"
        for key in SPLIT_KEYS:
            writer.store(f"{base}/{key}", split[key])
        writer.store(f"{base}/group_mean", split["group_mean"])
        writer.store(f"{base}/group_std", np.sqrt(split["group_variance"]))
        writer.seal(name)  # the channel's checksum now covers the split too
    writer.flush()
