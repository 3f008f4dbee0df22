"""Parameters of one rail car: :class:`VehicleParams`, their validation, and the presets of Table 2.

The car (Yu, Mao, Guo & Guo 2016, Section 2.1.2, Table 2) is a car body and two bogies on four
wheelsets (``docs/model.md``). :class:`VehicleParams` holds its masses, inertias, suspension
constants and geometry in SI units, under the FMI parameter names of ``Vehicle.fmu``, and checks
them when built; :data:`TRACTOR` and :data:`TRAILER` are the paper's two cars (:data:`PRESETS` by
name). :meth:`VehicleParams.wheelset_offsets` is where the wheelsets sit under the car, the one
definition a train layout is built from.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

_UNITS = {
    "m_c": "kg", "J_cx": "kg m^2", "J_cy": "kg m^2", "J_cz": "kg m^2",
    "m_t": "kg", "J_tx": "kg m^2", "J_ty": "kg m^2", "J_tz": "kg m^2",
    "m_w": "kg", "J_wx": "kg m^2",
    "k1z": "N/m", "k1y": "N/m", "c1z": "N s/m", "c1y": "N s/m",
    "k2z": "N/m", "k2y": "N/m", "c2z": "N s/m", "c2y": "N s/m",
    "s": "m", "d": "m", "d1": "m", "d2": "m", "b": "m",
    "h1": "m", "h2": "m", "h3": "m", "L_c": "m", "g": "m/s^2",
}
_POSITIVE = (
    "m_c", "J_cx", "J_cy", "J_cz", "m_t", "J_tx", "J_ty", "J_tz", "m_w", "J_wx",
    "k1z", "k1y", "k2z", "k2y", "s", "d", "d1", "d2", "b", "L_c",
)
_NON_NEGATIVE = ("c1z", "c1y", "c2z", "c2y", "g")


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of one car, SI units; names are the FMI parameter names of ``Vehicle.fmu``.

    Stiffness and damping are per side: one spring (damper) on each side of a wheelset (primary)
    or of a bogie (secondary).

    Parameters
    ----------
    m_c, J_cx, J_cy, J_cz : float
        Car body mass [kg] and roll, pitch, yaw mass moments [kg m²].
    m_t, J_tx, J_ty, J_tz : float
        Bogie mass [kg] and roll, pitch, yaw mass moments [kg m²].
    m_w, J_wx : float
        Wheelset mass [kg] and roll mass moment [kg m²].
    k1z, k1y, c1z, c1y : float
        Primary vertical/lateral stiffness [N/m] and damping [N s/m], per side.
    k2z, k2y, c2z, c2y : float
        Secondary vertical/lateral stiffness [N/m] and damping [N s/m], per side.
    s : float
        Half-distance of the bogie pivots [m].
    d : float
        Half wheelbase of a bogie [m].
    d1, d2 : float
        Lateral half-span of the primary and secondary suspension [m].
    b : float
        Half-span of the wheel–rail contact points [m] (carried for the FMI interface; the
        kernel does not use it).
    h1 : float
        Height of the body's centre of gravity above the secondary suspension [m].
    h2 : float
        Height of the secondary suspension above the bogie centre [m].
    h3 : float
        Height of the bogie centre above the wheelset centre [m] (may be negative).
    L_c : float
        Length of the car [m]; the front end is ``L_c/2`` ahead of the body centre.
    g : float
        Gravitational acceleration [m/s²].
    """

    m_c: float
    J_cx: float
    J_cy: float
    J_cz: float
    m_t: float
    J_tx: float
    J_ty: float
    J_tz: float
    m_w: float
    J_wx: float
    k1z: float
    k1y: float
    c1z: float
    c1y: float
    k2z: float
    k2y: float
    c2z: float
    c2y: float
    s: float
    d: float
    d1: float
    d2: float
    b: float
    h1: float
    h2: float
    h3: float
    L_c: float
    g: float

    def __post_init__(self):
        self.validate()

    def validate(self):
        """Reject non-finite values, non-positive masses/inertias/stiffnesses/lengths and negative dampings.

        Raises
        ------
        ParameterError
            A ``ValueError`` with the parameter as :attr:`~fmus.errors.ParameterError.parameter`
            and a message naming it, e.g. ``"k1z must be positive, got -3.0 N/m"``.
        """
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            unit = _UNITS[f.name]
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ParameterError(f.name, f"must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ParameterError(f.name, f"must be finite, got {value} {unit}")
            if f.name in _POSITIVE and not value > 0:
                raise ParameterError(f.name, f"must be positive, got {value} {unit}")
            if f.name in _NON_NEGATIVE and value < 0:
                raise ParameterError(f.name, f"must be non-negative, got {value} {unit}")
        if not self.d < self.s:
            raise ParameterError(
                "d", f"must be smaller than s (wheelsets of the two bogies may not overlap), "
                     f"got d = {self.d} m, s = {self.s} m"
            )
        if not self.s + self.d <= 0.5 * self.L_c:
            raise ParameterError(
                "L_c", f"must be at least 2 (s + d) = {2 * (self.s + self.d)} m so that every "
                       f"wheelset is under the car, got {self.L_c} m"
            )

    def replace(self, **changes) -> "VehicleParams":
        """A copy with some parameters changed (validated)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` in field order."""
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def wheelset_offsets(self, car_front: float = 0.0) -> np.ndarray:
        """Distance of each wheelset behind the front of the train [m], shape (4,).

        Wheelsets are numbered 1..4 from the front. The car's front end is ``L_c/2`` ahead of its
        body centre, and wheelset ``k`` sits ``x_k = s + d, s − d, −s + d, −s − d`` ahead of the
        centre, so the offsets are ``(car_front + L_c/2) − x_k``: with ``car_front = 0`` (the
        default) the distances behind the car's own front end. The one definition of where the
        wheelsets are: the FMU's wheelset positions and a train layout both come from it (a
        wheelset is at its train front's position minus its offset).

        Parameters
        ----------
        car_front : float
            Distance of this car's front end behind the front of the train [m].
        """
        x = np.array([self.s + self.d, self.s - self.d, -self.s + self.d, -self.s - self.d])
        return (car_front + 0.5 * self.L_c) - x

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameter names in field order (= the FMI parameter names)."""
        return tuple(f.name for f in dataclasses.fields(cls))


# ICE-3, paper Table 2 ("Major parameters of the vehicle"). Stiffnesses are printed in kN/m but are
# N/m (docs/model.md: 1.04e9 N/m would put bogie bounce near 180 Hz); dampings are kN s/m as printed.
TRACTOR = VehicleParams(
    m_c=48_000.0,      # Table 2, M_c, mass of body [kg]
    J_cx=115_000.0,    # Table 2, roll mass moment of body [kg m²]
    J_cy=2.7e6,        # Table 2, pitch mass moment of body [kg m²]
    J_cz=2.7e6,        # Table 2, yaw mass moment of body [kg m²]
    m_t=3200.0,        # Table 2, M_t, mass of bogie [kg]
    J_tx=3200.0,       # Table 2, roll mass moment of bogie [kg m²]
    J_ty=7200.0,       # Table 2, pitch mass moment of bogie [kg m²]
    J_tz=6800.0,       # Table 2, yaw mass moment of bogie [kg m²]
    m_w=2400.0,        # Table 2, m_w, mass of wheel-pair [kg]
    J_wx=1200.0,       # Table 2, roll mass moment of wheel-pair [kg m²]
    k1z=1.04e6,        # Table 2, 1 040 000 "kN/m" read as N/m, per side
    k1y=3.0e6,         # Table 2, 3 000 000 "kN/m" read as N/m, per side
    c1z=5.0e4,         # Table 2, 50 kN s/m, per side
    c1y=3.0e4,         # Table 2, 30 kN s/m, per side
    k2z=4.0e5,         # Table 2, 400 000 "kN/m" read as N/m, per side
    k2y=4.8e5,         # Table 2, 480 000 "kN/m" read as N/m, per side
    c2z=6.0e4,         # Table 2, 60 kN s/m, per side
    c2y=3.0e4,         # Table 2, 30 kN s/m, per side
    s=17.375 / 2.0,    # Table 2, half-distance of two bogies [m]
    d=1.25,            # Table 2, half-distance of two wheel-pairs [m]
    d1=1.0,            # Table 2, half-span of the 1st suspension [m]
    d2=0.95,           # Table 2, half-span of the 2nd suspension [m]
    b=1.496 / 2.0,     # Table 2, half-span of the wheel-pair [m]
    h1=0.8,            # Table 2, height of body above 2nd suspension [m]
    h2=0.30,           # Table 2, height of 2nd suspension above bogie [m]
    h3=-0.05,          # Table 2, height of bogie above wheel-pair [m]
    L_c=24.775,        # Table 2, full length of vehicle [m]
    g=9.81,            # standard gravity (not in the paper) [m/s²]
)

TRAILER = VehicleParams(
    m_c=44_000.0,      # Table 2, mass of body [kg]
    J_cx=100_000.0,    # Table 2, roll mass moment of body [kg m²]
    J_cy=2.7e6,        # Table 2, pitch mass moment of body [kg m²]
    J_cz=2.7e6,        # Table 2, yaw mass moment of body [kg m²]
    m_t=2400.0,        # Table 2, mass of bogie [kg]
    J_tx=2400.0,       # Table 2, roll mass moment of bogie [kg m²]
    J_ty=7200.0,       # Table 2, pitch mass moment of bogie [kg m²]
    J_tz=6800.0,       # Table 2, yaw mass moment of bogie [kg m²]
    m_w=2400.0,        # Table 2, mass of wheel-pair [kg]
    J_wx=1200.0,       # Table 2, roll mass moment of wheel-pair [kg m²]
    k1z=7.0e5,         # Table 2, 700 000 "kN/m" read as N/m, per side
    k1y=5.0e6,         # Table 2, 5 000 000 "kN/m" read as N/m, per side
    c1z=5.0e4,         # Table 2, 50 kN s/m, per side
    c1y=3.0e4,         # Table 2, 30 kN s/m, per side
    k2z=3.0e5,         # Table 2, 300 000 "kN/m" read as N/m, per side
    k2y=5.6e5,         # Table 2, 560 000 "kN/m" read as N/m, per side
    c2z=6.0e4,         # Table 2, 60 kN s/m, per side
    c2y=2.5e4,         # Table 2, 25 kN s/m, per side
    s=17.375 / 2.0,    # Table 2 [m]
    d=1.25,            # Table 2 [m]
    d1=1.0,            # Table 2 [m]
    d2=0.95,           # Table 2 [m]
    b=1.496 / 2.0,     # Table 2 [m]
    h1=0.8,            # Table 2 [m]
    h2=0.20,           # Table 2, height of 2nd suspension above bogie [m]
    h3=0.10,           # Table 2, height of bogie above wheel-pair [m]
    L_c=24.775,        # Table 2 [m]
    g=9.81,            # standard gravity [m/s²]
)

PRESETS = {"tractor": TRACTOR, "trailer": TRAILER}
