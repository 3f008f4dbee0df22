"""The study: one TOML file describing a train–bridge run, validated before anything runs.

A study file holds only the keys it changes; it is merged over the embedded default
(``default_study.toml``, the paper's case), and command-line flags override both. Every setting
is checked here, before an FMU is touched: a bad one raises :class:`StudyError` naming the setting
and its allowed range, which the CLI turns into exit code 2.

>>> study = load_study(overrides={"train.speed_kmh": 300.0})
>>> study.train.speed_m_s
83.33333333333333
"""

from __future__ import annotations

import copy
import logging
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from fnmatch import fnmatchcase
from importlib import resources
from pathlib import Path
from typing import Any

from fmus.bridge.kernel import BridgeParams
from fmus.errors import ParameterError
from fmus.vehicle.params import PRESETS, VehicleParams
from track.irregularity import PARTITIONS, PLACEMENTS, STEPS_PER_PERIOD
from track.random_function import SPACINGS
from track.psd import PSD_FAMILIES, GermanHighSpeedPSD

from ..coupling.algorithms import ALGORITHMS
from ..coupling.observers import channel_catalogue
from ..engines.registry import ENGINES, engine_class
from ..errors import StudyError
from .random_parameters import RandomParameters, parse_random

logger = logging.getLogger(__name__)

__all__ = [
    "StudyError",
    "Study",
    "TrainConfig",
    "BridgeConfig",
    "TrackConfig",
    "RunConfig",
    "CouplingConfig",
    "OutputConfig",
    "EngineConfig",
    "ContactConfig",
    "CONTACT_MODELS",
    "CAR_PARAMETERS",
    "IRREGULARITY_CASES",
    "default_study_text",
    "load_study",
    "study_from_dict",
    "dump_toml",
]

#: The FMI parameter names of ``Vehicle.fmu`` a car type defines (docs/interfaces.md), SI units.
CAR_PARAMETERS: tuple[str, ...] = VehicleParams.names()
#: The bridge parameters ``BridgeParams`` checks.
BRIDGE_PARAMETERS: tuple[str, ...] = tuple(f.name for f in fields(BridgeParams))

#: Irregularity case → the fields (rows of ``TrackIrregularity.evaluate``) it excites.
IRREGULARITY_CASES: dict[str, tuple[str, ...]] = {
    "none": (),
    "vertical": ("vertical",),
    "alignment": ("alignment",),
    "cross-level": ("cross_level",),
    "all": ("alignment", "cross_level", "vertical"),
}
#: ``family-level`` names of the spectra in :data:`track.psd.PSD_FAMILIES` (the German family's
#: levels are the keys of its amplitude table).
PSD_NAMES: tuple[str, ...] = tuple(f"{family}-{level}" for family in PSD_FAMILIES
                                   for level in GermanHighSpeedPSD.A_V)
#: ``[track] representation``: the paper's SHF, or the fixed-frequency random-function one.
REPRESENTATIONS = ("shf", "random-function")
#: At least this many time steps per period of the shortest excited wavelength (docs/model.md).
MAX_SPEED_KMH = 600.0

#: ``[contact] model``: wheels on the rail (the paper's) or on nonlinear Hertz springs.
CONTACT_MODELS = ("rigid", "hertz")
#: The vehicle FMU's parameter that switches Hertz contact on: each wheel's static compression.
FMU_CONTACT_PARAMETER = "delta0"

#: ``[engine] vehicle_fmu``: the C vehicle, the pythonfmu vehicle, or native where it was built.
VEHICLE_FMU_CHOICES = ("auto", "native", "python")
#: ``[engine] bridge_fmu``: the C bridge, the pythonfmu bridge, or native where it was built.
BRIDGE_FMU_CHOICES = ("auto", "native", "python")
#: ``[engine] fmi``: the FMI version of the Vehicle and Bridge FMUs the co-simulation runs.
FMI_VERSIONS = (2, 3)


def default_study_text() -> str:
    """The embedded default study (the paper's case) as TOML text."""
    return resources.files("orchestrator.config").joinpath("default_study.toml").read_text()


# --------------------------------------------------------------------------------------------
# configuration dataclasses
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainConfig:
    """The train.

    Parameters
    ----------
    car_types : tuple of str, shape (n_cars,)
        Type name of each car, from the front.
    cars : tuple of dict, shape (n_cars,)
        The full ``Vehicle.fmu`` parameter set of each car (type values plus overrides), SI units.
    speed_kmh : float
        Constant speed [km/h].
    fmus : dict of int to str
        Car number (1 = front) → a vehicle FMU of the user's for that car (``[train.fmus]``);
        the other cars run the project's vehicle (``engine.vehicle_fmu``).
    """

    car_types: tuple[str, ...]
    cars: tuple[dict[str, float], ...]
    speed_kmh: float
    fmus: dict[int, str] = field(default_factory=dict)

    @property
    def speed_m_s(self) -> float:
        """Speed [m/s]."""
        return self.speed_kmh / 3.6

    @property
    def n_cars(self) -> int:
        return len(self.cars)

    @property
    def n_wheelsets(self) -> int:
        return 4 * len(self.cars)


@dataclass(frozen=True)
class BridgeConfig:
    """The bridge, in the ``Bridge.fmu`` parameter names (docs/interfaces.md); SI units.

    ``n_modes`` is ``None`` to keep the FMU's own default (0 = full FE).
    """

    n_spans: int
    span_length: float
    n_elements: int
    m: float
    EI_y: float
    EI_z: float
    GI_t: float
    I_0: float
    rho: float
    E: float
    damping_ratio: float
    e: float
    h4: float
    n_modes: int | None = None

    @property
    def length(self) -> float:
        """Total bridge length [m]."""
        return self.n_spans * self.span_length

    def fmu_parameters(self) -> dict[str, float]:
        """Parameter name → value to set on ``Bridge.fmu`` (``n_modes`` only when chosen)."""
        names = ("n_spans", "span_length", "n_elements", "m", "EI_y", "EI_z", "GI_t", "I_0",
                 "rho", "E", "damping_ratio", "e", "h4")
        params = {name: float(getattr(self, name)) for name in names}
        if self.n_modes is not None:
            params["n_modes"] = float(self.n_modes)
        return params


@dataclass(frozen=True)
class TrackConfig:
    """Rail irregularity and its non-stationary modulation (docs/model.md, Eq. 21)."""

    irregularity: str
    psd: str
    wavelength_min: float
    wavelength_max: float
    n_components: int
    partition: str
    placement: str
    modulation_c: float
    transition_length: float
    seed: int
    representation: str = "random-function"
    wavenumbers: int = 150
    wavenumber_spacing: str = "log-linear"
    profile: str = ""

    @property
    def fields(self) -> tuple[str, ...]:
        """Irregularity fields this case excites (subset of alignment, cross_level, vertical)."""
        return IRREGULARITY_CASES[self.irregularity]

    @property
    def psd_family(self) -> str:
        return self.psd.split("-")[0]

    @property
    def psd_level(self) -> str:
        return self.psd.split("-")[1]


@dataclass(frozen=True)
class RunConfig:
    """Time stepping and the run's extent.

    Parameters
    ----------
    dt : float
        The time step actually used [s] (already reduced if the band needed it).
    dt_requested : float
        The step the study asked for [s].
    run_in : float
        Track length before the transition ``L0`` [m].
    tail : float
        Free-vibration time after the last wheelset has left the bridge [s].
    """

    dt: float
    dt_requested: float
    run_in: float
    tail: float


@dataclass(frozen=True)
class CouplingConfig:
    """Co-simulation coupling algorithm (a name of ``orchestrator.coupling.algorithms.ALGORITHMS``)."""

    name: str
    max_iterations: int
    tolerance: float


@dataclass(frozen=True)
class OutputConfig:
    """Channel-name patterns (``fnmatch``) to record, and the bits of stored study samples."""

    channels: tuple[str, ...]
    precision: int = 32

    def select(self, names) -> list[str]:
        """The names matching any pattern, in the order of ``names``."""
        return [n for n in names if any(fnmatchcase(n, p) for p in self.channels)]


@dataclass(frozen=True)
class EngineConfig:
    """Which engine runs the study and where its FMUs are (empty: the build cache).

    ``vehicle_fmu`` is ``"native"`` (the C ``VehicleNative.fmu``), ``"python"`` (the pythonfmu
    ``Vehicle.fmu``) or ``"auto"``: native where it was built, python otherwise
    (:mod:`orchestrator.fmi.vehicle_fmus`). ``fmi`` is the FMI version of the Vehicle and Bridge
    FMUs (2: pythonfmu, 3: pythonfmu3; the native FMUs are built for either version from the
    same C code). ``bridge_fmu`` makes the same choice for the bridge: the C ``BridgeNative.fmu``,
    the pythonfmu ``Bridge.fmu``, or ``"auto"``
    (:func:`orchestrator.fmi.vehicle_fmus.bridge_choice`).
    """

    name: str
    fmu_dir: str
    vehicle_fmu: str = "auto"
    fmi: int = 2
    bridge_fmu: str = "auto"


@dataclass(frozen=True)
class ContactConfig:
    """The wheel–rail contact (``docs/model.md``).

    ``model`` is ``"rigid"`` (every wheelset follows the rail, the paper's assumption) or
    ``"hertz"`` (each wheelset has its own vertical and roll DOFs on two Hertz springs,
    ``P = (δ/G)^{3/2}``, and may lift); ``G`` [m/N^{2/3}] is set directly or from the wheel radius
    by Zhai's ``G = 4.57·10⁻⁸ R^{−0.149}``.
    """

    model: str = "rigid"
    wheel_radius: float = 0.46
    G: float | None = None
    convective: bool = False

    @property
    def rigid_convective(self) -> bool:
        """Rigid contact with the convective terms of the moving contact (``convective``; Hertz
        contact has them by construction, so the setting concerns rigid contact only)."""
        return self.convective and not self.hertz

    @property
    def hertz(self) -> bool:
        return self.model == "hertz"

    @property
    def hertz_constant(self) -> float:
        """``G`` [m/N^{2/3}]: the set value, or Zhai's from ``wheel_radius``."""
        from fmus.vehicle.hertz import hertz_constant

        return self.G if self.G is not None else hertz_constant(self.wheel_radius)

    def fmu_parameters(self, car: Mapping[str, float]) -> dict[str, float]:
        """``{"delta0": G P₀^{2/3}}`` of a car (its parameters) for a vehicle FMU under Hertz
        contact; empty under rigid contact (the FMU's default ``delta0 = 0`` is the rigid wheel,
        and FMUs without the parameter keep working)."""
        if not self.hertz:
            return {}
        from fmus.vehicle.hertz import static_compression

        return {FMU_CONTACT_PARAMETER: static_compression(VehicleParams(**dict(car)),
                                                          self.hertz_constant)}


@dataclass(frozen=True)
class Study:
    """A validated study. Build it with :func:`load_study` or :func:`study_from_dict`.

    ``data`` is the merged study as a nested dict and ``toml_text`` the same as TOML (written
    into every result file, so a result can be re-run). ``random`` holds the random train and
    bridge parameters of ``[random.parameters]`` (:mod:`.random_parameters`), None without.
    """

    train: TrainConfig
    bridge: BridgeConfig
    track: TrackConfig
    run: RunConfig
    coupling: CouplingConfig
    output: OutputConfig
    engine: EngineConfig
    data: Mapping[str, Any]
    contact: ContactConfig = ContactConfig()
    random: RandomParameters | None = None

    @property
    def toml_text(self) -> str:
        return dump_toml(self.data)

    @property
    def stored_toml_text(self) -> str:
        """The study as result files store it: ``engine.fmu_dir`` emptied.

        FMUs are code. A study read back from a result file (``--config`` of an exported study,
        or a resume) must not run whatever a stored path holds by then; the FMUs that ran are
        recorded by path and sha256 in the file's ``fmus`` attribute instead.
        """
        data = copy.deepcopy(dict(self.data))
        data["engine"] = dict(data["engine"], fmu_dir="")
        return dump_toml(data)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Study":
        """A new validated study with dotted-key overrides applied (``{"train.speed_kmh": 300}``)."""
        return study_from_dict(_apply_overrides(copy.deepcopy(dict(self.data)), overrides),
                               _validated_keys=False)


# --------------------------------------------------------------------------------------------
# loading and merging
# --------------------------------------------------------------------------------------------


def load_study(path: str | Path | None = None,
               overrides: Mapping[str, Any] | None = None) -> Study:
    """Load a study: embedded default, then the file at ``path``, then ``overrides``.

    Parameters
    ----------
    path : str or Path, optional
        A TOML study file holding only the keys it changes.
    overrides : mapping, optional
        Dotted setting name → value (``{"train.speed_kmh": 300.0}``); ``None`` values are
        ignored, so CLI flags that were not given can be passed straight through.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        The file is missing or not TOML, a key is unknown, or a value is out of range.
    """
    data = tomllib.loads(default_study_text())
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise StudyError("config", f"cannot be read: {exc}") from None
        except UnicodeDecodeError as exc:
            raise StudyError("config", f"{p} is not a TOML study file (not UTF-8 text: byte "
                                         f"{exc.start} is {exc.object[exc.start]:#04x})") from None
        try:
            user = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise StudyError("config", f"is not valid TOML ({p}): {exc}") from None
        _merge(data, user, prefix="")
    data = _apply_overrides(data, overrides or {})
    return study_from_dict(data, _validated_keys=True)


def _merge(base: dict, user: Mapping, prefix: str) -> None:
    """Merge ``user`` into ``base`` in place, rejecting keys the default does not know."""
    for key, value in user.items():
        name = f"{prefix}{key}"
        open_table = name == "random" or name.startswith(("car_types.", "train.overrides.",
                                                          "train.fmus.", "random."))
        if key not in base and not _optional_key(name) and not open_table:
            raise StudyError(name, f"is not a known setting (known here: {sorted(base)})")
        if isinstance(value, Mapping):
            target = base.setdefault(key, {})
            if not isinstance(target, dict):
                raise StudyError(name, "must be a value, not a table")
            _merge(target, value, prefix=f"{name}.")
        else:
            if isinstance(base.get(key), dict) and not isinstance(value, Mapping):
                raise StudyError(name, "must be a table")
            base[key] = value


def _optional_key(name: str) -> bool:
    return name in ("bridge.n_modes", "car_types.base", "contact.G") or (
        name.startswith("car_types.") and name.endswith(".base"))


def _apply_overrides(data: dict, overrides: Mapping[str, Any]) -> dict:
    for dotted, value in overrides.items():
        if value is None:
            continue
        keys = dotted.split(".")
        node = data
        for depth, key in enumerate(keys[:-1]):
            if key not in node or not isinstance(node[key], dict):
                raise StudyError(dotted, "is not a known setting")
            node = node[key]
        if keys[-1] not in node and not _optional_key(dotted):
            raise StudyError(dotted, "is not a known setting")
        node[keys[-1]] = value
    return data


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


def _number(section: Mapping, key: str, prefix: str, *, low=None, high=None,
            low_open=True, high_open=False, integer=False) -> float | int:
    """Fetch a number and check it lies in its range; the error names the setting and range."""
    name = f"{prefix}.{key}"
    value = section.get(key)
    lo_b = "(" if low_open else "["
    hi_b = ")" if high_open else "]"
    rng = f"{lo_b}{'-inf' if low is None else low}, {'inf' if high is None else high}{hi_b}"
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudyError(name, f"must be {kind} in {rng}, got {value!r}")
    if integer and (isinstance(value, float) and not value.is_integer()):
        raise StudyError(name, f"must be {kind} in {rng}, got {value!r}")
    if not math.isfinite(value):
        raise StudyError(name, f"must be {kind} in {rng}, got {value!r}")
    bad_low = low is not None and (value <= low if low_open else value < low)
    bad_high = high is not None and (value >= high if high_open else value > high)
    if bad_low or bad_high:
        if low is None:
            raise StudyError(name, f"must be {'below' if high_open else 'at most'} {high}, "
                                   f"got {value!r}")
        raise StudyError(name, f"must be in {rng}, got {value!r}")
    return int(value) if integer else float(value)


def _choice(section: Mapping, key: str, prefix: str, allowed) -> str:
    name = f"{prefix}.{key}"
    value = section.get(key)
    if value not in allowed:
        raise StudyError(name, f"must be one of {list(allowed)}, got {value!r}")
    return value


def _fmi_version(engine: Mapping) -> int:
    """``engine.fmi``: 2 or 3 (an integer; ``StudyError`` naming the setting otherwise)."""
    value = engine.get("fmi", 2)
    if isinstance(value, bool) or not isinstance(value, int) or value not in FMI_VERSIONS:
        raise StudyError("engine.fmi", f"must be one of {list(FMI_VERSIONS)}, got {value!r}")
    return int(value)


def _car_type(name: str, car_types: Mapping, seen: tuple[str, ...] = ()) -> dict[str, float]:
    """Resolve a car type to a full parameter dict: a preset, or a study type with a ``base``."""
    if name not in car_types:
        return PRESETS[name].as_dict()
    prefix = f"car_types.{name}"
    table = car_types[name]
    if not isinstance(table, Mapping):
        raise StudyError(prefix, "must be a table of vehicle parameters")
    base = table.get("base")
    known = sorted(set(car_types) | set(PRESETS))
    if base is None and name not in PRESETS:
        raise StudyError(f"{prefix}.base", f"must name the car type it modifies, one of {known}")
    if base is None:
        base = name
        params = PRESETS[name].as_dict()
    elif base not in known or base in seen or base == name:
        raise StudyError(f"{prefix}.base", f"must name another car type of {known}, got {base!r}")
    else:
        params = _car_type(base, car_types, seen + (name,))
    for key, value in table.items():
        if key == "base":
            continue
        if key not in CAR_PARAMETERS:
            raise StudyError(f"{prefix}.{key}",
                             f"is not a vehicle parameter (known: {', '.join(CAR_PARAMETERS)})")
        params[key] = value
    return params


def _check_car(params: Mapping, prefix: str) -> dict[str, float]:
    """Validate a car through the kernel's own checks; the error names the setting."""
    for key in CAR_PARAMETERS:
        value = params[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise StudyError(f"{prefix}.{key}", f"must be a finite number, got {value!r}")
    try:
        return VehicleParams(**{k: float(params[k]) for k in CAR_PARAMETERS}).as_dict()
    except ParameterError as exc:
        if exc.parameter in CAR_PARAMETERS:
            raise StudyError(f"{prefix}.{exc.parameter}", exc.requirement) from None
        raise StudyError(prefix, str(exc)) from None


def _car_fmus(table: Any, n_cars: int) -> dict[int, str]:
    """``[train.fmus]``: car number → FMU path (existence and interface are checked before a
    co-simulation run, :func:`orchestrator.fmi.vehicle_fmus.vehicle_plan`)."""
    if not isinstance(table, Mapping):
        raise StudyError("train.fmus", "must be a table of car number = \"path/Car.fmu\"")
    fmus = {}
    for key, value in table.items():
        if not (str(key).isdigit() and 1 <= int(key) <= n_cars):
            raise StudyError(f"train.fmus.{key}", f"must be a car number in [1, {n_cars}]")
        if not isinstance(value, str) or not value.endswith(".fmu"):
            raise StudyError(f"train.fmus.{key}",
                             f"must be the path of an .fmu file (text), got {value!r}")
        fmus[int(key)] = value
    return fmus


def study_from_dict(data: Mapping[str, Any], _validated_keys: bool = False) -> Study:
    """Validate a merged study dict (every section present) and build a :class:`Study`.

    Each section has its own validator below (``_train`` … ``_engine``); the models own their
    ranges (``VehicleParams``, ``BridgeParams``, the registries of engines, couplings and
    channels), and the sections that depend on others get what they need as arguments.

    Parameters
    ----------
    data : mapping
        The nested study, e.g. ``tomllib.loads(default_study_text())`` with changes.

    Raises
    ------
    StudyError
        A setting is missing, unknown or out of range (the message names it).
    """
    data = copy.deepcopy(dict(data))
    if not _validated_keys:
        reference = tomllib.loads(default_study_text())
        _merge(reference, data, prefix="")
        data = reference
    sections = ("train", "car_types", "bridge", "track", "run", "coupling", "output", "engine",
                "contact", "random")
    for key in data:
        if key not in sections:
            raise StudyError(key, f"is not a known section (known: {list(sections)})")

    train = _train(data["train"], data["car_types"])
    bridge = _bridge(data["bridge"])
    track = _track(data["track"])
    contact = _contact(data["contact"])
    run = _run(data["run"], track, train, contact)
    coupling = _coupling(data["coupling"])
    output = _output(data["output"], train.n_cars, bridge.n_spans)
    engine = _engine(data["engine"], train)
    study = Study(train=train, bridge=bridge, track=track, run=run, coupling=coupling,
                  output=output, engine=engine, data=data, contact=contact)
    random = parse_random(data.get("random"), study)
    return study if random is None else replace(study, random=random)


def _train(tr: Mapping, car_types: Mapping) -> TrainConfig:
    """``[train]`` with ``[car_types]``: every car checked by ``VehicleParams``."""
    names = tr.get("cars")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise StudyError("train.cars", f"must be a non-empty list of car type names, got {names!r}")
    known_types = sorted(set(car_types) | set(PRESETS))
    for i, n in enumerate(names, start=1):
        if n not in known_types:
            raise StudyError("train.cars",
                             f"car {i} has type {n!r}, which is not one of {known_types}")
    speed = _number(tr, "speed_kmh", "train", low=0.0, high=MAX_SPEED_KMH)
    overrides = tr.get("overrides", {})
    for key, table in overrides.items():
        if not (key.isdigit() and 1 <= int(key) <= len(names)):
            raise StudyError(f"train.overrides.{key}",
                             f"must be a car number in [1, {len(names)}]")
        if not isinstance(table, Mapping):
            raise StudyError(f"train.overrides.{key}", "must be a table of vehicle parameters")
        for pkey in table:
            if pkey not in CAR_PARAMETERS:
                raise StudyError(f"train.overrides.{key}.{pkey}",
                                 f"is not a vehicle parameter (known: {', '.join(CAR_PARAMETERS)})")
    for n in car_types:
        _car_type(n, car_types)  # a defined but unused type is still checked
    resolved = {n: _car_type(n, car_types) for n in set(names)}
    cars = []
    for i, n in enumerate(names, start=1):
        params = dict(resolved[n])
        params.update(overrides.get(str(i), {}))
        prefix = f"train.overrides.{i}" if str(i) in overrides else f"car_types.{n}"
        cars.append(_check_car(params, prefix))
    return TrainConfig(car_types=tuple(names), cars=tuple(cars), speed_kmh=speed,
                        fmus=_car_fmus(tr.get("fmus", {}), len(names)))


def _bridge(br: Mapping) -> BridgeConfig:
    """``[bridge]``: the study's bounds, then ``BridgeParams``'s own checks."""
    n_modes = br.get("n_modes")
    # the study checks types and sanity bounds the kernel has no reason to state (a bridge of
    # 50 spans, an eccentricity of 20 m); the ranges of the physics are BridgeParams's below
    bridge = BridgeConfig(
        n_spans=_number(br, "n_spans", "bridge", high=50, integer=True),
        span_length=_number(br, "span_length", "bridge", high=1000.0),
        n_elements=_number(br, "n_elements", "bridge", high=1000, integer=True),
        m=_number(br, "m", "bridge"),
        EI_y=_number(br, "EI_y", "bridge"),
        EI_z=_number(br, "EI_z", "bridge"),
        GI_t=_number(br, "GI_t", "bridge"),
        I_0=_number(br, "I_0", "bridge"),
        rho=_number(br, "rho", "bridge"),
        E=_number(br, "E", "bridge"),
        damping_ratio=_number(br, "damping_ratio", "bridge"),
        e=_number(br, "e", "bridge", low=-20.0, high=20.0, low_open=False),
        h4=_number(br, "h4", "bridge", low=-20.0, high=20.0, low_open=False),
        n_modes=None if n_modes is None else _number(br, "n_modes", "bridge", high=10000,
                                                     integer=True),
    )
    kernel = {name: getattr(bridge, name) for name in BRIDGE_PARAMETERS
              if getattr(bridge, name) is not None}
    try:  # the kernel's own checks (e.g. n_elements >= 2): the model owns its ranges
        BridgeParams(**kernel)
    except ParameterError as exc:
        if exc.parameter not in BRIDGE_PARAMETERS:
            raise StudyError("bridge", str(exc)) from None
        raise StudyError(f"bridge.{exc.parameter}", exc.requirement) from None
    return bridge


def _track(tk: Mapping) -> TrackConfig:
    """``[track]``: the irregularity model's choices and band."""
    track = TrackConfig(
        irregularity=_choice(tk, "irregularity", "track", tuple(IRREGULARITY_CASES)),
        psd=_choice(tk, "psd", "track", PSD_NAMES),
        wavelength_min=_number(tk, "wavelength_min", "track", low=0.0, high=1000.0),
        wavelength_max=_number(tk, "wavelength_max", "track", low=0.0, high=10000.0),
        n_components=_number(tk, "n_components", "track", low=1, high=100000, low_open=False,
                             integer=True),
        partition=_choice(tk, "partition", "track", tuple(PARTITIONS)),
        placement=_choice(tk, "placement", "track", PLACEMENTS),
        modulation_c=_number(tk, "modulation_c", "track", low=0.0, high=10.0),
        transition_length=_number(tk, "transition_length", "track", low=0.0, high=10000.0,
                                  low_open=False),
        seed=_number(tk, "seed", "track", low=0, high=2**63 - 1, low_open=False, integer=True),
        representation=_choice(tk, "representation", "track", REPRESENTATIONS),
        wavenumbers=_number(tk, "wavenumbers", "track", low=1, high=100000, low_open=False,
                            integer=True),
        wavenumber_spacing=_choice(tk, "wavenumber_spacing", "track", SPACINGS),
        profile=_profile(tk),
    )
    if track.wavelength_max <= track.wavelength_min:
        raise StudyError("track.wavelength_max",
                         f"must exceed track.wavelength_min = {track.wavelength_min} m, "
                         f"got {track.wavelength_max}")
    return track


def _contact(ct: Mapping) -> ContactConfig:
    """``[contact]``: the contact model and its Hertz constant."""
    G = ct.get("G")
    convective = ct.get("convective")
    if not isinstance(convective, bool):
        raise StudyError("contact.convective", f"must be true or false, got {convective!r}")
    return ContactConfig(
        convective=convective,
        model=_choice(ct, "model", "contact", CONTACT_MODELS),
        wheel_radius=_number(ct, "wheel_radius", "contact", low=0.0, high=10.0),
        G=None if G is None else _number(ct, "G", "contact", low=0.0, high=1e-5),
    )


def _hertz_dt_max(train: TrainConfig, contact: ContactConfig) -> float:
    """The longest step with :data:`STEPS_PER_PERIOD` steps per period of the stiffest car's
    Hertz wheelset mode ``√(2 k_H / m_w) / 2π`` (about 160 Hz with the default data)."""
    from fmus.vehicle.hertz import hertz_wheelset_frequency

    f = max(hertz_wheelset_frequency(VehicleParams(**dict(car)), contact.hertz_constant)
            for car in train.cars)
    return 1.0 / (STEPS_PER_PERIOD * f)


def _profile(tk: Mapping) -> str:
    """``track.profile``: a measured-geometry file, read and checked here (line and column of a
    malformed one named), or ``""``."""
    from track.profile import ProfileError, read_profile

    path = tk.get("profile", "")
    if not isinstance(path, str):
        raise StudyError("track.profile", f"must be a file name (a string), got {path!r}")
    if path:
        try:
            read_profile(path)
        except ProfileError as exc:
            raise StudyError("track.profile", str(exc)) from None
        except OSError as exc:
            raise StudyError("track.profile", f"cannot be read: {exc}") from None
    return path


def _run(rn: Mapping, track: TrackConfig, train: TrainConfig,
         contact: ContactConfig = ContactConfig()) -> RunConfig:
    """``[run]``: the step is shrunk to what the irregularity model (and, under Hertz contact,
    the wheelset's contact mode) admits at the speed."""
    dt_req = _number(rn, "dt", "run", low=0.0, high=0.1)
    dt = dt_req
    limits = []
    if track.irregularity != "none":
        limits.append((track.wavelength_min / (STEPS_PER_PERIOD * train.speed_m_s),
                       f"the shortest wavelength {track.wavelength_min} m at "
                       f"{train.speed_kmh} km/h"))
    if contact.hertz:
        limits.append((_hertz_dt_max(train, contact), "the Hertz wheelset mode"))
    for dt_max, reason in limits:
        if dt > dt_max * (1 + 1e-12):
            factor = math.ceil(dt_req / dt_max - 1e-12)
            dt = dt_req / factor
            logger.info("time step reduced from %g s to %g s (= dt/%d): %s needs at least %d "
                        "steps per period", dt_req, dt, factor, reason, STEPS_PER_PERIOD)
    return RunConfig(
        dt=dt,
        dt_requested=dt_req,
        run_in=_number(rn, "run_in", "run", low=0.0, high=10000.0, low_open=False),
        tail=_number(rn, "tail", "run", low=0.0, high=100.0, low_open=False),
    )


def _coupling(cp: Mapping) -> CouplingConfig:
    """``[coupling]``: a name of the algorithm registry and its loop settings."""
    return CouplingConfig(
        name=_choice(cp, "name", "coupling", tuple(ALGORITHMS)),
        max_iterations=_number(cp, "max_iterations", "coupling", low=2, high=1000,
                               low_open=False, integer=True),
        tolerance=_number(cp, "tolerance", "coupling", low=0.0, high=1.0),
    )


def _output(out: Mapping, n_cars: int, n_spans: int) -> OutputConfig:
    """``[output]``: every pattern must match a channel of the catalogue."""
    chans = out.get("channels")
    if not isinstance(chans, list) or not chans or not all(isinstance(c, str) for c in chans):
        raise StudyError("output.channels", f"must be a non-empty list of name patterns, "
                                            f"got {chans!r}")
    precision = out.get("precision", 32)
    if isinstance(precision, bool) or precision not in (32, 64):
        raise StudyError("output.precision", f"must be 32 or 64 (bits of the stored samples), "
                                             f"got {precision!r}")
    output = OutputConfig(channels=tuple(chans), precision=int(precision))
    known = list(channel_catalogue(n_cars, n_spans))
    for pattern in chans:
        if not any(fnmatchcase(n, pattern) for n in known):
            raise StudyError("output.channels",
                             f"pattern {pattern!r} matches no channel (e.g. "
                             f"'bridge.span1.mid.z', 'car1.body.az', 'car1.wheelset1.Fz')")
    return output


def _engine(en: Mapping, train: TrainConfig) -> EngineConfig:
    """``[engine]``: a name of the engine registry and what it can run."""
    fmu_dir = en.get("fmu_dir", "")
    if not isinstance(fmu_dir, str):
        raise StudyError("engine.fmu_dir", f"must be a directory path (text), got {fmu_dir!r}")
    engine = EngineConfig(name=_choice(en, "name", "engine", tuple(ENGINES)), fmu_dir=fmu_dir,
                          vehicle_fmu=_choice(en, "vehicle_fmu", "engine", VEHICLE_FMU_CHOICES),
                          fmi=_fmi_version(en),
                          bridge_fmu=_choice(en, "bridge_fmu", "engine", BRIDGE_FMU_CHOICES))
    if engine.fmi == 3 and train.fmus:
        raise StudyError("train.fmus", "names user vehicle FMUs, which the master checks against "
                                       "the FMI 2.0 interface: use engine.fmi = 2")
    if train.fmus and not engine_class(engine.name).runs_fmus:
        raise StudyError("train.fmus", f"names vehicle FMUs for cars {sorted(train.fmus)}, which "
                                       f"only the cosim engine runs (engine.name is "
                                       f"{engine.name!r})")
    return engine


# --------------------------------------------------------------------------------------------
# TOML output (tomllib reads only)
# --------------------------------------------------------------------------------------------


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if value != value else
                                                         ("inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def dump_toml(data: Mapping[str, Any]) -> str:
    """Write a nested dict of scalars, lists and tables as TOML text (``tomllib`` round-trips it).

    Parameters
    ----------
    data : mapping
        Tables are nested mappings; values are bool, int, float, str or lists of them.

    Returns
    -------
    str
    """
    lines: list[str] = []

    def table(node: Mapping, path: list[str]) -> None:
        scalars = [(k, v) for k, v in node.items() if not isinstance(v, Mapping)]
        tables = [(k, v) for k, v in node.items() if isinstance(v, Mapping)]
        if path and (scalars or not tables):
            lines.append("[" + ".".join(_key(p) for p in path) + "]")
        for k, v in scalars:
            lines.append(f"{_key(k)} = {_toml_value(v)}")
        if path and (scalars or not tables):
            lines.append("")
        for k, v in tables:
            table(v, path + [k])

    table(data, [])
    return "\n".join(lines)


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() and not key.isdigit() \
        else '"' + key + '"'
