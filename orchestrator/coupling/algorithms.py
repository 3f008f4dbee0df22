"""Coupling algorithms of the co-simulation master (a name → class registry).

Each algorithm advances a :class:`~orchestrator.coupling.system.CoupledSystem` (the contract;
:class:`orchestrator.engines.cosim.CosimSystem` implements it with eight vehicles and one
bridge behind :mod:`orchestrator.fmi.slaves`) by one macro step ``t_n → t_{n+1} = (n+1) h`` and
notifies its observers. The public :meth:`CouplingAlgorithm.step` owns the step counter, the
status checks and the notifications; subclasses write ``_step_impl`` (template method).

``gauss-seidel`` (default)
    Vehicle first, the deck motion predicted to the step end (docs/coupling.md): set the bridge's
    contact positions for ``t_{n+1}``, read the deck motion there (feedthrough), predict
    ``z + h ż + h²/2 z̈``, ``ż + h z̈``, ``z̈``, add the irregularity at ``t_{n+1}``, step the
    vehicles, hand their ``F*_s`` plus the irregularity part of the wheelset inertia to the
    bridge (which carries the wheelset masses), step the bridge.
``jacobi``
    Zero-order hold, ordered as libcosim's ``fixed_step_algorithm``: every slave gets the inputs
    transferred at the end of the previous step, all step, then all outputs are transferred.
``iterative``
    The Gauss–Seidel step repeated as a fixed point with rollback of every slave
    (``save_state``/``restore_state``) until the interface loads change by less than
    ``tolerance`` (relative to their largest magnitude); :class:`ConvergenceError` otherwise.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from .observers import Observer
from .system import CoupledSystem

logger = logging.getLogger(__name__)

__all__ = ["ALGORITHMS", "CouplingAlgorithm", "GaussSeidel", "Jacobi", "Iterative",
           "ConvergenceError", "make_algorithm"]


class ConvergenceError(RuntimeError):
    """The iterative coupling did not converge within its iteration limit."""

    def __init__(self, step: int, time: float, residual: float, tolerance: float, iterations: int):
        super().__init__(
            f"iterative coupling did not converge in step {step} (t = {time:.6g} s -> "
            f"{time:.6g} s + h): relative load change {residual:.3g} > tolerance {tolerance:g} "
            f"after {iterations} iterations; raise coupling.max_iterations, loosen "
            f"coupling.tolerance or reduce run.dt")
        self.step = step
        self.time = time
        self.residual = residual


class CouplingAlgorithm(ABC):
    """Base class (template method): :meth:`step` owns counters and checks.

    Parameters
    ----------
    system : CoupledSystem
        Initialised system (slaves initialised, buffers allocated); the algorithm uses only
        the members :class:`~orchestrator.coupling.system.CoupledSystem` declares.
    interface : orchestrator.coupling.interface.WheelRailInterface
    observers : sequence of Observer
    max_iterations : int
        Iteration limit (``iterative`` only).
    tolerance : float
        Relative load-change tolerance (``iterative`` only).
    """

    name = ""

    def __init__(self, system: CoupledSystem, interface, observers: Sequence[Observer] = (), *,
                 max_iterations: int = 10, tolerance: float = 1e-8):
        if int(max_iterations) != max_iterations or max_iterations < 1:
            raise ValueError(f"max_iterations must be a positive integer, got {max_iterations}")
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"tolerance must be positive, got {tolerance}")
        self.system = system
        self.interface = interface
        self.grid = interface.grid
        self.observers = tuple(observers)
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self.n = 0
        self.iterations = np.zeros(0, dtype=np.int32)
        self._started = False
        nw = system.n_wheelsets
        self._pred = np.zeros((9, nw))
        # z + h ż + h²/2 z̈, ż + h z̈, z̈ for each field (y, θ, z) as one (9, 9) map
        h, eye = self.grid.h, np.eye(3)
        self._predictor = np.block([[eye, h * eye, 0.5 * h * h * eye],
                                    [0 * eye, eye, h * eye],
                                    [0 * eye, 0 * eye, eye]])
        self._loads = np.zeros((3, nw))

    # -- public ---------------------------------------------------------------------------------

    def start(self) -> None:
        """Make the initial values consistent and hand ``t_0`` to the observers."""
        self.iterations = np.zeros(self.grid.n_steps, dtype=np.int32)
        self._start_impl()
        self._update_wheel_loads(0)
        self.system.check_finite(0.0)
        board = self.system.board
        for obs in self.observers:
            obs.on_start(board, self.grid.n_instants)
        self._started = True

    def step(self) -> None:
        """Advance one macro step ``t_n → t_{n+1}`` and notify the observers."""
        if not self._started:
            raise RuntimeError("call start() before step()")
        n = self.n
        if n >= self.grid.n_steps:
            raise RuntimeError(f"the run has only {self.grid.n_steps} steps")
        self.iterations[n] = self._step_impl(n)
        self._update_wheel_loads(n + 1)
        self.system.check_finite(self.grid.t(n + 1))
        self.n = n + 1
        for obs in self.observers:
            obs.on_step(n + 1)

    def run(self, progress=None) -> None:
        """Start and take every step of the grid.

        Parameters
        ----------
        progress : callable, optional
            Called as ``progress(n_done)`` every 100 steps and at the end.
        """
        self.start()
        n_steps = self.grid.n_steps
        for n in range(n_steps):
            self.step()
            if progress is not None and (n + 1) % 100 == 0:
                progress(n + 1)
        if progress is not None:
            progress(n_steps)
        for obs in self.observers:
            obs.on_finish()

    # -- to implement ---------------------------------------------------------------------------

    def _start_impl(self) -> None:
        self.system.exchange_initial_values(self.interface)

    @abstractmethod
    def _step_impl(self, n: int) -> int:
        """Take step ``n``; return the number of subsystem iterations (1 when explicit)."""

    # -- shared pieces --------------------------------------------------------------------------

    def _update_wheel_loads(self, n: int) -> None:
        motion = self.interface.motion
        self.system.update_wheel_loads(None if motion is None else motion[n])

    def _predicted_vehicle_inputs(self, n1: int) -> None:
        """Vehicle inputs at ``t_{n1}`` from the deck motion read at the step end's positions."""
        s = self.system
        p = self._pred
        np.dot(self._predictor, s.deck_motion, out=p)  # deck_motion: (9, nw) contact outputs
        if self.interface.motion is not None:
            p += self.interface.motion[n1]
        s.set_vehicle_inputs(p, send=False)  # step_vehicles sends them

    def _bridge_loads(self, n1: int) -> np.ndarray:
        """Loads for the bridge at ``t_{n1}``: vehicle ``F*_s`` + irregularity inertia, (3, nw)."""
        loads = self._loads
        self.system.vehicle_loads(out=loads)
        if self.interface.loads is not None:
            loads += self.interface.loads[n1]
        return loads


class GaussSeidel(CouplingAlgorithm):
    """Vehicle first, deck motion predicted to the step end (the default)."""

    name = "gauss-seidel"

    def _step_impl(self, n: int) -> int:
        s = self.system
        t, h = self.grid.t(n), self.grid.h
        s.set_contact_positions(self.interface.positions[n + 1])
        s.read_deck_motion()
        self._predicted_vehicle_inputs(n + 1)
        s.step_vehicles(t, h)
        loads = self.interface.loads
        s.send_vehicle_loads(None if loads is None else loads[n + 1])
        s.step_bridge(t, h)
        # Monitors, and the deck accelerations at the step end for the wheel loads; the next step
        # reads the whole deck motion again at its own contact positions (the contact outputs
        # are a feedthrough of the positions: the two reads cannot be one).
        s.read_bridge_step_end()
        return 1


class Jacobi(CouplingAlgorithm):
    """Zero-order hold in libcosim's fixed-step order (for comparison with generic masters).

    Every slave starts a step with the values transferred at the end of the previous one; the
    bridge receives the positions the vehicles reported (``wheelset[k].x``), and its contact
    outputs after the step are the deck motion at those (previous) positions.
    """

    name = "jacobi"

    def _start_impl(self) -> None:
        self.system.exchange_initial_values(self.interface, positions_from_vehicles=True)
        self._transfer(0)

    def _transfer(self, n: int) -> None:
        s = self.system
        s.set_contact_positions(s.vehicle_positions(), send=False)
        s.set_bridge_loads(self._bridge_loads(n), send=False)
        p = self._pred
        p[:] = s.deck_motion
        if self.interface.motion is not None:
            p += self.interface.motion[n]
        s.set_vehicle_inputs(p, send=False)

    def _step_impl(self, n: int) -> int:
        s = self.system
        t, h = self.grid.t(n), self.grid.h
        s.send_bridge_inputs()
        s.step_bridge(t, h)
        s.read_bridge_outputs()
        s.step_vehicles(t, h)
        self._transfer(n + 1)
        return 1


class Iterative(CouplingAlgorithm):
    """Gauss–Seidel iterated to a fixed point with rollback of every slave."""

    name = "iterative"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if self.max_iterations < 2:
            raise ValueError("the iterative coupling needs max_iterations >= 2 (convergence is "
                             f"judged between iterations), got {self.max_iterations}")
        self._prev = np.zeros_like(self._loads)

    def _step_impl(self, n: int) -> int:
        s = self.system
        t, h = self.grid.t(n), self.grid.h
        x_next = self.interface.positions[n + 1]
        states = s.save_states()
        try:
            s.set_contact_positions(x_next)
            s.read_deck_motion()
            self._predicted_vehicle_inputs(n + 1)
            residual = np.inf
            for k in range(1, self.max_iterations + 1):
                if k > 1:
                    s.restore_states(states, t)
                    s.set_contact_positions(x_next)
                    p = self._pred
                    p[:] = s.deck_motion  # the deck motion at t_{n+1} of the last iteration
                    if self.interface.motion is not None:
                        p += self.interface.motion[n + 1]
                    s.set_vehicle_inputs(p, send=False)
                s.step_vehicles(t, h, rollback_possible=True)
                loads = self._bridge_loads(n + 1)
                s.set_bridge_loads(loads)
                s.step_bridge(t, h, rollback_possible=True)
                if k > 1:
                    scale = float(np.abs(loads).max()) or 1.0
                    residual = float(np.abs(loads - self._prev).max()) / scale
                    if residual <= self.tolerance:
                        break
                self._prev[:] = loads
                s.read_deck_motion()
                if not np.isfinite(s.deck_motion).all():
                    s.check_finite(t + h)
            else:
                raise ConvergenceError(n, t, residual, self.tolerance, self.max_iterations)
        finally:
            s.free_states()
        s.read_bridge_outputs()
        return k


#: Coupling algorithm name → class.
ALGORITHMS: dict[str, type[CouplingAlgorithm]] = {
    cls.name: cls for cls in (GaussSeidel, Jacobi, Iterative)
}


def make_algorithm(name: str, system, interface, observers=(), **options) -> CouplingAlgorithm:
    """Instantiate a registered algorithm by name (``ValueError`` naming the choices)."""
    try:
        cls = ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"coupling must be one of {sorted(ALGORITHMS)}, got {name!r}") from None
    return cls(system, interface, observers, **options)

