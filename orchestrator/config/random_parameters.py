"""Random train and bridge parameters: the ``[random.parameters]`` section of a study.

Each entry names a parameter by its study path and gives its distribution::

    [random.parameters]
    "train.all.m_c"        = { distribution = "normal",    cov = 0.10, truncate = 4.0 }
    "train.cars.3.k2z"     = { distribution = "uniform",   low = 2.4e5, high = 3.6e5 }
    "bridge.damping_ratio" = { distribution = "lognormal", mean = 0.01, cov = 0.3, truncate = 4.0 }
    "bridge.EI_y"          = { distribution = "normal",    cov = 0.05, truncate = 3.0 }

* ``train.all.<name>`` is one random variable shared by every car (one coordinate ``u`` of the
  point: car ``i`` takes ``F_i⁻¹(u)``, its own distribution with its own study value as the mean
  unless ``mean`` is given); ``train.cars.<N>.<name>`` is car ``N``'s alone;
  ``bridge.<name>`` is the bridge's.
* ``distribution``: ``"normal"`` (``mean``, ``std`` or ``cov``), ``"lognormal"`` (the same
  moments of the variable itself, not of its logarithm) or ``"uniform"`` (``low`` and
  ``high``, or ``mean`` with ``std`` or ``cov``). ``mean`` defaults to the study's value.
* ``truncate = k``: keep only ``|z| ≤ k`` of the standard normal variable behind the
  distribution (normal: ``mean ± k std``; lognormal: ``exp(μ_ln ± k σ_ln)``), renormalised.

Values come from the inverse CDF of :mod:`scipy.stats` distributions: a point's coordinate
``u ∈ (0, 1)`` gives ``x = F⁻¹(F(a) + u (F(b) − F(a)))`` on the truncated support ``[a, b]``.
Every value the distribution can produce is checked before the run by the parameter's own range
check (:class:`~fmus.vehicle.params.VehicleParams`, :class:`~fmus.bridge.kernel.BridgeParams`)
at the ends of its support; a support that leaves the range (an untruncated normal mass takes
negative values) is a :class:`~orchestrator.errors.StudyError` naming the entry.

Beside the table, ``[random]`` may set the parameter points of the PDEM product design and of
the PEM mixture (``parameter_points = K``, ``parameter_point_set = "sobol"``), the defaults of
the command line's ``--parameter-points`` and ``--parameter-point-set``: how finely a study's
parameters need covering depends on the study (a resonant deck needs more points than a car
body), so the study file says it.

Parameters that set the train's layout or the bridge's mesh (car length, pivot and wheelbase
half-distances, span count and length, elements, modes) cannot be random: the time grid and
the contact layout would change from sample to sample.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from fmus.bridge.kernel import BridgeParams
from fmus.errors import ParameterError
from fmus.vehicle.params import VehicleParams

from ..errors import StudyError

__all__ = [
    "DISTRIBUTIONS",
    "RANDOM_CAR_PARAMETERS",
    "RANDOM_BRIDGE_PARAMETERS",
    "RandomParameter",
    "RandomParameters",
    "parse_random",
]

#: The distributions a ``[random.parameters]`` entry may name.
DISTRIBUTIONS = ("normal", "lognormal", "uniform")

#: Car parameters that may be random: masses, inertias, suspension constants and the heights of
#: the suspension levels (not the layout ``s``, ``d``, ``L_c``, nor ``b`` and ``g``).
RANDOM_CAR_PARAMETERS: tuple[str, ...] = (
    "m_c", "J_cx", "J_cy", "J_cz", "m_t", "J_tx", "J_ty", "J_tz", "m_w", "J_wx",
    "k1z", "k1y", "c1z", "c1y", "k2z", "k2y", "c2z", "c2y", "d1", "d2", "h1", "h2", "h3")
#: Bridge parameters that may be random (not the mesh ``n_spans``, ``span_length``,
#: ``n_elements``, ``n_modes``).
RANDOM_BRIDGE_PARAMETERS: tuple[str, ...] = ("m", "EI_y", "EI_z", "GI_t", "I_0", "rho", "E",
                                             "damping_ratio", "e", "h4")

_KEYS = {"distribution", "mean", "std", "cov", "low", "high", "truncate"}


@dataclass(frozen=True)
class RandomParameter:
    """One entry of ``[random.parameters]``: one random variable (one coordinate of a point).

    Parameters
    ----------
    path : str
        The entry's key (``"train.all.m_c"``, ``"train.cars.3.k2z"``, ``"bridge.EI_y"``).
    name : str
        The parameter (``"m_c"``).
    cars : tuple of int
        The car numbers (1 = front) it sets; empty for a bridge parameter.
    distribution : str
        One of :data:`DISTRIBUTIONS`.
    means : tuple of float
        The mean of the distribution of each target (each car, or the bridge) [SI unit].
    spec : dict
        The entry as given (``std``, ``cov``, ``low``, ``high``, ``truncate``).
    """

    path: str
    name: str
    cars: tuple[int, ...]
    distribution: str
    means: tuple[float, ...]
    spec: Mapping[str, float]

    @property
    def settings(self) -> tuple[str, ...]:
        """The concrete settings it sets: ``train.cars.<N>.<name>`` or ``bridge.<name>``."""
        if not self.cars:
            return (f"bridge.{self.name}",)
        return tuple(f"train.cars.{i}.{self.name}" for i in self.cars)

    def frozen(self, mean: float):
        """The ``scipy.stats`` distribution of one target with this ``mean`` (untruncated)."""
        s = self.spec
        if self.distribution == "uniform":
            if "low" in s:
                low, high = s["low"], s["high"]
            else:
                half = math.sqrt(3.0) * _std(s, mean)
                low, high = mean - half, mean + half
            return stats.uniform(loc=low, scale=high - low)
        std = _std(s, mean)
        if self.distribution == "normal":
            return stats.norm(loc=mean, scale=std)
        sigma2 = math.log1p((std / mean) ** 2)  # lognormal with this mean and std
        return stats.lognorm(s=math.sqrt(sigma2), scale=math.exp(math.log(mean) - sigma2 / 2))

    def bounds(self, mean: float) -> tuple[float, float]:
        """The support ``[a, b]`` of one target's (truncated) distribution."""
        dist = self.frozen(mean)
        k = self.spec.get("truncate")
        if k is None:
            return tuple(float(v) for v in dist.support())
        if self.distribution == "normal":
            return mean - k * dist.std(), mean + k * dist.std()
        s, scale = dist.kwds["s"], dist.kwds["scale"]
        return scale * math.exp(-k * s), scale * math.exp(k * s)

    def values(self, u: np.ndarray) -> np.ndarray:
        """Values of every target at the coordinates ``u``.

        Parameters
        ----------
        u : ndarray, shape (n,)
            In ``(0, 1)``.

        Returns
        -------
        ndarray, shape (n, n_targets)
        """
        u = np.asarray(u, dtype=float)
        out = np.empty((u.size, len(self.means)))
        for j, mean in enumerate(self.means):
            dist = self.frozen(mean)
            a, b = self.bounds(mean)
            fa, fb = dist.cdf(a), dist.cdf(b)
            out[:, j] = dist.ppf(fa + u * (fb - fa))
        return out

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std of each target's (truncated) distribution, by ``scipy.stats``'s
        ``expect`` over the support (the truncation moves them from the nominal ones)."""
        mean, std = [], []
        for m in self.means:
            dist = self.frozen(m)
            a, b = self.bounds(m)
            mass = dist.cdf(b) - dist.cdf(a)
            mu = dist.expect(lambda x: x, lb=a, ub=b) / mass
            var = dist.expect(lambda x: (x - mu) ** 2, lb=a, ub=b) / mass
            mean.append(mu)
            std.append(math.sqrt(var))
        return np.array(mean), np.array(std)


@dataclass(frozen=True)
class RandomParameters:
    """The random parameters of a study, in the order of the file (one coordinate each).

    Attributes
    ----------
    entries : tuple of RandomParameter
    parameter_points : int or None
        ``[random] parameter_points``: the parameter points ``K`` of a product design or a PEM
        mixture when the command line does not give them (None: the analysis' default).
    parameter_point_set : str or None
        ``[random] parameter_point_set``, likewise (checked by the analysis that uses it).
    """

    entries: tuple[RandomParameter, ...]
    parameter_points: int | None = None
    parameter_point_set: str | None = None

    @property
    def n_dim(self) -> int:
        """Coordinates of a point the parameters take (one per entry)."""
        return len(self.entries)

    @property
    def settings(self) -> tuple[str, ...]:
        """Every concrete setting, in the column order of :meth:`values`."""
        return tuple(s for e in self.entries for s in e.settings)

    def values(self, u: np.ndarray) -> np.ndarray:
        """The settings' values at parameter coordinates ``u``.

        Parameters
        ----------
        u : ndarray, shape (n, n_dim)

        Returns
        -------
        ndarray, shape (n, len(settings))
        """
        u = np.atleast_2d(np.asarray(u, dtype=float))
        if u.shape[1] != self.n_dim:
            raise ValueError(f"parameter coordinates must have {self.n_dim} columns, "
                             f"got {u.shape[1]}")
        if np.any(u <= 0.0) or np.any(u >= 1.0):
            raise ValueError("parameter coordinates must lie in the open interval (0, 1)")
        return np.concatenate([e.values(u[:, k]) for k, e in enumerate(self.entries)], axis=1)

    def apply(self, study, values: Sequence[float]):
        """``study`` with the settings set to ``values`` (one row of :meth:`values`).

        The layout, grid, channels and the stored study text stay those of ``study``; only the
        cars' and the bridge's parameter values change (each was range-checked before the run).
        ``with_overrides`` of the result starts again from ``study.data``, which does not hold
        these values: set the overrides first, then apply.
        """
        cars = [dict(c) for c in study.train.cars]
        bridge: dict[str, float] = {}
        for setting, value in zip(self.settings, values):
            parts = setting.split(".")
            if parts[0] == "bridge":
                bridge[parts[1]] = float(value)
            else:
                cars[int(parts[2]) - 1][parts[3]] = float(value)
        train = dataclasses.replace(study.train, cars=tuple(cars))
        return dataclasses.replace(study, train=train,
                                   bridge=dataclasses.replace(study.bridge, **bridge))


def _std(spec: Mapping[str, float], mean: float) -> float:
    return spec["std"] if "std" in spec else spec["cov"] * abs(mean)


def _number(entry: Mapping, key: str, setting: str, *, positive: bool = False) -> float | None:
    value = entry.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise StudyError(f"{setting}.{key}", f"must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise StudyError(f"{setting}.{key}", f"must be positive, got {value!r}")
    return float(value)


def _targets(path: str, n_cars: int) -> tuple[str, tuple[int, ...]]:
    """``(name, cars)`` of a study path; ``StudyError`` naming the entry otherwise."""
    setting = f"random.parameters.{path}"
    parts = path.split(".")
    if parts[0] == "bridge" and len(parts) == 2:
        if parts[1] not in RANDOM_BRIDGE_PARAMETERS:
            raise StudyError(setting, f"names no bridge parameter that may be random (one of "
                                      f"{', '.join(RANDOM_BRIDGE_PARAMETERS)})")
        return parts[1], ()
    if parts[0] == "train" and len(parts) == 3 and parts[1] == "all":
        name, cars = parts[2], tuple(range(1, n_cars + 1))
    elif parts[0] == "train" and len(parts) == 4 and parts[1] == "cars":
        if not (parts[2].isdigit() and 1 <= int(parts[2]) <= n_cars):
            raise StudyError(setting, f"must name a car number in [1, {n_cars}], got "
                                      f"{parts[2]!r}")
        name, cars = parts[3], (int(parts[2]),)
    else:
        raise StudyError(setting, "must be 'train.all.<parameter>', "
                                  "'train.cars.<N>.<parameter>' or 'bridge.<parameter>'")
    if name not in RANDOM_CAR_PARAMETERS:
        raise StudyError(setting, f"names no car parameter that may be random (one of "
                                  f"{', '.join(RANDOM_CAR_PARAMETERS)})")
    return name, cars


def _entry(path: str, entry: Any, study_values: Sequence[float], cars: tuple[int, ...],
           name: str) -> RandomParameter:
    setting = f"random.parameters.{path}"
    if not isinstance(entry, Mapping):
        raise StudyError(setting, "must be a table such as { distribution = \"normal\", "
                                  "cov = 0.1 }")
    unknown = sorted(set(entry) - _KEYS)
    if unknown:
        raise StudyError(f"{setting}.{unknown[0]}", f"is not a key of a random parameter "
                                                    f"(known: {', '.join(sorted(_KEYS))})")
    kind = entry.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise StudyError(f"{setting}.distribution", f"must be one of {list(DISTRIBUTIONS)}, "
                                                    f"got {kind!r}")
    mean = _number(entry, "mean", setting)
    std = _number(entry, "std", setting, positive=True)
    cov = _number(entry, "cov", setting, positive=True)
    low, high = _number(entry, "low", setting), _number(entry, "high", setting)
    truncate = _number(entry, "truncate", setting, positive=True)
    spec = {k: v for k, v in (("std", std), ("cov", cov), ("low", low), ("high", high),
                              ("truncate", truncate)) if v is not None}
    if std is not None and cov is not None:
        raise StudyError(f"{setting}.cov", "and std are both given: give one of them")
    if kind == "uniform":
        if truncate is not None:
            raise StudyError(f"{setting}.truncate", "applies to normal and lognormal "
                                                    "distributions; a uniform one is bounded")
        if (low is None) != (high is None):
            raise StudyError(f"{setting}.{'high' if high is None else 'low'}",
                             "is missing: give low and high together")
        if low is not None:
            if mean is not None or std is not None or cov is not None:
                raise StudyError(setting, "gives low and high with mean, std or cov: give "
                                          "either low and high, or the moments")
            if not high > low:
                raise StudyError(f"{setting}.high", f"must exceed low = {low}, got {high}")
    elif low is not None or high is not None:
        raise StudyError(f"{setting}.{'low' if low is not None else 'high'}",
                         f"applies to the uniform distribution; a {kind} one takes mean with "
                         "std or cov")
    if low is None and std is None and cov is None:
        raise StudyError(setting, "needs its spread: std or cov" +
                         (", or low and high" if kind == "uniform" else ""))
    means = tuple(float(mean) if mean is not None else float(v) for v in study_values)
    if kind == "lognormal" and any(not m > 0 for m in means):
        raise StudyError(f"{setting}.mean", f"must be positive for a lognormal distribution, "
                                            f"got {min(means)!r}")
    if cov is not None and any(m == 0 for m in means):
        raise StudyError(f"{setting}.cov", "needs a non-zero mean: give std instead")
    return RandomParameter(path=path, name=name, cars=cars, distribution=kind, means=means,
                           spec=spec)


def _check_support(param: RandomParameter, study) -> None:
    """Every value the distribution can produce passes the parameter's own range check.

    The range checks of ``VehicleParams`` and ``BridgeParams`` on these parameters are
    intervals (finite, positive, non-negative, ``[0, 1)``), so the two ends of the support
    decide: an open end (the lognormal's 0, an untruncated normal's ±∞) is checked by the
    value next to it that the distribution can reach, a closed one by itself.
    """
    setting = f"random.parameters.{param.path}"
    for target, mean in enumerate(param.means):
        a, b = param.bounds(mean)
        # the untruncated lognormal's 0 is the only open finite end: check the value next to it
        open_low = param.distribution == "lognormal" and "truncate" not in param.spec
        ends = (math.nextafter(a, math.inf) if open_low else a, b)
        for value in ends:
            try:
                if param.cars:
                    car = dict(study.train.cars[param.cars[target] - 1])
                    car[param.name] = value
                    VehicleParams(**car)
                else:
                    fields = {f.name: getattr(study.bridge, f.name)
                              for f in dataclasses.fields(BridgeParams)
                              if getattr(study.bridge, f.name, None) is not None}
                    fields[param.name] = value
                    BridgeParams(**fields)
            except ParameterError as exc:
                where = f" (car {param.cars[target]})" if param.cars else ""
                hint = " truncate it inside the range (`truncate` in std units)" \
                    if param.distribution != "uniform" else " narrow low and high"
                raise StudyError(setting, f"can take {param.name} = {value:g}{where}, but "
                                          f"{param.name} {exc.requirement}:{hint}") from None


def parse_random(section: Any, study) -> RandomParameters | None:
    """Validate ``[random]`` against a validated study (its train and bridge).

    Parameters
    ----------
    section : mapping or None
        The study's ``random`` table (``{"parameters": {path: entry, ...}}``).
    study : Study
        The study without random parameters: the means default to its values.

    Returns
    -------
    RandomParameters or None
        None when there is no random parameter.

    Raises
    ------
    StudyError
        A bad entry, an overlap, or a distribution that can leave its parameter's range.
    """
    if section is None:
        return None
    if not isinstance(section, Mapping):
        raise StudyError("random", "must be a table with a [random.parameters] table")
    known = {"parameters", "parameter_points", "parameter_point_set"}
    unknown = sorted(set(section) - known)
    if unknown:
        raise StudyError(f"random.{unknown[0]}", f"is not a known setting (known: "
                                                 f"{', '.join(sorted(known))})")
    k = section.get("parameter_points")
    if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 2):
        raise StudyError("random.parameter_points", f"must be an integer >= 2, got {k!r}")
    point_set = section.get("parameter_point_set")
    if point_set is not None and not isinstance(point_set, str):
        raise StudyError("random.parameter_point_set", f"must be a string, got {point_set!r}")
    table = section.get("parameters", {})
    if not isinstance(table, Mapping):
        raise StudyError("random.parameters", "must be a table of \"study.path\" = { ... }")
    if not table:
        return None
    if study.contact.hertz:
        raise StudyError("random.parameters", "is given with [contact] model = 'hertz', whose "
                                              "time step depends on the cars' parameters; random "
                                              "parameters need rigid contact")
    entries = []
    taken: dict[str, str] = {}
    for path, entry in table.items():
        name, cars = _targets(str(path), study.train.n_cars)
        values = [study.train.cars[i - 1][name] for i in cars] if cars \
            else [getattr(study.bridge, name)]
        param = _entry(str(path), entry, values, cars, name)
        for s in param.settings:
            if s in taken:
                raise StudyError(f"random.parameters.{path}",
                                 f"sets {s}, which random.parameters.{taken[s]} sets too")
            taken[s] = str(path)
        _check_support(param, study)
        entries.append(param)
    return RandomParameters(entries=tuple(entries), parameter_points=k,
                            parameter_point_set=point_set)
