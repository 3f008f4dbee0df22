"""FMI 2.0 co-simulation adapter of the bridge kernel (``Bridge.fmu``).

A thin layer: parameters, inputs and outputs live in one :class:`RealTable`; ``do_step`` hands the
contact inputs to :class:`BridgeKernel` and copies its outputs back. Variable names are the public
contract of ``docs/interfaces.md``; ``fmus/bridge/README.md`` lists them with units.

``n_spans``, ``n_elements`` and ``n_modes`` are Integer parameters; every other variable is Real.
The bridge starts at rest, so every output is exactly 0 at t = 0 (``initial="exact"``). The
contact outputs depend directly on the contact positions (feedthrough, declared in the
ModelStructure); the monitors depend on no input directly. Errors raise :class:`FmiInputError`
naming the variable (``fmi2Error`` through the FMU's binary guard).
"""

from __future__ import annotations

import importlib
import logging

try:
    import numpy as np
except ModuleNotFoundError as exc:  # a host whose Python lacks NumPy: say what is missing
    raise ModuleNotFoundError(
        "Bridge.fmu needs NumPy in the Python interpreter that hosts it (pip install numpy, or put "
        "a site-packages directory with NumPy on PYTHONPATH)", name="numpy") from exc
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment

try:  # inside the FMU: the bundled private copy (a name no other FMU or host uses)
    from tb_bridge_lib.bridge import kernel
    from tb_bridge_lib.slave_support import (FmiInputError, Lifecycle, RealTable, TableAccess,
                                             Variable, guard_entries)

    _PACKAGE = "tb_bridge_lib.bridge"
except ModuleNotFoundError as exc:  # in-process, from the source tree
    if not (exc.name or "").startswith("tb_bridge_lib"):
        raise
    from fmus.bridge import kernel
    from fmus.slave_support import (FmiInputError, Lifecycle, RealTable, TableAccess, Variable,
                                    guard_entries)

    _PACKAGE = "fmus.bridge"

try:
    _options = importlib.import_module(_PACKAGE + ".build_options")
except ModuleNotFoundError:
    _options = None

#: Contact slots fixed when the FMU is built.
N_CONTACTS = int(getattr(_options, "N_CONTACTS", 32))
#: Spans with mid-span monitors, fixed when the FMU is built.
N_SPANS_MONITORED = int(getattr(_options, "N_SPANS_MONITORED", 3))
logger = logging.getLogger(__name__)
#: FMI version of this adapter (3 in the copy that fmus/build.py derives for FMI 3.0)
FMI_VERSION = 2

_PARAMETER_TEXT = {
    "n_spans": "number of simply supported spans [1]",
    "span_length": "length of one span [m]",
    "n_elements": "beam elements per span [1]",
    "m": "mass per length of the deck [kg/m]",
    "EI_y": "vertical bending stiffness [N.m2]",
    "EI_z": "lateral bending stiffness [N.m2]",
    "GI_t": "torsional stiffness [N.m2]",
    "I_0": "polar second moment of area [m4]",
    "rho": "density, for the area m/rho and the torsional mass rho*I_0 [kg/m3]",
    "E": "Young's modulus, for the axial stiffness E*A [Pa]",
    "damping_ratio": "Rayleigh damping ratio at the first two vertical modes of a span [1]",
    "e": "track eccentricity: lever of vertical forces and motion [m]",
    "h4": "height of the wheelset centre above the centroid: lever of lateral forces and motion [m]",
    "n_modes": "modes per span in modal superposition, 0 = full finite elements [1]",
}
_INPUT_TEXT = {
    "x": ("position of the contact from the bridge start; off [0, total length] = rigid ground [m]",
          kernel.OFF_BRIDGE_X),
    "Fy": ("lateral force of the wheelset on the rail, +y [N]", 0.0),
    "Mx": ("moment of the wheelset on the rail, +x [N.m]", 0.0),
    "Fz": ("wheel load on the rail, positive down [N]", 0.0),
    "m": ("mass riding on the contact, added to the bridge mass matrix [kg]", 0.0),
    "J": ("roll inertia riding on the contact, added to the bridge mass matrix [kg.m2]", 0.0),
}
_OUTPUT_TEXT = {
    "y": "lateral deck motion at the wheelset, Y - h4*roll [m]",
    "roll": "deck roll at the contact [rad]",
    "z": "vertical deck motion at the wheelset, Z + e*roll [m]",
    "vy": "rate of contact y [m/s]",
    "vroll": "rate of contact roll [rad/s]",
    "vz": "rate of contact z [m/s]",
    "ay": "acceleration of contact y [m/s2]",
    "aroll": "acceleration of contact roll [rad/s2]",
    "az": "acceleration of contact z [m/s2]",
}
_MONITOR_TEXT = {
    "z": "vertical displacement of the centroid at mid-span [m]",
    "az": "vertical acceleration of the centroid at mid-span [m/s2]",
    "y": "lateral displacement of the centroid at mid-span [m]",
    "ay": "lateral acceleration of the centroid at mid-span [m/s2]",
    "roll": "roll of the section at mid-span [rad]",
}


#: Parameters that count something: FMI Integer variables.
INTEGER_PARAMETERS = ("n_spans", "n_elements", "n_modes")


def _variables():
    """Every variable of the FMU, in value-reference order."""
    defaults = kernel.BridgeParams()
    out = [
        Variable(name, "parameter", float(getattr(defaults, name)), text,
                 type="Integer" if name in INTEGER_PARAMETERS else "Real")
        for name, text in _PARAMETER_TEXT.items()
    ]
    for quantity in kernel.CONTACT_INPUT_NAMES:
        text, start = _INPUT_TEXT[quantity]
        out += [Variable(f"contact[{c}].{quantity}", "input", start, text) for c in range(1, N_CONTACTS + 1)]
    for quantity in kernel.CONTACT_MOTION_NAMES:
        out += [
            Variable(f"contact[{c}].{quantity}", "output", 0.0, _OUTPUT_TEXT[quantity])
            for c in range(1, N_CONTACTS + 1)
        ]
    for s in range(1, N_SPANS_MONITORED + 1):
        out += [
            Variable(f"span[{s}].mid.{quantity}", "output", 0.0, f"span {s}: {_MONITOR_TEXT[quantity]}")
            for quantity in kernel.MONITOR_NAMES
        ]
    return out


@guard_entries
class Bridge(TableAccess, Fmi2Slave):
    """Multi-span 3D beam bridge with ``N_CONTACTS`` moving contacts (FMI 2.0 co-simulation).

    Parameters
    ----------
    **kwargs
        Passed to ``pythonfmu.Fmi2Slave`` (``instance_name``, ``resources``, …).

    Notes
    -----
    The contact outputs depend on the contact positions set since the last step (feedthrough):
    after ``contact[c].x`` is set they are recomputed, lazily, on the next read. Spans beyond
    ``N_SPANS_MONITORED`` have no monitors; monitors of spans beyond ``n_spans`` read 0.
    """

    author = "trainbridge"
    description = "Simply supported 3D beam spans carrying moving wheelset contacts"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # pythonfmu3's base __init__ sets both to None, hiding the class attributes above
        self.author, self.description = type(self).author, type(self).description
        # 1 ms, the step of every study: Newmark average acceleration is unconditionally stable;
        # 1 ms resolves the first vertical mode (6.3 Hz) with 160 steps a period.
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-3)
        self.life = Lifecycle(start_known=FMI_VERSION == 2, fmi=FMI_VERSION)
        self.table = RealTable(self, _variables(), fmi=FMI_VERSION)
        self.table.read_start_values(kwargs.get("resources"))
        names = self.table.names

        def names_of(quantity):
            return [f"contact[{c}].{quantity}" for c in range(1, N_CONTACTS + 1)]

        # Slices (views of the table) where the variables are consecutive, as they are here.
        table = self.table
        self._parameters = table.slice(list(_PARAMETER_TEXT))
        self._x, self._fy, self._mx, self._fz, self._m, self._j = (
            table.block(names_of(q)) for q in kernel.CONTACT_INPUT_NAMES)
        self._motion = table.block([n for q in kernel.CONTACT_MOTION_NAMES for n in names_of(q)])
        self._monitors = table.slice(
            [f"span[{s}].mid.{q}" for s in range(1, N_SPANS_MONITORED + 1) for q in kernel.MONITOR_NAMES]
        )
        self._is_x = np.zeros(len(names), dtype=bool)
        self._is_x[self._x] = True
        self._kernel = None
        self._positions_dirty = True

    def to_xml(self, model_options=None):
        """pythonfmu's model description with units, Integer types and the ModelStructure."""
        root = super().to_xml({} if model_options is None else model_options)
        def dependencies(output):
            if output.startswith("contact["):  # deck motion at the contact's current position
                return (output[: output.index("].")] + "].x",)
            return ()

        return self.table.describe(root, dependencies)

    # ------------------------------------------------------------------ FMI values

    def set_real(self, vrs, values):
        idx = self.table.set(vrs, values, allow_parameters=self.parameters_settable())
        if not self._positions_dirty and idx.size and self._is_x[idx].any():
            self._positions_dirty = True

    def get_real(self, vrs):
        if self._positions_dirty and self._kernel is not None:
            self._place_contacts()
        return self.table.get(vrs)

    # ------------------------------------------------------------------ FMI life cycle

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):  # FMI 3: start only
        self.life.setup(start_time)

    def enter_initialization_mode(self):
        self.life.enter()

    def terminate(self):
        self.life.terminate()

    def exit_initialization_mode(self):
        self.life.require("fmi2ExitInitializationMode", "initialization")
        values = self.table.values
        try:
            params = kernel.BridgeParams(**{
                name: (int(values[i]) if name in INTEGER_PARAMETERS else float(values[i]))
                for name, i in zip(_PARAMETER_TEXT, self._parameters)})
            self._kernel = kernel.BridgeKernel(params, N_CONTACTS)
        except ValueError as exc:
            self.life.state = "error"
            raise FmiInputError(str(exc)) from exc
        self.life.state = "stepping"
        if params.n_spans < N_SPANS_MONITORED:
            logger.info(
                "n_spans=%d < %d monitored spans: span[%d..%d].mid.* stay 0",
                params.n_spans,
                N_SPANS_MONITORED,
                params.n_spans + 1,
                N_SPANS_MONITORED,
            )
        self._n_monitored = min(params.n_spans, N_SPANS_MONITORED)
        monitored = self._monitors[: self._n_monitored * len(kernel.MONITOR_NAMES)]
        self._monitor_block = self.table.block([self.table.names[i] for i in monitored])
        self._place_contacts()
        self._write_monitors()

    def do_step(self, current_time, step_size):
        self.life.check_step(current_time, step_size)
        k = self._kernel
        if step_size != k.h:
            k.set_step_size(step_size)
        v = self.table.values
        if self._positions_dirty:
            k.set_contacts(v[self._x])
        k.step(v[self._fy], v[self._mx], v[self._fz], v[self._m], v[self._j])
        v[self._motion] = k.contact_motion().ravel()
        self._positions_dirty = False
        self._write_monitors()
        self.life.advance(current_time, step_size)
        return True

    def _place_contacts(self):
        """Hand the positions to the kernel and refresh the contact outputs (feedthrough)."""
        self._kernel.set_contacts(self.table.values[self._x])
        self.table.values[self._motion] = self._kernel.contact_motion().ravel()
        self._positions_dirty = False

    def _write_monitors(self):
        self.table.values[self._monitor_block] = self._kernel.monitors()[: self._n_monitored].ravel()

    # ------------------------------------------------------------------ rollback

    def _get_fmu_state(self):
        state = {"values": self.table.values.tolist(), "dirty": self._positions_dirty,
                 "life": [self.life.state, self.life.time]}
        if self._kernel is not None:
            state["kernel"] = self._kernel.get_state().tolist()
        return state

    def _set_fmu_state(self, state):
        self.table.values[:] = state["values"]
        self.life.state, self.life.time = str(state["life"][0]), float(state["life"][1])
        if self._kernel is not None and "kernel" in state:
            self._kernel.set_state(np.asarray(state["kernel"]))
            self._kernel.set_contacts(self.table.values[self._x])
        self._positions_dirty = bool(state["dirty"])
