"""What a PDEM or Monte Carlo study will do, decided and checked once: :class:`StochasticPlan`.

:func:`plan_pdem` and :func:`plan_mcs` take the study and the command's settings, check every
one of them (a bad one is a :class:`~orchestrator.errors.StudyError` naming it, before anything
is computed), and return a frozen :class:`StochasticPlan`. Every later step of the run
(:mod:`.running`, :mod:`.model`, :mod:`.statistics`) reads from the plan; nothing there
re-validates the study or rebuilds its irregularity model.

The plan holds the study (validated once, with the recorded channels and the engine set), the
engine class and its declarations, the channels and their roles (stored, with a GPDEE density,
derived indices), the irregularity model, the points and their probabilities, the keep rule,
the batch rule, the Eurocode limits of every channel and the statistics key of the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any

import numpy as np

from pdem.points import mc_points, point_set

from ..config.study import Study
from ..coupling import indices
from ..coupling.interface import irregularity_model
from ..coupling.layout import TimeGrid, time_grid, train_layout
from ..coupling.observers import channel_catalogue
from ..engines.registry import engine_class
from ..errors import StudyError
from ..fmi.locate import fmu_record, locate_fmus
from ..fmi.vehicle_fmus import bridge_choice, vehicle_plan
from ..io.filelock import check_output_folder
from .budget import MEMORY_FRACTION, available_memory, check_budget, estimate, step_setting
from .limits import channel_limits
from .parameters import DEFAULT_PARAMETER_POINTS, JointPoints, joint_points, parameter_design, \
    parameter_points, product_points

__all__ = [
    "DEFAULT_CHANNELS",
    "DEFAULT_INDEX_CHANNELS",
    "DEFAULT_POINTS",
    "DEFAULT_SAMPLES",
    "EXTREME_ESTIMATORS",
    "KEEP_ALL_UP_TO",
    "KEEP_BEYOND",
    "MAX_BATCH",
    "StochasticSettings",
    "StochasticPlan",
    "default_keep_samples",
    "batch_size",
    "resolve_channels",
    "plan_pdem",
    "plan_mcs",
    "check_figure_folder",
]

#: The stochastic channels by default (the paper's Figs. 4–7).
DEFAULT_CHANNELS: tuple[str, ...] = ("bridge.span1.mid.az", "bridge.span1.mid.z",
                                     "car1.body.az", "car1.body.z")

#: The running-safety and comfort indices of car 1 analysed by default (:mod:`orchestrator.coupling.indices`).
DEFAULT_INDEX_CHANNELS: tuple[str, ...] = (
    "car1.wheelset*.Q_over_P", "car1.wheelset*.unloading", "car1.wheelset*.lateral_force",
    "car1.body.sperling_z", "car1.body.sperling_y", "car1.body.comfort")

#: Representative points of a PDEM study on a point set other than ``theta`` (the paper's 300).
DEFAULT_POINTS = 300

#: Samples of a Monte Carlo study by default.
DEFAULT_SAMPLES = 5000

#: Values of :attr:`StochasticSettings.extreme`.
EXTREME_ESTIMATORS = ("auto", "samples", "gaussian", "control-variate")

KEEP_ALL_UP_TO = 1000
"""An MCS of at most this many samples keeps every history by default."""
KEEP_BEYOND = 1000
"""A larger MCS keeps the first this many by default: its figures and ``compare`` use the
streamed statistics, histograms and maxima, and the histories are kept for inspection only. At
the paper's case with the 19 default channels a kept history costs about 0.33 MB (float32, gzip),
so keeping all 5000 of an MCS-5000 wrote 1.66 GB; 1000 are about 0.33 GB."""

MAX_BATCH = 50
"""Most samples per task of an engine that integrates samples together (``supports_batch``)."""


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
        stored on one fixed grid by a mass-conserving cell-average remap
        (:func:`pdem.gpdee.shift_density`).
    densities : tuple of str, optional
        Channel names or patterns whose density is solved with the GPDEE (the others get their
        moments and extreme values only); default: every channel except the derived indices
        (:mod:`orchestrator.coupling.indices`), which get a density only when named here.
    batch_size : int, optional
        Samples per task; default :func:`batch_size`: 1 for the co-simulation, and for the
        monolithic engine ``min(MAX_BATCH, ceil(n / workers))`` so that every worker gets work.
    fmu_dir : str, optional
        FMU directory for the co-simulation (default: the study's, then the build cache).
    keep_samples : int, optional
        Store the histories of the first ``keep_samples`` samples only (MCS; default: all for
        PDEM, whose GPDEE needs them; for MCS, :func:`default_keep_samples`). Moments, maxima
        and the MCS histogram always include every sample.
    extreme : {"auto", "samples", "gaussian", "control-variate"}
        Estimator of the distribution of the maximum over the passage (PDEM): ``"samples"``, the
        representative points' own maxima with their probabilities; ``"gaussian"``, the Gaussian
        closure (:func:`pdem.extremes.gaussian_closure_maxima`: maxima of ``closure_paths``
        Gaussian paths with the points' mean and covariance, exact when the points reproduce the
        covariance, the model is linear and the irregularity Gaussian); ``"auto"``: the closure
        for the random-function representation, whose points reproduce the covariance exactly,
        else the samples; with ``[random.parameters]`` on the product design, a mixture of
        closures, one per parameter point (``closure_paths`` in all, shared in proportion to
        the points' probabilities). Under the closure a derived index (nonlinear in the
        irregularity) is evaluated on the Gaussian paths of the channels it is computed from
        (:mod:`orchestrator.analysis.index_tails`). ``"control-variate"`` (a Hertz-contact
        study, MCS or PDEM on points drawn from the irregularity's distribution; the
        ``"auto"`` of such a study): the samples' maxima corrected by those of the
        linearised-contact companion on the same points and on ``closure_paths`` more
        (:mod:`orchestrator.analysis.companion`,
        :func:`pdem.control_variate.control_variate_extreme`), every channel and index.
    closure_paths : int
        Gaussian paths of the closure, or the linear companion's extra points under
        ``"control-variate"`` (either's own sampling noise is at most that of an MCS of as many
        samples).
    parameter_points : int, optional
        With ``[random.parameters]`` on the ``theta`` points: the parameter points ``K`` of the
        product design (:mod:`.parameters`; default the study's ``[random] parameter_points``,
        else :data:`~orchestrator.analysis.parameters.DEFAULT_PARAMETER_POINTS`).
    parameter_point_set : str, optional
        Their point set (:data:`~orchestrator.analysis.parameters.PARAMETER_POINT_SETS`;
        default the study's ``[random] parameter_point_set``, else ``"grid"`` for one random
        parameter, ``"sobol"`` for more).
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
    parameter_points: int | None = None
    parameter_point_set: str | None = None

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


def default_keep_samples(method: str, n_samples: int) -> int:
    """How many sample histories a study stores when ``keep_samples`` is not given.

    Every one for PDEM (the GPDEE reads them all) and for an MCS of at most
    :data:`KEEP_ALL_UP_TO` samples; :data:`KEEP_BEYOND` for a larger MCS.
    """
    if method == "pdem" or n_samples <= KEEP_ALL_UP_TO:
        return int(n_samples)
    return KEEP_BEYOND


def batch_size(requested: int | None, supports_batch: bool, n_todo: int, n_workers: int) -> int:
    """Samples per task: the one rule of the budget estimate and of the run.

    ``requested`` if given; else 1 for an engine that runs one sample at a time, and
    ``min(MAX_BATCH, ceil(n_todo / n_workers))`` (at least 1) for one that integrates samples
    together, so that every worker gets work.
    """
    if requested is not None:
        return int(requested)
    if not supports_batch or n_todo < 1:
        return 1
    return max(1, min(MAX_BATCH, math.ceil(n_todo / max(1, int(n_workers)))))


def _catalogue(study: Study) -> dict:
    """Recorded and derived channels of a study, name → ChannelSpec."""
    return {**channel_catalogue(study.train.n_cars, study.bridge.n_spans),
            **indices.index_catalogue(study.train.n_cars)}


def resolve_channels(study: Study, patterns: Sequence[str]) -> list[str]:
    """The catalogue's channel names that ``patterns`` match, in pattern order, each once.

    Raises
    ------
    StudyError
        ``channels``: a pattern that matches nothing.
    """
    catalogue = list(_catalogue(study))
    names: list[str] = []
    for pattern in patterns:
        hits = [n for n in catalogue if fnmatchcase(n, pattern)]
        if not hits:
            raise StudyError("channels", f"pattern {pattern!r} matches no channel of this train "
                                         f"and bridge (e.g. {catalogue[0]!r}, 'car1.body.az')")
        names += [n for n in hits if n not in names]
    return names


def check_figure_folder(folder, setting: str) -> Path:
    """Refuse, before any computation, a figure folder that is a file or cannot be made."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise StudyError(setting, f"{folder} is an existing file, not a folder for figures")
    check_output_folder(folder / "figure.png", setting)
    return folder


@dataclass(frozen=True, eq=False)
class StochasticPlan:
    """Everything a PDEM or MCS run reads, decided once (:func:`plan_pdem`, :func:`plan_mcs`).

    Attributes
    ----------
    method : {"pdem", "mcs"}
    study : Study
        Validated once, with ``output.channels`` the engine channels of :attr:`channels` and
        ``engine.name`` :attr:`engine`.
    engine : str
        The engine's registry name; :attr:`engine_cls` its class (``runs_fmus``,
        ``supports_batch``, ``linear_in_irregularity``, ``coupling_label``).
    settings : StochasticSettings
        With ``extreme`` resolved to ``"samples"``, ``"gaussian"`` or ``"control-variate"``.
    channels : tuple of str
        The stochastic channels (stored; recorded channels and derived indices).
    densities : frozenset of str
        The channels whose density the GPDEE solves (PDEM only; empty for MCS).
    index_channels : tuple of str
        The derived indices among :attr:`channels` (computed from the recorded histories).
    irregularity_model
        The study's irregularity model (:func:`orchestrator.coupling.interface.irregularity_model`).
    points : ndarray, shape (n_samples, n_dim)
    probabilities : ndarray, shape (n_samples,)
    meta : dict
        Root attributes that identify the file (``method``, ``point_set``, ``n_samples``,
        ``point_seed``, ``fmus``, ``keep_samples``): a rerun resumes only a file with these.
    keep_samples : int
        Histories stored (the first ``keep_samples`` samples).
    limits : dict
        Channel name → its limits ``((label, value), ...)`` (:func:`channel_limits`).
    statistics_key : str
        The settings the statistics depend on, as JSON (root ``statistics_settings``).
    grid : TimeGrid
        The analysis time grid and the train-front positions.
    units : dict
        Channel name → ``(unit, description)`` for the file.
    vehicle_fmu : str or None
        The vehicle FMUs the co-simulation runs (``VehiclePlan.label``), None without FMUs.
    bridge_fmu : str or None
        The bridge FMU the co-simulation runs (``"native"`` or ``"python"``), None without FMUs.
    in_memory : tuple of str
        The channels whose histories the statistics need (the GPDEE's and the closure's, the
        basis channels) and that the run keeps in memory for them, as stored (rounded to the
        file's precision), when the budget leaves room for them; empty: they are read back
        from the file.
    basis_channels : tuple of str
        Recorded inputs of the derived indices that are not stochastic channels themselves,
        stored for every point under ``basis/<name>/samples`` when the indices' maxima come
        from the Gaussian paths of their inputs (the closure with derived indices); empty
        otherwise.
    joint : JointPoints or None
        With ``[random.parameters]``: how :attr:`points` cover the irregularity and the
        parameters (:mod:`.parameters`); None without.
    """

    method: str
    study: Study
    engine: str
    engine_cls: type
    settings: StochasticSettings
    channels: tuple[str, ...]
    densities: frozenset[str]
    index_channels: tuple[str, ...]
    irregularity_model: Any
    points: np.ndarray
    probabilities: np.ndarray
    meta: Mapping[str, Any]
    keep_samples: int
    limits: Mapping[str, tuple[tuple[str, float], ...]]
    statistics_key: str
    grid: TimeGrid
    units: Mapping[str, tuple[str, str]] = field(default_factory=dict)
    vehicle_fmu: str | None = None
    bridge_fmu: str | None = None
    in_memory: tuple[str, ...] = ()
    joint: JointPoints | None = None

    @property
    def random(self):
        """The study's random parameters (:class:`~orchestrator.config.random_parameters.RandomParameters`), or None."""
        return self.study.random
    basis_channels: tuple[str, ...] = ()

    @property
    def n_samples(self) -> int:
        return int(self.points.shape[0])

    @property
    def control_variate(self) -> bool:
        """Whether the maxima are estimated with the linear companion as control variate."""
        return self.settings.extreme == "control-variate"

    @property
    def closure_groups(self) -> np.ndarray | None:
        """The samples' parameter points, whose Gaussian processes the closure mixes (a product
        design with random parameters and a random irregularity); None: one process."""
        return None if self.joint is None else self.joint.closure_groups

    def closure(self, name: str) -> bool:
        """Whether the channel's maximum is estimated by the Gaussian closure (a derived
        index's: evaluated on the Gaussian paths of its inputs, :mod:`.index_tails`)."""
        return self.method == "pdem" and self.settings.extreme == "gaussian"

    def batch_size(self, n_todo: int, n_workers: int) -> int:
        """Samples per task for ``n_todo`` samples on ``n_workers`` (:func:`batch_size`)."""
        return batch_size(self.settings.batch_size, self.engine_cls.supports_batch, n_todo,
                          n_workers)


def _control_variate_refusal(study: Study, method: str, point_set: str) -> str | None:
    """Why the linear companion's control variate does not apply to the study, or None."""
    if not study.contact.hertz:
        return ("'control-variate' corrects a Hertz-contact model by its linearised companion; "
                "this model is already linear (rigid contact): its maxima are exact from the "
                "Gaussian closure ('gaussian', pdem) or its own samples")
    if study.track.representation != "random-function":
        return ("'control-variate' superposes the companion on the random-function "
                "representation's fixed wavenumbers; set track.representation = "
                "'random-function'")
    if study.track.profile:
        return ("'control-variate' needs a random irregularity only; a deterministic "
                "track.profile is not in the companion's basis")
    if method == "pdem" and point_set == "theta":
        return ("'control-variate' needs points drawn from the irregularity's distribution "
                "(mcs, or pdem with --point-set sobol or mc), not the Θ family of the "
                "random-function points, whose maxima are not those of the process")
    return None


def _extreme_estimator(study: Study, cls: type, method: str, extreme: str,
                       point_set: str = "mc", mixture: bool = False) -> str:
    """``"samples"``, ``"gaussian"`` or ``"control-variate"``: what
    :attr:`StochasticSettings.extreme` means here.

    ``auto``: the Gaussian closure for PDEM on a linear model with the random-function
    representation (with random parameters, when ``mixture``: the product design on the Θ
    points, whose parameter points are each a Gaussian process: a mixture of closures); the
    linear companion's control variate for a Hertz-contact study on points drawn from the
    irregularity's distribution (:mod:`orchestrator.analysis.companion`,
    :mod:`pdem.control_variate`); the samples' own maxima otherwise.

    Raises
    ------
    StudyError
        The closure asked for where it is not exact: an MCS (its maxima are its estimate), or an
        engine whose equations are not declared linear in the irregularity for this study
        (:meth:`~orchestrator.engines.base.Engine.linear_for`, the declaration PEM relies on
        too); the control variate where :func:`_control_variate_refusal` gives a reason.
    """
    # a measured profile adds a deterministic part the closure's zero-mean paths do not carry,
    # and random parameters make the response a mixture of Gaussians: one closure per
    # parameter point, which only the product design has (a joint point set's samples each
    # have their own parameters)
    linear = cls.linear_for(study) and not study.track.profile and (study.random is None
                                                                    or mixture)
    cv_refusal = _control_variate_refusal(study, method, point_set)
    if extreme == "auto":
        if method == "pdem" and linear and study.track.representation == "random-function":
            return "gaussian"
        return "control-variate" if cv_refusal is None else "samples"
    if extreme == "gaussian":
        if method != "pdem":
            raise StudyError("extreme", "the Gaussian closure estimates the maximum from "
                                        "PDEM points; an MCS's own maxima are its estimate")
        if not linear:
            raise StudyError("extreme", f"'gaussian' needs a model linear in the irregularity, "
                                        f"and the {cls.name} engine does not declare it for "
                                        "this study (e.g. [contact] model = 'hertz': a wheel "
                                        "may lift, or a deterministic track.profile), or the "
                                        "study has [random.parameters] on points other than "
                                        "the product design on the theta points (the closure "
                                        "is then one Gaussian process per parameter point)")
    if extreme == "control-variate" and cv_refusal is not None:
        raise StudyError("extreme", cv_refusal)
    return extreme


def _statistics_key(method: str, settings: StochasticSettings) -> str:
    """The settings that statistics depend on, as JSON (root ``statistics_settings``)."""
    return json.dumps({"method": method, "n_grid": int(settings.n_grid),
                       "margin": float(settings.margin), "limiter": settings.limiter,
                       "pdf_every": int(settings.pdf_every), "center": bool(settings.center),
                       "densities": None if settings.densities is None
                       else list(settings.densities),
                       # only when used, so that files written before the closure keep their key
                       **({"extreme": settings.extreme,
                           "closure_paths": int(settings.closure_paths)}
                          if settings.extreme in ("gaussian", "control-variate") else {})},
                      sort_keys=True)


def _density_channels(method: str, names: Sequence[str], settings: StochasticSettings
                      ) -> frozenset[str]:
    """The one rule of which channels get a GPDEE density (PDEM only)."""
    if method != "pdem":
        return frozenset()
    if settings.densities is None:
        return frozenset(n for n in names if not indices.is_index(n))
    return frozenset(n for n in names
                     if any(fnmatchcase(n, pattern) for pattern in settings.densities))


def _check_count(n, setting: str) -> int:
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise StudyError(setting, f"must be an integer >= 2, got {n!r}")
    return int(n)


def _check_seed(seed) -> None:
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise StudyError("seed", f"must be a non-negative integer, got {seed!r}")


def _check_theta_count(model, n: int) -> None:
    """Refuse fewer Θ points than ``2 N_total + 1``: below it the points lose the discrete
    orthogonality that makes every second moment exact, and the error is silent (300 instead
    of 301 points on the default study: std 2.33 % off PEM on the deck acceleration, 3.25 % on
    its deflection, 1.03 % on the car-body acceleration; 0.00 % with 301).
    Choosing N from the points instead would change the irregularity model behind the user's
    back (the study's ``track.wavenumbers``, which PEM and ``compare`` read), so the user
    chooses."""
    need = model.exact_points
    if n < need:
        fewer = (n - 1) // (2 * len(model.fields))
        lower = f"lower track.wavenumbers (to {fewer} for {n} points), " if fewer >= 1 else ""
        raise StudyError("points", f"must be at least 2 N + 1 = {need} for the random-function "
                                   f"points (N = {model.n_total} wavenumbers), got {n}: fewer "
                                   "lose the discrete orthogonality that makes the mean and "
                                   f"std exact; pass {need} or more, {lower}or choose another "
                                   "`point_set`")


def _pdem_points(model, n_points: int | None, point_set_name: str | None, seed: int | None):
    """Points and probabilities of a PDEM run (``theta``: the random-function points)."""
    rf = getattr(model, "representation", "shf") == "random-function"
    name = point_set_name or ("theta" if rf else "gp")
    if name == "theta":
        if not rf:
            raise StudyError("point_set", "'theta' needs track.representation = "
                                            "'random-function'")
        n = _check_count(model.exact_points if n_points is None else n_points, "points")
        _check_theta_count(model, n)
        points, prob = model.theta_points(n)
        return name, points, prob
    n = _check_count(DEFAULT_POINTS if n_points is None else n_points, "points")
    try:
        points, prob = point_set(name, n, model.n_dim, rng=seed)
    except ValueError as exc:
        raise StudyError("point_set", str(exc)) from None
    if rf and np.any(points <= 0.0):
        raise StudyError("point_set", f"{name!r} has coordinates at 0, which the "
                                        "random-function representation's normal coordinates "
                                        "cannot take")
    return name, points, prob


def plan_pdem(study: Study, *, out: str | Path, n_points: int | None = None,
              point_set_name: str | None = None, seed: int | None = None,
              engine: str | None = None, workers: int = 1, scheduler: Any = None,
              figures: str | Path | None = None,
              settings: StochasticSettings | None = None) -> StochasticPlan:
    """The plan of :func:`orchestrator.analysis.stochastic.run_pdem` (same parameters)."""
    if seed is not None:
        _check_seed(seed)
    if study.random is not None:
        return _plan_pdem_random(study, out=out, n_points=n_points,
                                 point_set_name=point_set_name, seed=seed, engine=engine,
                                 workers=workers, scheduler=scheduler, figures=figures,
                                 settings=settings)
    model = _random_irregularity(study, "PDEM")
    theta = point_set_name in (None, "theta") and \
        getattr(model, "representation", "shf") == "random-function"
    n = _check_count(n_points if n_points is not None
                     else (model.exact_points if theta else DEFAULT_POINTS), "points")

    def draw():
        name, points, prob = _pdem_points(model, n_points, point_set_name, seed)
        return points, prob, {"method": "pdem", "point_set": name,
                              "n_samples": int(points.shape[0]),
                              "point_seed": -1 if seed is None else int(seed)}

    return _plan(study, "pdem", model, n, draw, out=out, engine=engine, workers=workers,
                 scheduler=scheduler, figures=figures, settings=settings)


def _plan_pdem_random(study: Study, *, out, n_points, point_set_name, seed, engine, workers,
                      scheduler, figures, settings) -> StochasticPlan:
    """:func:`plan_pdem` of a study with ``[random.parameters]`` (:mod:`.parameters`): the
    product design on the ``theta`` points (and on a smooth rail, the parameter points alone),
    a joint point set otherwise."""
    settings = settings or StochasticSettings()
    random = study.random
    model = irregularity_model(study)
    n_irr = 0 if model is None else model.n_dim
    rf = model is not None and getattr(model, "representation", "shf") == "random-function"
    product = model is None or (rf and point_set_name in (None, "theta"))
    if model is None and point_set_name not in (None, "theta"):
        raise StudyError("point_set", "names an irregularity point set on a smooth rail "
                                      "(track.irregularity = 'none'): the points are the "
                                      "parameters', set by `parameter_point_set`")
    if not product and (settings.parameter_points is not None
                        or settings.parameter_point_set is not None):
        raise StudyError("parameter_points", "and `parameter_point_set` choose the parameter "
                                             "points of the product design on the theta points; "
                                             f"the {point_set_name!r} points are drawn in the "
                                             "joint dimensions")
    if product:
        pset, k = parameter_design(
            random, settings.parameter_points, settings.parameter_point_set,
            n_points if model is None and n_points is not None else DEFAULT_PARAMETER_POINTS)
        u, pu = parameter_points(pset, k, random.n_dim, seed)
        if model is None:
            theta, pt = np.zeros((1, 0)), np.ones(1)
        else:
            m = model.exact_points if n_points is None else _check_count(n_points, "points")
            _check_theta_count(model, m)
            theta, pt = model.theta_points(m)
        joint = product_points(theta, pt, u, pu)
        meta = {"point_set": "theta" if model is not None else "none",
                "parameter_point_set": pset, "parameter_points": int(k)}
    else:
        n = _check_count(DEFAULT_POINTS if n_points is None else n_points, "points")
        name = point_set_name or "gp"
        try:
            points, prob = point_set(name, n, n_irr + random.n_dim, rng=seed)
        except ValueError as exc:
            raise StudyError("point_set", str(exc)) from None
        if np.any(points[:, n_irr:] <= 0.0) or (rf and np.any(points <= 0.0)):
            raise StudyError("point_set", f"{name!r} has coordinates at 0, where the inverse "
                                            "CDFs are infinite")
        joint = joint_points(points, prob, n_irr)
        meta = {"point_set": name}
    meta.update(method="pdem", n_samples=int(joint.points.shape[0]),
                point_seed=-1 if seed is None else int(seed), design=joint.design)

    def draw():
        return joint.points, joint.probabilities, dict(meta)

    return _plan(study, "pdem", model, joint.points.shape[0], draw, out=out, engine=engine,
                 workers=workers, scheduler=scheduler, figures=figures, settings=settings,
                 joint=joint)


def plan_mcs(study: Study, *, out: str | Path, n_samples: int, seed: int = 0,
             engine: str | None = None, workers: int = 1, scheduler: Any = None,
             figures: str | Path | None = None,
             settings: StochasticSettings | None = None) -> StochasticPlan:
    """The plan of :func:`orchestrator.analysis.stochastic.run_mcs` (same parameters)."""
    n = _check_count(n_samples, "samples")
    _check_seed(seed)
    random = study.random
    model = _random_irregularity(study, "MCS") if random is None else irregularity_model(study)
    n_irr = 0 if model is None else model.n_dim
    n_par = 0 if random is None else random.n_dim
    joint = None
    if random is not None:  # the joint distribution: one uniform draw over every coordinate
        points, prob = mc_points(n, n_irr + n_par, rng=int(seed))
        joint = joint_points(points, prob, n_irr)

    def draw():
        if joint is not None:
            return joint.points, joint.probabilities, {
                "method": "mcs", "point_set": "mc", "n_samples": n, "point_seed": int(seed),
                "design": "joint"}
        points, prob = mc_points(n, model.n_dim, rng=int(seed))
        return points, prob, {"method": "mcs", "point_set": "mc", "n_samples": n,
                              "point_seed": int(seed)}

    return _plan(study, "mcs", model, n, draw, out=out, engine=engine, workers=workers,
                 scheduler=scheduler, figures=figures, settings=settings, joint=joint)


def _random_irregularity(study: Study, method: str):
    model = irregularity_model(study)
    if model is None:
        raise StudyError("track.irregularity",
                         f"is 'none': {method} needs a random irregularity "
                         "(vertical, alignment, cross-level or all)")
    return model


def _plan(study: Study, method: str, model, n: int, draw, *, out, engine: str | None,
          workers, scheduler, figures, settings: StochasticSettings | None,
          joint: JointPoints | None = None) -> StochasticPlan:
    """Check everything that can be checked, in the order a user meets the settings, then
    draw the points; nothing here computes a sample."""
    check_output_folder(out, "out")
    settings = settings or StochasticSettings()
    if study.random is None and (settings.parameter_points is not None
                                 or settings.parameter_point_set is not None):
        raise StudyError("parameter_points", "and `parameter_point_set` apply to a study with "
                                             "[random.parameters]")
    engine = engine or study.engine.name
    names = resolve_channels(study, settings.channels)
    study = study.with_overrides({"output.channels": indices.engine_channels(names),
                                  "engine.name": engine})
    cls = engine_class(engine)
    keep = settings.keep_samples
    keep = default_keep_samples(method, n) if keep is None else int(keep)
    if method == "pdem" and keep != n:
        raise StudyError("keep_samples", f"a PDEM study keeps every history (its GPDEE needs "
                                           f"them): {n}, got {keep}")
    keep = min(keep, n)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise StudyError("workers", f"must be a positive integer, got {workers!r}")
    n_workers = 1 if scheduler is not None else int(workers)
    n_dim = (0 if model is None else model.n_dim) + (0 if study.random is None
                                                     else study.random.n_dim)
    # the closure's choice does not depend on the point set (the control variate's does);
    # with random parameters it needs the product design's parameter points
    mixture = joint is not None and joint.closure_groups is not None
    closure = _extreme_estimator(study, cls, method, settings.extreme,
                                 mixture=mixture) == "gaussian"
    index_channels = tuple(c for c in names if indices.is_index(c))
    # the indices' inputs stored as a basis for their Gaussian paths (closure only)
    basis = tuple(c for c in indices.engine_channels(index_channels) if c not in names) \
        if method == "pdem" and closure else ()
    est = estimate(study, n_samples=n, n_dim=n_dim, n_channels=len(names) + len(basis),
                   n_grid=settings.n_grid if method == "pdem" else 0,
                   batch=batch_size(settings.batch_size, cls.supports_batch, n, n_workers),
                   engine=engine, kept=keep, value_bytes=study.output.precision // 8)
    check_budget(est, steps=step_setting(study),
                 samples="points" if method == "pdem" else "samples", out=out)
    points, probabilities, meta = draw()
    settings = replace(settings, extreme=_extreme_estimator(study, cls, method,
                                                             settings.extreme,
                                                             meta["point_set"], mixture))
    path = Path(out)
    if path.suffix not in (".h5", ".hdf5"):
        raise StudyError("out", f"must be an HDF5 file name ending in .h5, got {out}")
    if figures is not None:
        check_figure_folder(figures, "figures")
    vehicle = bridge_kind = None
    if cls.runs_fmus:  # which FMUs and vehicle FMUs; a bad [train.fmus] stops here
        meta["fmus"] = fmu_record(study, settings.fmu_dir)
        found, bridge = locate_fmus(settings.fmu_dir or study.engine.fmu_dir or None,
                               n_contacts=train_layout(study.train.cars).n_contacts,
                               fmi=study.engine.fmi)
        vehicle = vehicle_plan(study, found).label
        bridge_kind = bridge_choice(study, bridge)[1]  # a missing native bridge stops here
    else:
        meta["fmus"] = "[]"
    meta["keep_samples"] = keep
    catalogue = _catalogue(study)
    densities = _density_channels(method, names, settings)
    closure = method == "pdem" and settings.extreme == "gaussian"
    needed = tuple(c for c in names if c in densities or (closure and c not in index_channels)
                   ) + basis
    held = len(needed) * n * est.n_instants * (study.output.precision // 8)
    in_memory = needed if est.memory + held <= MEMORY_FRACTION * available_memory() else ()
    return StochasticPlan(
        method=method, study=study, engine=engine, engine_cls=cls, settings=settings,
        channels=tuple(names), densities=densities, index_channels=index_channels,
        irregularity_model=model, points=points, probabilities=probabilities, meta=meta,
        keep_samples=keep, limits={c: tuple(channel_limits(c, study)) for c in names},
        statistics_key=_statistics_key(method, settings), grid=time_grid(study),
        units={c: (catalogue[c].unit, catalogue[c].description) for c in names},
        vehicle_fmu=vehicle, bridge_fmu=bridge_kind, in_memory=in_memory, joint=joint,
        basis_channels=basis)
