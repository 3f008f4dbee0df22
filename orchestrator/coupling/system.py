"""The system a coupling algorithm drives: :class:`CoupledSystem`, the contract.

A coupling algorithm (:mod:`orchestrator.coupling.algorithms`) advances a train of vehicle
subsystems and one bridge subsystem by macro steps, and touches them only through the members
declared here. :class:`orchestrator.engines.cosim.CosimSystem` (FMU instances behind
:mod:`orchestrator.fmi.slaves`) is the implementation; the engine-contract tests check that it
declares every member with these signatures.

Data (arrays the system owns and updates in place; the algorithms read them, never replace
them):

``n_wheelsets`` : int
    Contacts of the train (four per car), the second axis of every interface array.
``deck_motion`` : ndarray, shape (9, n_wheelsets)
    The deck at the contacts as the bridge last reported it (rows: z, y, θ, ż, ẏ, θ̇, z̈, ÿ,
    θ̈; :data:`orchestrator.coupling.variables.MOTION_SUFFIXES` order), updated by the reads
    below.
``board`` : SignalBoard
    Every output block the observers record from (:mod:`orchestrator.coupling.observers`).

Time: a step from ``t`` of length ``h`` ends at ``t + h``; ``rollback_possible`` tells the
subsystems that the step may be undone (:meth:`save_states` was called before it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from .interface import WheelRailInterface
    from .observers import SignalBoard

__all__ = ["CoupledSystem"]


@runtime_checkable
class CoupledSystem(Protocol):
    """What a coupling algorithm may ask of the system it advances (module docstring)."""

    n_wheelsets: int
    deck_motion: np.ndarray
    board: "SignalBoard"

    def exchange_initial_values(self, interface: "WheelRailInterface",
                                positions_from_vehicles: bool = False,
                                sweeps: int = 3) -> None:
        """Consistent inputs and outputs at ``t_0`` (positions, deck motion, loads)."""

    def vehicle_positions(self) -> np.ndarray:
        """Wheelset positions the vehicles report, shape (n_wheelsets,), a copy."""

    def vehicle_loads(self, out: np.ndarray) -> None:
        """The vehicles' suspension loads ``Fy_s, Mx_s, Fz_s`` into ``out``, (3, n_wheelsets)."""

    def update_wheel_loads(self, irregularity_motion: np.ndarray | None) -> None:
        """Total wheel forces on the rail at the step end, wheelset inertia included."""

    def set_contact_positions(self, x: np.ndarray, send: bool = True) -> None:
        """Contact positions of the bridge, shape (n_wheelsets,) (``send``: to the bridge)."""

    def set_bridge_loads(self, loads: np.ndarray, send: bool = True) -> None:
        """Loads on the bridge at the contacts, shape (3, n_wheelsets)."""

    def send_vehicle_loads(self, irregularity_loads: np.ndarray | None) -> None:
        """The vehicles' ``F*_s`` plus ``irregularity_loads`` (3, n_wheelsets) to the bridge."""

    def send_bridge_inputs(self) -> None:
        """Send every bridge input set without ``send``."""

    def read_deck_motion(self) -> None:
        """Update :attr:`deck_motion` from the bridge."""

    def read_bridge_outputs(self) -> None:
        """Update every bridge output (deck motion and monitors)."""

    def read_bridge_step_end(self) -> None:
        """Update the contact accelerations and the monitors only (after a bridge step)."""

    def set_vehicle_inputs(self, motion: np.ndarray, send: bool = True) -> None:
        """Wheelset motion of every vehicle, shape (9, n_wheelsets)."""

    def read_vehicle_outputs(self) -> None:
        """Update every vehicle output."""

    def step_vehicles(self, t: float, h: float, rollback_possible: bool = False) -> None:
        """Send the vehicle inputs, step every vehicle, read its outputs."""

    def step_bridge(self, t: float, h: float, rollback_possible: bool = False) -> None:
        """Step the bridge."""

    def save_states(self) -> list:
        """Every subsystem's state, for :meth:`restore_states`."""

    def restore_states(self, states: list, time: float) -> None:
        """Return every subsystem to ``states`` taken at ``time``."""

    def free_states(self) -> None:
        """Release the saved states."""

    def check_finite(self, time: float) -> None:
        """Raise naming the subsystem and variable of the first NaN or infinite output."""
