"""Which vehicle FMU each car runs, and the check that an FMU carries the vehicle interface.

A car runs one of:

* ``"native"``: ``VehicleNative.fmu``, the C vehicle (built by ``trainbridge build --native``, or
  into the build cache when CMake and a C compiler are found);
* ``"python"``: ``Vehicle.fmu``, the pythonfmu vehicle;
* a user's FMU named per car in the study, ``[train.fmus] 3 = "path/MyCar.fmu"``.

``[engine] vehicle_fmu`` chooses between the first two for every car without its own FMU;
``"auto"`` (the default) is native where ``VehicleNative.fmu`` was built beside ``Vehicle.fmu``,
python otherwise.

Before a run, every FMU other than the two built here is checked against the interface the
master uses (:data:`REQUIRED_INPUTS`, :data:`REQUIRED_OUTPUTS`, the parameters it sets): each
variable must exist, be Real, have the right causality and, where the FMU declares a unit, the
reference's unit. A mismatch is a :class:`~orchestrator.config.study.StudyError` on ``train.fmus.<n>``
listing every problem (exit code 2). ``docs/interfaces.md`` states the same contract for users.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from fmus.vehicle.params import VehicleParams

from ..coupling.variables import MOTION_SUFFIXES, VEHICLE_OUTPUTS
from ..errors import StudyError

if TYPE_CHECKING:
    from ..config.study import Study

logger = logging.getLogger(__name__)

__all__ = ["VehiclePlan", "vehicle_plan", "bridge_choice", "interface_problems",
           "REQUIRED_INPUTS", "REQUIRED_OUTPUTS", "REQUIRED_PARAMETERS", "NATIVE_FILE",
           "NATIVE_BRIDGE_FILE"]

#: File name of the native vehicle beside ``Vehicle.fmu`` (``fmus.native.NATIVE_VEHICLE_FMU``).
NATIVE_FILE = "VehicleNative.fmu"
#: File name of the native bridge beside ``Bridge.fmu`` (``fmus.native_bridge.NATIVE_BRIDGE_FMU``).
NATIVE_BRIDGE_FILE = "BridgeNative.fmu"
#: Inputs the master sets every step: the wheelset motion imposed by the rail.
REQUIRED_INPUTS: tuple[str, ...] = tuple(
    f"wheelset[{k}].{m}" for m in MOTION_SUFFIXES for k in range(1, 5))
#: Outputs the master reads: loads, positions, wheelset mass and inertia, body and bogie motion.
REQUIRED_OUTPUTS: tuple[str, ...] = tuple(VEHICLE_OUTPUTS) + tuple(
    f"wheelset[{k}].{f}" for f in ("m", "J") for k in range(1, 5))
#: Parameters the master sets on every car (the car's parameter set, speed and position).
REQUIRED_PARAMETERS: tuple[str, ...] = tuple(VehicleParams.names()) + ("speed", "x0")


@dataclass(frozen=True)
class VehiclePlan:
    """The vehicle FMU of every car.

    Attributes
    ----------
    paths : tuple of Path, shape (n_cars,)
        FMU of each car, from the front.
    kinds : tuple of str, shape (n_cars,)
        ``"native"``, ``"python"`` or ``"user"`` for each car.
    """

    paths: tuple[Path, ...]
    kinds: tuple[str, ...]

    @property
    def label(self) -> str:
        """What ran, for result files: ``"native"``, ``"python"``, or one entry per car."""
        if len(set(self.kinds)) == 1 and self.kinds[0] != "user":
            return self.kinds[0]
        return ", ".join(f"car{i}: {k if k != 'user' else p}"
                         for i, (k, p) in enumerate(zip(self.kinds, self.paths), start=1))


def _variables(path: Path):
    from fmpy import read_model_description

    md = read_model_description(str(path), validate=False)
    return md, {v.name: v for v in md.modelVariables}


def interface_problems(candidate: str | Path, reference: str | Path,
                       parameters: tuple[str, ...] = ()) -> list[str]:
    """What ``candidate`` lacks of the vehicle interface of ``reference`` (empty: it fits).

    Parameters
    ----------
    candidate : str or Path
        A vehicle FMU (FMI 2.0 co-simulation).
    reference : str or Path
        The project's ``Vehicle.fmu`` (source of the expected units).
    parameters : tuple of str
        Parameters the study sets besides :data:`REQUIRED_PARAMETERS` (``delta0`` under Hertz
        contact).

    Returns
    -------
    list of str
        One line per problem, e.g. ``"wheelset[3].Fz_s: missing output"``.
    """
    try:
        md, have = _variables(Path(candidate))
    except Exception as exc:  # not a readable FMU: say so rather than fail later
        return [f"not a readable FMU ({exc})"]
    _, ref = _variables(Path(reference))
    problems = []
    if md.fmiVersion != "2.0":
        problems.append(f"FMI version {md.fmiVersion}: the master drives FMI 2.0 FMUs")
    if md.coSimulation is None:
        problems.append("no CoSimulation interface")
    expected = ([(n, "input") for n in REQUIRED_INPUTS]
                + [(n, "output") for n in REQUIRED_OUTPUTS]
                + [(n, "parameter") for n in REQUIRED_PARAMETERS + tuple(parameters)])
    for name, causality in expected:
        var = have.get(name)
        if var is None:
            problems.append(f"{name}: missing {causality}")
            continue
        if var.type != "Real":
            problems.append(f"{name}: type {var.type}, expected Real")
        if var.causality != causality:
            problems.append(f"{name}: causality {var.causality}, expected {causality}")
        ref_unit = getattr(ref.get(name), "unit", None) or getattr(
            getattr(ref.get(name), "declaredType", None), "unit", None)
        unit = var.unit or getattr(var.declaredType, "unit", None)
        if unit and ref_unit and unit != ref_unit:
            problems.append(f"{name}: unit {unit}, expected {ref_unit}")
    return problems


def vehicle_plan(study: Study, python_vehicle: str | Path) -> VehiclePlan:
    """The FMU of every car of ``study``, user FMUs checked against the interface.

    Parameters
    ----------
    study : Study
        Its ``engine.vehicle_fmu`` and ``train.fmus``.
    python_vehicle : str or Path
        The pythonfmu ``Vehicle.fmu``; the native one is looked for beside it.

    Returns
    -------
    VehiclePlan

    Raises
    ------
    StudyError
        ``engine.vehicle_fmu = "native"`` but no native FMU was built there, or a user FMU is
        missing or does not carry the interface (``train.fmus.<n>``, listing every problem).
    """
    python_vehicle = Path(python_vehicle)
    native = python_vehicle.parent / NATIVE_FILE
    choice = study.engine.vehicle_fmu
    # beside an FMI 3.0 Vehicle.fmu the native vehicle is the FMI 3.0 one (the same C model)
    have_native = native.is_file()
    if choice == "native" and not have_native:
        raise StudyError("engine.vehicle_fmu",
                         f"is 'native' but {native} does not exist (build it with trainbridge "
                         f"build `native` `out` {python_vehicle.parent}, which needs CMake and "
                         "a C compiler), or choose 'python'")
    default_kind = "native" if choice == "native" or (choice == "auto" and have_native) \
        else "python"
    default_path = native if default_kind == "native" else python_vehicle
    paths, kinds = [], []
    for i in range(1, study.train.n_cars + 1):
        user = study.train.fmus.get(i)
        if user is None:
            paths.append(default_path)
            kinds.append(default_kind)
            continue
        setting = f"train.fmus.{i}"
        path = Path(user).expanduser()
        if not path.is_file():
            raise StudyError(setting, f"names {user!r}, which is not a file")
        problems = interface_problems(path, python_vehicle,
                                      tuple(study.contact.fmu_parameters(
                                          study.train.cars[i - 1])))
        if problems:
            shown = "; ".join(problems[:25])
            more = f"; and {len(problems) - 25} more" if len(problems) > 25 else ""
            raise StudyError(setting, f"{path.name} does not carry the vehicle interface "
                                      f"({len(problems)} problems): {shown}{more}")
        paths.append(path.resolve())
        kinds.append("user")
    plan = VehiclePlan(tuple(paths), tuple(kinds))
    logger.info("vehicle FMUs: %s", plan.label)
    return plan


def bridge_choice(study: Study, python_bridge: str | Path) -> tuple[Path, str]:
    """The bridge FMU ``study`` runs, by ``engine.bridge_fmu``, and its kind.

    Parameters
    ----------
    study : Study
        Its ``engine.bridge_fmu`` and ``engine.fmi``.
    python_bridge : str or Path
        The pythonfmu ``Bridge.fmu``; the native one is looked for beside it.

    Returns
    -------
    (Path, str)
        The FMU and ``"native"`` or ``"python"`` (recorded in a result's ``bridge_fmu``).

    Raises
    ------
    StudyError
        ``engine.bridge_fmu = "native"`` but no native bridge was built beside ``python_bridge``.
    """
    python_bridge = Path(python_bridge)
    native = python_bridge.parent / NATIVE_BRIDGE_FILE
    choice = study.engine.bridge_fmu
    have_native = native.is_file()
    if choice == "native" and not have_native:
        raise StudyError("engine.bridge_fmu",
                         f"is 'native' but {native} does not exist (build it with trainbridge "
                         f"build `native` `out` {python_bridge.parent}, which needs CMake, a C "
                         "and C++ compiler and the Eigen headers), or choose 'python'")
    if choice == "native" or (choice == "auto" and have_native):
        logger.info("bridge FMU: native (%s)", native)
        return native, "native"
    if choice == "auto":
        logger.info("bridge FMU: python (%s; no %s beside it)", python_bridge,
                    NATIVE_BRIDGE_FILE)
    return python_bridge, "python"
