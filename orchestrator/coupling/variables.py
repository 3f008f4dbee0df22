"""The vocabulary the engines share: FMI variable names and channel addresses, built once from
the kernels' constants.

A response channel has a public name (``car1.body.az``), an FMI variable it is read from in the
co-simulation (``body.az`` of instance ``car1``) and rows in the monolithic engine's state; all
three are derived from one :class:`ChannelAddress` (subsystem, index, quantity, derivative), so
no engine parses a name. The co-simulation (:mod:`orchestrator.engines.cosim`), the check of
users' vehicle FMUs (:mod:`orchestrator.fmi.vehicle_fmus`) and the SSP export
(:mod:`orchestrator.fmi.ssp`) build their variable lists from the tuples here.
"""

from __future__ import annotations

from dataclasses import dataclass

from fmus.bridge.kernel import CONTACT_MOTION_NAMES, MONITOR_NAMES, OFF_BRIDGE_X
from fmus.vehicle.matrices import DOF_NAMES, N_WHEELSETS

__all__ = ["MOTION_SUFFIXES", "MONITOR_NAMES", "BODY_NAMES", "BODY_OUTPUTS", "WHEEL_FORCES",
           "VEHICLE_OUTPUTS", "OFF_BRIDGE_X", "ChannelAddress", "N_WHEELSETS"]

#: Rows of a motion block handed to a wheelset / read from a bridge contact: displacements,
#: rates, accelerations of (y, θ, z) (the bridge kernel's contact-motion order).
MOTION_SUFFIXES: tuple[str, ...] = CONTACT_MOTION_NAMES
#: The rigid bodies of a car as the vehicle FMU names them, and their free DOFs (kernel order).
BODY_NAMES: tuple[str, ...] = tuple(dict.fromkeys(name.split(".")[0] for name in DOF_NAMES))
_BODY_DOFS: tuple[str, ...] = tuple(dict.fromkeys(name.split(".")[1] for name in DOF_NAMES))
#: Outputs of each rigid body of a car: motions, then accelerations.
BODY_OUTPUTS: tuple[str, ...] = _BODY_DOFS + tuple(f"a{dof}" for dof in _BODY_DOFS)
#: Total wheel forces on the rail a vehicle reports per wheelset (kernel order).
WHEEL_FORCES: tuple[str, ...] = ("Fy", "Mx", "Fz")
#: Vehicle outputs read every step, in buffer order (the first 12 are the loads for the bridge).
VEHICLE_OUTPUTS: list[str] = (
    [f"wheelset[{k}].{f}_s" for f in WHEEL_FORCES for k in range(1, N_WHEELSETS + 1)]
    + [f"wheelset[{k}].x" for k in range(1, N_WHEELSETS + 1)]
    + [f"wheelset[{k}].{f}" for f in ("Fz", "Fy", "Mx") for k in range(1, N_WHEELSETS + 1)]
    + [f"{b}.{m}" for b in BODY_NAMES for m in BODY_OUTPUTS]
)


@dataclass(frozen=True)
class ChannelAddress:
    """Where a response channel lives, independent of how an engine stores it.

    Parameters
    ----------
    subsystem : {"bridge", "body", "bogie", "wheelset"}
        The bridge's mid-span monitor, a car body, a bogie, or a wheelset's forces on the rail.
    car : int
        Car number from the front (1-based); 0 for the bridge.
    index : int
        Span ``s`` (bridge), bogie ``j`` or wheelset ``k`` (1-based); 1 for the body.
    quantity : str
        A DOF (``"y"``, ``"roll"``, ``"yaw"``, ``"z"``, ``"pitch"``) or a wheel force
        (``"Fz"``, ``"Fy"``, ``"Mx"``).
    derivative : {0, 2}
        0: the quantity itself; 2: its second time derivative.
    """

    subsystem: str
    car: int
    index: int
    quantity: str
    derivative: int = 0

    @property
    def suffix(self) -> str:
        """The last part of the names: ``"az"`` for ``z`` with derivative 2."""
        return ("a" if self.derivative == 2 else "") + self.quantity

    @property
    def body(self) -> str:
        """The rigid body as the vehicle FMU and kernel name it (``"bogie[1]"``); bodies only."""
        return "body" if self.subsystem == "body" else f"bogie[{self.index}]"

    @property
    def name(self) -> str:
        """The public channel name, e.g. ``"bridge.span1.mid.az"``, ``"car2.bogie1.y"``."""
        if self.subsystem == "bridge":
            return f"bridge.span{self.index}.mid.{self.suffix}"
        part = "body" if self.subsystem == "body" else f"{self.subsystem}{self.index}"
        return f"car{self.car}.{part}.{self.suffix}"

    @property
    def instance(self) -> str:
        """The FMU instance that outputs it: ``"bridge"`` or ``"car{i}"``."""
        return "bridge" if self.subsystem == "bridge" else f"car{self.car}"

    @property
    def variable(self) -> str:
        """The FMI output of :attr:`instance` it is read from, e.g. ``"span[1].mid.az"``."""
        if self.subsystem == "bridge":
            return f"span[{self.index}].mid.{self.suffix}"
        if self.subsystem == "wheelset":
            return f"wheelset[{self.index}].{self.quantity}"
        return f"{self.body}.{self.suffix}"

    @property
    def dof(self) -> str:
        """The kernel DOF name (``"bogie[1].y"``, an entry of ``DOF_NAMES``); bodies only."""
        return f"{self.body}.{self.quantity}"
