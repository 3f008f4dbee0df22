"""The co-simulated train–bridge system: one ``Bridge`` instance and one ``Vehicle`` per car.

:class:`CosimSystem` owns the slaves and every buffer the coupling algorithms move per step, laid
out so that one FMI call moves one port and one NumPy operation moves a whole block:

* vehicle inputs ``(n_cars, 9, 4)``: rows ``y, roll, z, vy, vroll, vz, ay, aroll, az`` by wheelset;
* vehicle outputs ``(n_cars, n_out)``: ``Fy_s, Mx_s, Fz_s`` (4 each) first, then positions, total
  wheel forces, body and bogie motions;
* bridge inputs ``(4, N_c)``: contact ``x``, ``Fy``, ``Mx``, ``Fz``;
* bridge outputs: contact motion ``(9, N_c)`` followed by the span monitors.

:class:`CosimEngine` is the ``"cosim"`` engine of :mod:`orchestrator.engines.registry`.
"""

from __future__ import annotations

import logging
import math
import re
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..coupling.algorithms import make_algorithm
from ..coupling.interface import WheelRailInterface, carried_wheelset_inertia
from ..coupling.layout import TimeGrid, TrainLayout, time_grid, train_layout
from ..coupling.observers import Recorder, SignalBoard, channel_catalogue
from ..coupling.variables import MONITOR_NAMES, MOTION_SUFFIXES, N_WHEELSETS, OFF_BRIDGE_X, \
    VEHICLE_OUTPUTS
from ..fmi.locate import locate_fmus
from ..fmi.slaves import FmuArchive, NonFiniteValueError
from ..fmi.vehicle_fmus import bridge_choice, vehicle_plan
from ..errors import StudyError
from .base import Engine
from .result import RunResult

if TYPE_CHECKING:
    from ..config.study import Study

logger = logging.getLogger(__name__)

__all__ = ["CosimSystem", "CosimEngine"]

#: Column of ``wheelset[1].x`` in a vehicle's output block (the positions follow, one per wheelset).
_X_COL = VEHICLE_OUTPUTS.index("wheelset[1].x")
_FZ_FY_MX = np.array([2, 0, 1])  # rows z, y, θ of a (y, θ, z) block


def bridge_contact_slots(archive: FmuArchive) -> int:
    """Number of contact slots ``N_c`` a Bridge FMU was built with."""
    pattern = re.compile(r"contact\[(\d+)\]\.x$")
    slots = [int(m.group(1)) for name in archive.value_references
             if (m := pattern.match(name))]
    if not slots:
        raise ValueError(f"{archive.path.name} has no contact[c].x inputs: not a Bridge FMU")
    return max(slots)


class CosimSystem:
    """Slaves, ports and buffers of one train on one bridge: the co-simulation's
    :class:`~orchestrator.coupling.system.CoupledSystem`, the contract the coupling algorithms
    drive.

    Parameters
    ----------
    vehicle_fmu : str or Path, or sequence of them, shape (n_cars,)
        The vehicle FMU of every car, or one per car from the front (each file is extracted
        once however many cars use it).
    bridge_fmu : str or Path
        ``Bridge.fmu``.
    study : Study
    layout : TrainLayout, optional
    """

    def __init__(self, vehicle_fmu, bridge_fmu, study: Study, layout: TrainLayout | None = None):
        self.study = study
        self.layout = layout or train_layout(study.train.cars)
        self.n_cars = study.train.n_cars
        self.n_wheelsets = self.layout.n_contacts
        per_car = [vehicle_fmu] * self.n_cars if isinstance(vehicle_fmu, (str, Path)) \
            else list(vehicle_fmu)
        if len(per_car) != self.n_cars:
            raise ValueError(f"{len(per_car)} vehicle FMUs for {self.n_cars} cars")
        self.vehicle_archives: dict[Path, FmuArchive] = {}
        for path in per_car:
            if Path(path) not in self.vehicle_archives:
                self.vehicle_archives[Path(path)] = FmuArchive(path)
        self.vehicle_archive = self.vehicle_archives[Path(per_car[0])]
        self.bridge_archive = FmuArchive(bridge_fmu)
        self.n_slots = bridge_contact_slots(self.bridge_archive)
        if self.n_slots < self.n_wheelsets:
            self.close()
            raise ValueError(
                f"the train has {self.n_wheelsets} wheelsets but {Path(bridge_fmu).name} has "
                f"{self.n_slots} contact slots; rebuild it with "
                f"trainbridge build `contacts` {self.n_wheelsets}")
        self.vehicles = [self.vehicle_archives[Path(path)].instantiate(f"car{i}")
                         for i, path in enumerate(per_car, start=1)]
        self.bridge = self.bridge_archive.instantiate("bridge")
        self.slaves = [*self.vehicles, self.bridge]
        self._runs = 0
        self._alloc_ports()

    def _alloc_ports(self) -> None:
        nc, nw, ns = self.n_cars, self.n_wheelsets, self.n_slots
        n_spans = self.study.bridge.n_spans
        n_mon = len(MONITOR_NAMES) * n_spans
        # Every value read or derived per step (vehicle outputs, bridge outputs, wheel loads) in
        # one contiguous block, so that check_finite is one reduction.
        n_veh_out = nc * len(VEHICLE_OUTPUTS)
        self._outputs = np.zeros(n_veh_out + 9 * ns + n_mon + 3 * nw)
        # vehicles
        self.veh_in = np.zeros((nc, 9, N_WHEELSETS))
        self.veh_out = self._outputs[:n_veh_out].reshape(nc, len(VEHICLE_OUTPUTS))
        in_names = [f"wheelset[{k}].{m}" for m in MOTION_SUFFIXES for k in range(1, 5)]
        self.veh_in_ports = [v.port(in_names, self.veh_in[i].reshape(-1))
                             for i, v in enumerate(self.vehicles)]
        self.veh_out_ports = [v.port(VEHICLE_OUTPUTS, self.veh_out[i])
                              for i, v in enumerate(self.vehicles)]
        self._vehicle_steps = tuple(zip(self.vehicles, self.veh_in_ports, self.veh_out_ports))
        # bridge
        self.br_in = np.zeros((4, ns))
        self.br_in[0] = OFF_BRIDGE_X
        slots = range(1, ns + 1)
        b = self.bridge
        self.br_x_port = b.port([f"contact[{c}].x" for c in slots], self.br_in[0])
        self.br_load_port = b.port([f"contact[{c}].{f}" for f in ("Fy", "Mx", "Fz") for c in slots],
                                   self.br_in[1:].reshape(-1))
        self.br_in_port = b.port(self.br_x_port.names + self.br_load_port.names,
                                 self.br_in.reshape(-1))
        self.br_out = self._outputs[n_veh_out:n_veh_out + 9 * ns + n_mon]
        motion_names = [f"contact[{c}].{m}" for m in MOTION_SUFFIXES for c in slots]
        mon_names = [f"span[{s}].mid.{m}" for s in range(1, n_spans + 1) for m in MONITOR_NAMES]
        self.br_motion_port = b.port(motion_names, self.br_out[:9 * ns])
        self.br_mon_port = b.port(mon_names, self.br_out[9 * ns:])
        self.br_out_port = b.port(motion_names + mon_names, self.br_out)
        # contact accelerations and monitors: what a Gauss–Seidel step reads after the bridge steps
        self.br_end_port = b.port(motion_names[6 * ns:] + mon_names, self.br_out[6 * ns:])
        self.br_mass = np.zeros((2, ns))
        self.br_mass_port = b.port([f"contact[{c}].{f}" for f in ("m", "J") for c in slots],
                                   self.br_mass.reshape(-1))
        self.veh_mass = np.zeros((nc, 2 * N_WHEELSETS))
        self.veh_mass_ports = [v.port([f"wheelset[{k}].{f}" for f in ("m", "J")
                                       for k in range(1, 5)], self.veh_mass[i])
                               for i, v in enumerate(self.vehicles)]
        # views used per step
        self.deck_motion = self.br_out[:9 * ns].reshape(9, ns)[:, :nw]
        self._veh_in_by_field = self.veh_in.transpose(1, 0, 2)  # (9, n_cars, N_WHEELSETS) view
        self._veh_loads = self.veh_out[:, :3 * N_WHEELSETS].reshape(nc, 3, N_WHEELSETS) \
            .transpose(1, 0, 2)
        # wheel forces on the rail at the step end (Fz, Fy, Mx) by contact, see update_wheel_loads
        self.wheel_loads = self._outputs[n_veh_out + 9 * ns + n_mon:].reshape(3, nw)
        self._acc_zyr = np.zeros((3, nw))  # buffers of update_wheel_loads
        self._tmp_zyr = np.zeros((3, nw))
        self._tmp_zyr_by_car = self._tmp_zyr.reshape(3, nc, N_WHEELSETS)
        self._deck_acc = self.deck_motion[6:9]  # rows ÿ, θ̈, z̈ of the deck at the contacts
        self._br_x = self.br_in[0, :nw]
        self._br_loads_by_car = self.br_in[1:, :nw].reshape(3, nc, N_WHEELSETS)
        self._signed_inertia = np.zeros((3, nw))  # (m, −m, −J) by contact, set by initialize
        self.board = self._make_board()

    def _make_board(self) -> SignalBoard:
        catalogue = channel_catalogue(self.n_cars, self.study.bridge.n_spans)
        ns = self.n_slots
        col = {name: j for j, name in enumerate(VEHICLE_OUTPUTS)}
        mon = {name: j for j, name in enumerate(self.br_mon_port.names)}
        n_out = len(VEHICLE_OUTPUTS)
        index = {}
        force_row = {"Fz": 0, "Fy": 1, "Mx": 2}
        nw = self.n_wheelsets
        for name, spec in catalogue.items():
            a = spec.address
            if a.subsystem == "bridge":
                index[name] = ("bridge", 9 * ns + mon[a.variable])
            elif a.subsystem == "wheelset":
                row = force_row[a.quantity]
                index[name] = ("wheel_loads", row * nw + N_WHEELSETS * (a.car - 1) + a.index - 1)
            else:
                index[name] = ("vehicles", (a.car - 1) * n_out + col[a.variable])
        return SignalBoard({"bridge": self.br_out, "vehicles": self.veh_out,
                            "wheel_loads": self.wheel_loads}, index)

    # -- life cycle ---------------------------------------------------------------------------

    def initialize(self, grid: TimeGrid, initial_motion: np.ndarray | None = None) -> None:
        """(Re-)initialise every slave for a run on ``grid`` (resetting them after the first run).

        Parameters
        ----------
        grid : TimeGrid
        initial_motion : ndarray, shape (9, n_wheelsets), optional
            Wheelset motion at ``t_0`` (the irregularity there: the deck is at rest), handed to
            the vehicles in initialisation mode so that they start in equilibrium on it.
        """
        if self._runs:
            for s in self.slaves:
                s.reset()
        self._runs += 1
        fronts = self.layout.car_fronts(grid.x_start)
        self.veh_in[:] = 0.0
        if initial_motion is not None:
            self._veh_in_by_field[:] = initial_motion.reshape(9, self.n_cars, N_WHEELSETS)
        for i, v in enumerate(self.vehicles):
            params = dict(self.study.train.cars[i])
            params.update(speed=grid.speed, x0=float(fronts[i]))
            params.update(self.study.contact.fmu_parameters(self.study.train.cars[i]))
            v.initialize(params, 0.0, inputs=(self.veh_in_ports[i],))
        self.bridge.initialize(self.study.bridge.fmu_parameters(), 0.0)
        self.br_in[0] = OFF_BRIDGE_X
        self.br_in[1:] = 0.0
        for i, v in enumerate(self.vehicles):
            v.get(self.veh_mass_ports[i])
            v.get(self.veh_out_ports[i])
        nw = self.n_wheelsets
        self.br_mass[0, :nw] = self.veh_mass[:, :N_WHEELSETS].reshape(-1)
        self.br_mass[1, :nw] = self.veh_mass[:, N_WHEELSETS:2 * N_WHEELSETS].reshape(-1)
        self.br_mass[:, nw:] = 0.0
        m, j = self.br_mass[0, :nw], self.br_mass[1, :nw]
        self._signed_inertia[:] = (m, -m, -j)
        self.bridge.set(self.br_mass_port)
        study_m, study_j = carried_wheelset_inertia(self.study)
        if not (np.array_equal(self.br_mass[0, :nw], study_m)
                and np.array_equal(self.br_mass[1, :nw], study_j)):
            raise ValueError("the vehicles report wheelset m/J that differ from the study's "
                             "m_w/J_wx (0 under Hertz contact)")
        expected = self.layout.contact_positions(np.array([grid.x_start]))[0]
        reported = self.vehicle_positions()
        if not np.allclose(reported, expected, rtol=0.0, atol=1e-9 * (1 + np.abs(expected).max())):
            k = int(np.argmax(np.abs(reported - expected)))
            raise ValueError(
                f"car{k // N_WHEELSETS + 1} reports wheelset[{k % N_WHEELSETS + 1}].x = {reported[k]} m at t = 0, "
                f"the master's train layout expects {expected[k]} m: the vehicle geometry and "
                "orchestrator/coupling/layout.py disagree")

    @property
    def wheelset_mass(self) -> np.ndarray:
        """``m`` of the wheelset on each contact [kg], shape (n_wheelsets,)."""
        return self.br_mass[0, :self.n_wheelsets].copy()

    @property
    def wheelset_inertia(self) -> np.ndarray:
        """``J`` of the wheelset on each contact [kg·m²], shape (n_wheelsets,)."""
        return self.br_mass[1, :self.n_wheelsets].copy()

    def exchange_initial_values(self, interface: WheelRailInterface,
                                positions_from_vehicles: bool = False, sweeps: int = 3) -> None:
        """Consistent values at ``t_0`` through the feedthrough (as libcosim's initial sweeps).

        Sets contact positions, reads the deck motion there, hands it (plus the irregularity at
        ``t_0``) to the vehicles and their loads to the bridge, ``sweeps`` times.
        """
        nw = self.n_wheelsets
        for _ in range(sweeps):
            x = self.vehicle_positions() if positions_from_vehicles else interface.positions[0]
            self.set_contact_positions(x)
            self.read_bridge_outputs()
            m = self.deck_motion.copy()
            if interface.motion is not None:
                m += interface.motion[0]
            self.set_vehicle_inputs(m)
            self.read_vehicle_outputs()
            loads = np.empty((3, nw))
            self.vehicle_loads(out=loads)
            if interface.loads is not None:
                loads += interface.loads[0]
            self.set_bridge_loads(loads)
            self.read_bridge_outputs()

    def close(self) -> None:
        """Free every instance and remove the extracted FMUs."""
        for s in getattr(self, "slaves", []):
            try:
                s.free()
            except Exception as exc:  # freeing must not hide the error that led here
                logger.warning("freeing %s failed: %s", s.name, exc)
        self.slaves = []
        for archive in getattr(self, "vehicle_archives", {}).values():
            archive.close()
        self.bridge_archive.close()

    # -- per-step operations (used by the algorithms) -------------------------------------------

    def vehicle_positions(self) -> np.ndarray:
        """Wheelset positions the vehicles report, by contact, shape (n_wheelsets,) (a copy)."""
        return self.veh_out[:, _X_COL:_X_COL + N_WHEELSETS].reshape(-1).copy()

    def vehicle_loads(self, out: np.ndarray) -> None:
        """``Fy_s, Mx_s, Fz_s`` of every wheelset into ``out``, shape (3, n_wheelsets)."""
        out.reshape(3, self.n_cars, N_WHEELSETS)[:] = self._veh_loads

    def update_wheel_loads(self, irregularity_motion: np.ndarray | None) -> None:
        """Total wheel forces on the rail at the step end, wheelset inertia included.

        From the wheelset's equation of motion (docs/design.md) with the wheelset acceleration
        ``ü_w = ü_deck + v² r''`` taken from the bridge's contact outputs after its step:
        ``Fz = Fz_s + m z̈_w``, ``Fy = Fy_s − m ÿ_w``, ``Mx = Mx_s − J θ̈_w``. (The vehicles' own
        ``wheelset[k].Fz`` uses the acceleration they were handed, which under the predicted
        Gauss–Seidel step lags by one step.)

        Parameters
        ----------
        irregularity_motion : ndarray, shape (9, n_wheelsets), or None
            The irregularity rows at the step end (``WheelRailInterface.motion[n]``).
        """
        # rows (z̈, ÿ, θ̈) of the deck (+ irregularity) accelerations, into preallocated buffers
        # (ndarray.take, not np.take: the same operation without the Python-level wrapper)
        acc, tmp = self._acc_zyr, self._tmp_zyr
        self._deck_acc.take(_FZ_FY_MX, axis=0, out=acc)
        if irregularity_motion is not None:
            irregularity_motion[6:9].take(_FZ_FY_MX, axis=0, out=tmp)
            acc += tmp
        # rows (Fz, Fy, Mx) = (Fz_s, Fy_s, Mx_s) + (m, −m, −J) · (z̈, ÿ, θ̈); the negated products
        # are exact, so this equals Fy_s − m ÿ and Mx_s − J θ̈ to the last bit. The F*_s rows
        # are taken straight from the vehicles' output block (by car), no copy first.
        wl = self.wheel_loads
        np.multiply(acc, self._signed_inertia, out=wl)
        self._veh_loads.take(_FZ_FY_MX, axis=0, out=self._tmp_zyr_by_car)
        wl += tmp

    def set_contact_positions(self, x: np.ndarray, send: bool = True) -> None:
        self._br_x[...] = x
        if send:
            self.bridge.set(self.br_x_port)

    def set_bridge_loads(self, loads: np.ndarray, send: bool = True) -> None:
        self.br_in[1:, :self.n_wheelsets] = loads
        if send:
            self.bridge.set(self.br_load_port)

    def send_vehicle_loads(self, irregularity_loads: np.ndarray | None) -> None:
        """Hand the bridge the vehicles' ``F*_s`` plus ``irregularity_loads`` (shape (3,
        n_wheelsets), or None): written by car straight from the vehicles' outputs into the
        bridge's input block, then one set; the same values as ``vehicle_loads`` plus the
        irregularity handed to ``set_bridge_loads``, without the copies between."""
        by_car = self._br_loads_by_car
        if irregularity_loads is None:
            by_car[...] = self._veh_loads
        else:
            np.add(self._veh_loads, irregularity_loads.reshape(by_car.shape), out=by_car)
        self.bridge.set(self.br_load_port)

    def send_bridge_inputs(self) -> None:
        self.bridge.set(self.br_in_port)

    def read_deck_motion(self) -> None:
        self.bridge.get(self.br_motion_port)

    def read_bridge_outputs(self) -> None:
        self.bridge.get(self.br_out_port)

    def read_bridge_step_end(self) -> None:
        """Read the contact accelerations and the monitors only (rows 6–8 of the deck motion)."""
        self.bridge.get(self.br_end_port)

    def set_vehicle_inputs(self, motion: np.ndarray, send: bool = True) -> None:
        """Wheelset motion ``(9, n_wheelsets)`` into the vehicle input block (and the FMUs)."""
        self._veh_in_by_field[:] = motion.reshape(9, self.n_cars, N_WHEELSETS)
        if send:
            self.send_vehicle_inputs()

    def send_vehicle_inputs(self) -> None:
        for v, p in zip(self.vehicles, self.veh_in_ports):
            v.set(p)

    def read_vehicle_outputs(self) -> None:
        for v, p in zip(self.vehicles, self.veh_out_ports):
            v.get(p)

    def step_vehicles(self, t: float, h: float, rollback_possible: bool = False) -> None:
        """Set inputs, step and read outputs of every vehicle (one fmi2SetReal, fmi2DoStep and
        fmi2GetReal each)."""
        for v, pin, pout in self._vehicle_steps:
            v.set(pin)
            v.do_step(t, h, rollback_possible)
            v.get(pout)

    def step_bridge(self, t: float, h: float, rollback_possible: bool = False) -> None:
        self.bridge.do_step(t, h, rollback_possible)

    def save_states(self) -> list:
        return [s.save_state() for s in self.slaves]

    def restore_states(self, states, time: float) -> None:
        for s, state in zip(self.slaves, states):
            s.restore_state(state, time)

    def free_states(self) -> None:
        for s in self.slaves:
            s.free_states()

    def check_finite(self, time: float) -> None:
        """Raise :class:`NonFiniteValueError` naming instance and variable of a NaN/inf output."""
        # One reduction per block in the common case; a sum is finite if every term is, unless it
        # overflows, so a non-finite sum is decided element-wise.
        if math.isfinite(self._outputs.sum()):  # veh_out, br_out and wheel_loads at once
            return
        if np.isfinite(self.veh_out).all() and np.isfinite(self.br_out).all() and \
                np.isfinite(self.wheel_loads).all():
            return
        for p in self.veh_out_ports:
            p.check_finite(time)
        for p in (self.br_motion_port, self.br_mon_port):
            p.check_finite(time)
        raise NonFiniteValueError("master", time, "fmi2GetReal", "non-finite value")


class CosimEngine(Engine):
    """The ``"cosim"`` engine: the FMUs under the project's own master.

    Parameters
    ----------
    study : Study
    fmu_dir : str or Path, optional
        Directory holding ``Vehicle.fmu`` and ``Bridge.fmu``; default ``study.engine.fmu_dir``,
        or the build cache (built on demand).
    coupling : str, optional
        Overrides ``study.coupling.name``.
    """

    name = "cosim"
    #: It executes FMUs: a result file records which (:func:`orchestrator.fmi.locate.fmu_record`).
    runs_fmus = True
    #: The FMUs carry the monolithic engine's equations (linear suspensions and contact, wheels
    #: never leave the rail), and the fixed-step couplings (Gauss–Seidel, Jacobi) are linear
    #: maps of the exchanged variables; the iterative coupling is linear up to its tolerance
    #: (docs/assumptions.md A130). What the Gaussian closure of the maxima asks.
    linear_in_irregularity = True

    @classmethod
    def linear_for(cls, study: Study) -> bool:
        """Linear unless the wheels stand on Hertz springs (nonlinear, and a wheel may lift)."""
        return cls.linear_in_irregularity and not study.contact.hertz
    #: Wall time of one step of the one-car system on one core [s] (``benchmarks/bench.py``,
    #: idle 2-core machine); a step of ``n`` cars costs about ``(1 + n) / 9`` of the 8-car one.
    STEP_S = 300e-6

    def __init__(self, study: Study, fmu_dir: str | Path | None = None,
                 coupling: str | None = None):

        if study.contact.rigid_convective:
            raise StudyError("contact.convective",
                             "is true, but the Bridge FMU hands the deck's rates at the contact "
                             "point without the convective terms: run it with [engine] name = "
                             "'monolithic', or use [contact] model = 'hertz' (which has them)")
        self.study = study
        self.coupling = coupling or study.coupling.name
        if study.contact.hertz and self.coupling != "iterative":
            # docs/validation.md: through repeated impacts a fixed-step coupling misses the
            # monolithic wheel loads by up to 32 % of their peak; the iterative one by 2e-8
            logger.warning("Hertz contact with the %r coupling: where wheels lift and land, "
                           "the wheel loads can be far from the monolithic engine's; use "
                           "[coupling] name = 'iterative' for lift-off studies", self.coupling)
        self.layout = train_layout(study.train.cars)
        self.grid = time_grid(study, self.layout)
        self.vehicle_fmu, self.bridge_fmu = locate_fmus(
            fmu_dir or study.engine.fmu_dir or None, n_contacts=self.layout.n_contacts,
            fmi=study.engine.fmi)
        self.vehicle_plan = vehicle_plan(study, self.vehicle_fmu)
        self.bridge_fmu, self.bridge_kind = bridge_choice(study, self.bridge_fmu)
        self.channels = study.output.select(
            list(channel_catalogue(study.train.n_cars, study.bridge.n_spans)))
        self._system: CosimSystem | None = None

    @property
    def system(self) -> CosimSystem:
        if self._system is None:
            self._system = CosimSystem(self.vehicle_plan.paths, self.bridge_fmu, self.study,
                                       self.layout)
        return self._system

    def set_parameters(self, study: Study) -> None:
        """Run the next samples with the parameter values of ``study``: the reused instances
        are reset and get them as start values before their initialisation (the Bridge FMU
        assembles its matrices and modes there on every run), with no rebuild."""
        self.study = study
        if self._system is not None:
            self._system.study = study

    @classmethod
    def coupling_label(cls, study: Study) -> str:
        """The study's coupling algorithm (``coupling.name``)."""
        return study.coupling.name

    @classmethod
    def step_seconds(cls, study: Study) -> float:
        """:data:`STEP_S` scaled to the study's train."""
        return cls.STEP_S * (1 + study.train.n_cars) / 9

    def run(self, irregularity=None, progress=None, observers=()):
        """One run.

        Parameters
        ----------
        irregularity : TrackIrregularity, optional
            ``None`` for a smooth rail.
        progress : callable, optional
            ``progress(n_steps_done)`` every 100 steps and at the end (sample-steps of one
            sample, :data:`orchestrator.engines.base.Progress`).
        observers : sequence of Observer
            Extra observers notified besides the recorder.

        Returns
        -------
        RunResult
        """
        wall0 = time.perf_counter()
        system = self.system
        cars = self.study.train.cars
        interface = WheelRailInterface(self.layout, self.grid, irregularity,
                                       *carried_wheelset_inertia(self.study))
        system.initialize(self.grid, None if interface.motion is None else interface.motion[0])
        recorder = Recorder(self.channels)
        algorithm = make_algorithm(
            self.coupling, system, interface, (recorder, *observers),
            max_iterations=self.study.coupling.max_iterations,
            tolerance=self.study.coupling.tolerance)
        algorithm.run(progress=progress)
        wall = time.perf_counter() - wall0
        catalogue = channel_catalogue(self.study.train.n_cars, self.study.bridge.n_spans)
        hist = recorder.histories
        return RunResult(
            time=self.grid.times,
            front_position=self.grid.front_positions,
            channels={c: hist[j].copy() for j, c in enumerate(self.channels)},
            units={c: catalogue[c].unit for c in self.channels},
            descriptions={c: catalogue[c].description for c in self.channels},
            wall_time=wall,
            meta={"engine": self.name, "coupling": self.coupling, "h": self.grid.h,
                  "n_steps": self.grid.n_steps, "vehicle_fmu": self.vehicle_plan.label,
                  "bridge_fmu": self.bridge_kind,
                  "fmi": self.study.engine.fmi,
                  "iterations_max": int(algorithm.iterations.max(initial=1)),
                  "iterations_mean": float(algorithm.iterations.mean()) if
                  algorithm.iterations.size else 1.0},
        )

    def close(self) -> None:
        if self._system is not None:
            self._system.close()
            self._system = None
