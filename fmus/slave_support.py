"""Array-backed FMI variables for the pythonfmu adapters, and their model-description metadata.

pythonfmu moves every value through a Python getter/setter pair (about 0.5 µs a variable). The
adapters here keep all variables of a slave in one float64 array indexed by value reference, and
override ``get_real``/``set_real`` (and ``get_integer``/``set_integer`` for the few Integer
parameters) to move values with one NumPy fancy index per call.

The same variable list carries what pythonfmu 0.7 cannot write into ``modelDescription.xml``: SI
units (``UnitDefinitions``, ``unit``, ``displayUnit``), ``initial``, Integer types and the
``ModelStructure`` (output dependencies, ``InitialUnknowns``). :meth:`RealTable.describe` adds them
to the XML tree that pythonfmu builds (the adapters call it from ``to_xml``), so the build has one
mechanism and the variable list is the single source.

Errors: a value, call or argument that the FMU cannot accept raises :class:`FmiInputError` naming
the variable; the FMU's binary guard (``fmus/fmi2_guard.c``, ``fmus/fmi3_guard.c``) turns it into
``fmi2Error`` or ``fmi3Error`` with the exception's message. Any other exception is Fatal. :func:`guard_entries` keeps an instance usable after either (pythonfmu 0.7
releases the Python objects of an instance on every exception, see the function).

This module is bundled into each FMU under a private package name (see ``fmus/build.py``); it
imports nothing from the project.
"""

from __future__ import annotations

import ctypes
import functools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

import numpy as np
#: kind → (causality, variability, default initial), by their FMI names (the same in 2.0 and 3.0)
_KINDS = {
    "parameter": ("parameter", "fixed", "exact"),
    "input": ("input", "continuous", None),
    "output": ("output", "continuous", "exact"),
}
_INITIAL = ("exact", "approx", "calculated", None)


def _pythonfmu_types(fmi: int):
    """``(Real class, Integer class, causality enum, variability enum, initial enum)`` of the
    pythonfmu package for FMI version ``fmi`` (2: pythonfmu, 3: pythonfmu3 with Float64/Int32).

    Imported here, not at module level, so that an FMI 3 FMU needs no pythonfmu and vice versa.
    """
    if fmi == 3:
        from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3Variability, Float64, Int32

        return Float64, Int32, Fmi3Causality, Fmi3Variability, Fmi3Initial
    from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real

    return Real, Integer, Fmi2Causality, Fmi2Variability, Fmi2Initial

#: FMI unit name → exponents of the SI base units (kg, m, s, rad); "1" is dimensionless.
UNITS = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m2": {"kg": 1, "m": 3, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m4": {"m": 4},
    "kg/m": {"kg": 1, "m": -1},
    "kg/m3": {"kg": 1, "m": -3},
}
#: unit → {display unit: factor}, display value = factor · value (FMI 2.0 ``DisplayUnit``).
DISPLAY_UNITS = {"m": {"mm": 1000.0}, "N": {"kN": 1e-3}}
#: How descriptions write a unit in brackets → the FMI unit name.
_UNIT_ALIASES = {"kg m2": "kg.m2", "N s/m": "N.s/m", "N m": "N.m", "N.m2": "N.m2",
                 "kg.m2": "kg.m2", "N.m": "N.m"}
_BRACKET = re.compile(r"\[([^\]]+)\]\s*$")


def unit_of(description: str) -> str:
    """The FMI unit named by the trailing ``[unit]`` of a description (``ValueError`` if none)."""
    match = _BRACKET.search(description)
    if match is None:
        raise ValueError(f"description {description!r} does not end in [unit]")
    unit = _UNIT_ALIASES.get(match.group(1).strip(), match.group(1).strip())
    if unit not in UNITS:
        raise ValueError(f"unit {unit!r} of {description!r} is not in UNITS")
    return unit


@dataclass(frozen=True)
class Variable:
    """One FMI variable of an FMU.

    Parameters
    ----------
    name : str
        FMI name, e.g. ``"wheelset[1].Fz"``.
    kind : {"parameter", "input", "output"}
    start : float
        Start value (SI units); for ``initial="calculated"`` the value before initialization.
    description : str
        Meaning, ending in the unit in brackets: ``"wheel load on the rail, positive down [N]"``.
    initial : {"exact", "approx", "calculated"} or None
        FMI ``initial``; default ``exact`` for parameters and outputs, none for inputs.
        ``calculated`` for an output whose start depends on parameters or inputs.
    type : {"Real", "Integer"}
        FMI type (Integer for counts; FMI 2.0 gives Integer variables no unit).
    display_unit : str or None
        FMI ``displayUnit``: by default ``mm`` for translational motions (inputs and outputs in
        m other than track positions ``*.x``), ``kN`` for forces.

    Attributes
    ----------
    unit : str
        The FMI unit, read from the description's brackets (one source for both).
    """

    name: str
    kind: str
    start: float
    description: str
    initial: str | None = None
    type: str = "Real"
    display_unit: str | None = None

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"kind must be one of {tuple(_KINDS)}, got {self.kind!r}")
        if self.type not in ("Real", "Integer"):
            raise ValueError(f"type must be Real or Integer, got {self.type!r}")
        object.__setattr__(self, "unit", unit_of(self.description))
        if self.initial is None:
            object.__setattr__(self, "initial", _KINDS[self.kind][2])
        if self.initial not in _INITIAL:
            raise ValueError(f"initial must be exact, approx or calculated, got {self.initial!r}")
        if self.display_unit is None and self.type == "Real":
            if self.unit == "N" or (self.unit == "m" and self.kind != "parameter"
                                    and not self.name.endswith(".x")):
                object.__setattr__(self, "display_unit", next(iter(DISPLAY_UNITS[self.unit])))


class FmiInputError(ValueError):
    """A value, call or argument the FMU cannot accept (``fmi2Error``); the message names it."""


#: Parameter start values of a copy of the FMU, in its ``resources`` (see :meth:`RealTable.read_start_values`).
START_VALUES_FILE = "start_values.json"
#: True inside a built FMU, where this module is the private copy ``tb_<name>_lib.slave_support``.
_INSIDE_FMU = __name__.startswith("tb_")
#: The Python methods pythonfmu's C layer calls on an instance.
FMI_ENTRIES = (
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
    "terminate", "get_real", "set_real", "get_integer", "set_integer", "get_boolean",
    "set_boolean", "get_string", "set_string", "_get_fmu_state", "_set_fmu_state",
)


def _py_incref(obj) -> None:
    """``Py_IncRef(obj)`` in the running interpreter: one reference that nobody holds."""
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    incref.restype = None
    incref(obj)


def guard_entries(cls):
    """Class decorator: keep an FMU instance alive through an exception in an FMI entry.

    pythonfmu 0.7's ``PySlaveInstance::handle_py_exception`` releases the instance, its class and
    its log queue (``Py_XDECREF`` of ``pInstance_``, ``pClass_``, ``pMessages_``) on every Python
    exception but keeps the pointers, and its destructor releases them once more. The next call
    (``fmi2Terminate``, ``fmi2DoStep``) then runs on a freed object (the host segfaults), and
    ``fmi2FreeInstance`` or ``fmi2Reset`` frees it twice (heap corruption, seen as a crash at exit).
    Each exception that leaves an entry here first adds one to the reference count of each of the
    three objects (``Py_IncRef``; no container holds them), which balances the C layer's extra
    release: the instance stays valid and is freed exactly once, by the C layer's last release.
    """
    for name in FMI_ENTRIES:
        method = getattr(cls, name, None)
        if method is None or getattr(method, "_guarded", False):
            continue

        def make(method):
            @functools.wraps(method)
            def entry(self, *args):
                try:
                    return method(self, *args)
                except BaseException:
                    if _INSIDE_FMU:
                        for obj in (self, type(self), self.log_queue):
                            _py_incref(obj)
                    raise

            entry._guarded = True
            return entry

        setattr(cls, name, make(method))
    return cls


class Lifecycle:
    """The FMI 2.0 co-simulation state of one instance, and the checks of ``fmi2DoStep``.

    States: ``instantiated`` → ``initialization`` → ``stepping`` → ``terminated``; ``error`` after
    a failed ``fmi2ExitInitializationMode`` or ``fmi2DoStep`` (only ``fmi2Reset``, which makes a new
    instance, ``fmi2SetFMUstate`` and ``fmi2FreeInstance`` leave it).

    Parameters
    ----------
    time_rel_tol : float
        A communication point counts as the FMU's time within ``time_rel_tol · max(1 s, |t|)``.
    start_known : bool
        False when the host's start time never reaches the slave (pythonfmu3 0.3.4 drops the
        ``startTime`` of ``fmi3EnterInitializationMode``): the first communication point is then
        taken as the start, and every later one is checked against it (the FMU's guard,
        ``fmi3_guard.c``, checks the first one against the host's start time).
    fmi : int
        The FMI version (2 or 3) whose function names the messages use: a call is named in its
        FMI 2.0 form (``fmi2DoStep``) and reported as ``fmi3DoStep`` in an FMI 3.0 FMU.
    """

    #: FMI 2.0 function → its FMI 3.0 counterpart where the name differs.
    _FMI3_NAMES = {"fmi2SetupExperiment": "fmi3EnterInitializationMode",
                   "fmi2SetFMUstate": "fmi3SetFMUState"}

    def __init__(self, time_rel_tol: float = 1e-9, start_known: bool = True, fmi: int = 2):
        self.state = "instantiated"
        self.time = 0.0
        self._tol = time_rel_tol
        self._start_known = start_known
        self.fmi = fmi

    def name(self, call: str) -> str:
        """The name of FMI 2.0 function ``call`` in this FMU's FMI version."""
        if self.fmi == 2:
            return call
        return self._FMI3_NAMES.get(call, call.replace("fmi2", "fmi3", 1))

    def require(self, call: str, *states: str) -> None:
        """Raise :class:`FmiInputError` unless the state is one of ``states``."""
        if self.state not in states:
            hint = ("; after an error only " + ", ".join(map(self.name, (
                "fmi2Reset", "fmi2SetFMUstate"))) + " or " + self.name("fmi2FreeInstance")
                if self.state == "error" else "")
            raise FmiInputError(f"{self.name(call)} is not allowed in the {self.state} state{hint}")

    def setup(self, start_time: float) -> None:
        self.require("fmi2SetupExperiment", "instantiated")
        if not math.isfinite(start_time):
            raise FmiInputError(f"startTime must be finite, got {start_time} s")
        self.time = float(start_time)

    def enter(self) -> None:
        self.require("fmi2EnterInitializationMode", "instantiated")
        self.state = "initialization"

    def check_step(self, current_time: float, step_size: float) -> None:
        """Raise :class:`FmiInputError` unless a step from ``current_time`` over ``step_size`` is valid."""
        self.require("fmi2DoStep", "stepping")
        if not step_size > 0 or not math.isfinite(step_size):
            raise FmiInputError(
                f"communicationStepSize must be positive and finite, got {step_size} s")
        if not self._start_known and math.isfinite(current_time):
            self.time, self._start_known = float(current_time), True
        if not abs(current_time - self.time) <= self._tol * max(1.0, abs(self.time)):
            raise FmiInputError(
                f"currentCommunicationPoint {current_time!r} s is not the FMU's time "
                f"{self.time!r} s ({'FMI 2.0 4.2.2: ' if self.fmi == 2 else ''}it must equal the "
                "end of the previous step)")

    def advance(self, current_time: float, step_size: float) -> None:
        self.time = current_time + step_size

    def terminate(self) -> None:
        self.require("fmi2Terminate", "stepping", "initialization")
        self.state = "terminated"


class RealTable:
    """All variables of one slave in one float64 array (Integer parameters too, as whole numbers).

    Parameters
    ----------
    slave : pythonfmu.Fmi2Slave or pythonfmu3.Fmi3Slave
        The slave to register the variables with. It must register no other variables, so that
        value references equal indices into :attr:`values`.
    variables : sequence of Variable
    fmi : {2, 3}
        FMI version of the slave: 2 registers pythonfmu ``Real``/``Integer``, 3 registers
        pythonfmu3 ``Float64``/``Int32``. The same value references, names, starts and checks.
    """

    def __init__(self, slave, variables, fmi: int = 2):
        if fmi not in (2, 3):
            raise ValueError(f"fmi must be 2 or 3, got {fmi!r}")
        self.fmi = fmi
        real_cls, integer_cls, causalities, variabilities, initials = _pythonfmu_types(fmi)
        self.variables = tuple(variables)
        self.names = tuple(v.name for v in self.variables)
        if len(set(self.names)) != len(self.names):
            raise ValueError("duplicate FMI variable names")
        self.index = {name: i for i, name in enumerate(self.names)}
        self.values = np.array([v.start for v in self.variables], dtype=float)
        self._settable = np.array([v.kind != "output" for v in self.variables], dtype=bool)
        self._parameter = np.array([v.kind == "parameter" for v in self.variables], dtype=bool)
        self._integer = np.array([v.type == "Integer" for v in self.variables], dtype=bool)
        self._cache = {}  # tuple of value references → (index array, checks passed, where)
        for i, var in enumerate(self.variables):
            causality, variability, _ = _KINDS[var.kind]
            if var.type == "Integer":
                kind, getter = integer_cls, (lambda i=i: int(self.values[i]))
                setter = (lambda value, i=i: self.set_integer([i], [value]))
            else:
                kind, getter = real_cls, (lambda i=i: float(self.values[i]))
                setter = (lambda value, i=i: self.set([i], [value]))
            fmi_var = kind(
                var.name,
                causality=getattr(causalities, causality),
                variability=getattr(variabilities, variability),
                initial=None if var.initial is None else getattr(initials, var.initial),
                description=var.description,
                getter=getter,
                setter=setter,
            )
            slave.register_variable(fmi_var, nested=False)
            if fmi_var.value_reference != i:
                raise RuntimeError("RealTable must own every variable of its slave")

    def slice(self, names):
        """Indices of ``names`` as an integer array (for vectorised access by the adapter)."""
        return np.array([self.index[n] for n in names], dtype=np.intp)

    def block(self, names):
        """Indices of ``names`` as a ``slice`` when they are consecutive, else an integer array.

        ``values[block]`` is then a view, and writing it needs no fancy indexing.
        """
        idx = self.slice(names)
        if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
            return slice(int(idx[0]), int(idx[0]) + idx.size)
        return idx

    def _entry(self, vrs):
        """``(index array, set of checks passed, where)`` of a list of value references,
        range-checked; ``where`` indexes :attr:`values` (a slice when the references are
        consecutive, so that moving them needs no fancy indexing, else the index array).

        Cached per pattern (a master repeats the same lists every step); beyond 1024 patterns the
        entry is rebuilt, and rechecked, on every call.
        """
        key = tuple(vrs)
        entry = self._cache.get(key)
        if entry is None:
            idx = np.asarray(vrs, dtype=np.intp).reshape(-1)
            if idx.size and (idx.min() < 0 or idx.max() >= self.values.size):
                bad = idx[(idx < 0) | (idx >= self.values.size)][0]
                raise FmiInputError(
                    f"value reference {bad} does not exist (0..{self.values.size - 1})")
            where = idx
            if idx.size > 1 and idx[-1] - idx[0] == idx.size - 1 and (np.diff(idx) == 1).all():
                where = slice(int(idx[0]), int(idx[-1]) + 1)
            entry = (idx, set(), where)
            if len(self._cache) < 1024:
                self._cache[key] = entry
        return entry

    def _typed_entry(self, vrs, integer):
        """:meth:`_entry`, refusing references of the other FMI type (checked once per pattern)."""
        entry = self._entry(vrs)
        idx, passed = entry[0], entry[1]
        key = "Integer" if integer else "Real"
        if key not in passed:
            wrong = self._integer[idx] != integer
            if wrong.any():
                bad = idx[wrong][0]
                other = "Integer" if self._integer[bad] else "Real"
                article = "an" if other == "Integer" else "a"
                raise FmiInputError(f"{self.names[bad]} is {article} {other} variable, not {key} "
                                    f"(value reference {bad})")
            passed.add(key)
        return entry

    def _settable_indices(self, vrs, allow_parameters, integer=False):
        """``(index array, where)`` of value references that may be set now (checked once per
        pattern)."""
        idx, passed, where = self._typed_entry(vrs, integer)
        if allow_parameters in passed:
            return idx, where
        settable = self._settable[idx]
        if not settable.all():
            bad = idx[~settable][0]
            raise FmiInputError(f"{self.names[bad]} is an output and cannot be set")
        if not allow_parameters:
            fixed = self._parameter[idx]
            if fixed.any():
                bad = idx[fixed][0]
                raise FmiInputError(
                    f"{self.names[bad]} is a fixed parameter and cannot be set after initialization")
        passed.add(allow_parameters)
        return idx, where

    def get(self, vrs):
        """Values of the Real value references ``vrs`` as a list (what pythonfmu's C layer expects)."""
        return self.values[self._typed_entry(vrs, False)[2]].tolist()

    def get_integer(self, vrs):
        """Values of the Integer value references ``vrs`` as a list of int."""
        return [int(v) for v in self.values[self._typed_entry(vrs, True)[2]]]

    def set_integer(self, vrs, values, allow_parameters=True):
        """Set Integer variables (the same checks as :meth:`set`); returns the checked indices."""
        idx, where = self._settable_indices(vrs, allow_parameters, integer=True)
        vals = np.asarray(values, dtype=np.int64).reshape(-1)
        if vals.shape != idx.shape:
            raise FmiInputError(f"{idx.size} value references but {vals.size} values")
        self.values[where] = vals
        return idx

    def set(self, vrs, values, allow_parameters=True):
        """Set values, rejecting non-finite numbers, outputs and (after initialization) parameters.

        Parameters
        ----------
        vrs : sequence of int
            Value references.
        values : sequence of float
        allow_parameters : bool
            False once the slave is initialized: fixed parameters may no longer change.

        Returns
        -------
        ndarray of intp
            The checked indices (the same array object for the same ``vrs``).

        Raises
        ------
        FmiInputError
            Naming the first offending variable.
        """
        idx, where = self._settable_indices(vrs, allow_parameters)
        vals = np.asarray(values, dtype=float).reshape(-1)
        if vals.shape != idx.shape:
            raise FmiInputError(f"{idx.size} value references but {vals.size} values")
        # One reduction instead of an element-wise test in the common, all-finite case.
        if not math.isfinite(vals.sum()):
            finite = np.isfinite(vals)
            if not finite.all():
                bad = idx[~finite][0]
                raise FmiInputError(f"{self.names[bad]} must be finite, got {vals[~finite][0]}")
        self.values[where] = vals
        return idx

    def read_start_values(self, resources) -> bool:
        """Take parameter values from ``resources/start_values.json`` when the FMU has one.

        A tool that gives a copy of the FMU other start values (``trainbridge export-ssp`` does, for
        each component of the system) writes them into the copy's model description and into this
        file, so that the copy starts from them in every host, also in one that sets no start value
        itself (FMI 2.0 §2.2.7: a start value is the FMU's initial value). The file, not the
        description, is read: hosts need not extract ``modelDescription.xml`` (FMPy does not).

        Parameters
        ----------
        resources : str or None
            The ``resources`` folder pythonfmu passes to the slave.

        Returns
        -------
        bool
            True if the file was found and applied.

        Raises
        ------
        FmiInputError
            If the file names a variable that is not a parameter of this FMU.
        """
        path = Path(resources) / START_VALUES_FILE if resources else None
        if path is None or not path.is_file():
            return False
        for name, value in json.loads(path.read_text()).items():
            i = self.index.get(name)
            if i is None or not self._parameter[i]:
                raise FmiInputError(f"{path.name}: {name} is not a parameter of this FMU")
            self.values[i] = float(value)
        return True

    def _unit_definitions(self, extra=()) -> Element:
        """``UnitDefinitions`` of the Real units in use and of the units ``extra`` (the same element
        in FMI 2.0 and 3.0)."""
        units = Element("UnitDefinitions")
        for name in sorted({v.unit for v in self.variables if v.type == "Real"} | set(extra)):
            unit = SubElement(units, "Unit", name=name)
            SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
            for display, factor in DISPLAY_UNITS.get(name, {}).items():
                SubElement(unit, "DisplayUnit", name=display, factor=repr(factor))
        return units

    def _describe_fmi3(self, root: Element, dependencies) -> Element:
        """:meth:`describe` for pythonfmu3's FMI 3.0 tree: typed elements (``Float64``, ``Int32``)
        directly under ``ModelVariables``, and a ``ModelStructure`` keyed by value reference
        (FMI 3.0 §2.4.8; the value reference of a variable is its index into :attr:`values`)."""
        # pythonfmu3 0.3.4 writes canHandleVariableCommunicationStepSize from a stale loop variable
        # (the value of canSerializeFMUState); both adapters handle a step-size change, as their
        # FMI 2.0 descriptions say
        root.find("CoSimulation").set("canHandleVariableCommunicationStepSize", "true")
        for old in root.findall("UnitDefinitions"):
            root.remove(old)
        root.insert(list(root).index(root.find("CoSimulation")) + 1,
                    self._unit_definitions(extra=("s",)))
        model_variables = root.find("ModelVariables")
        elements = list(model_variables)
        if len(elements) != len(self.variables):
            raise RuntimeError("the model description does not list every table variable")
        tags = {"Real": "Float64", "Integer": "Int32"}
        for i, (var, element) in enumerate(zip(self.variables, elements)):
            if (element.get("name") != var.name or element.tag != tags[var.type]
                    or element.get("valueReference") != str(i)):
                raise RuntimeError(f"model description out of order at {var.name}")
            if var.type == "Real":
                element.set("unit", var.unit)
                if var.display_unit is not None:
                    element.set("displayUnit", var.display_unit)
            if var.type == "Integer" and "start" in element.attrib:
                element.set("start", str(int(float(element.get("start")))))
        # FMI 3.0 §2.4.7.4: exactly one independent variable. It is not in the table (its value
        # reference follows the table's), and the FMU serves no value for it: time is the
        # communication point the master passes to fmi3DoStep.
        model_variables.insert(0, Element(
            "Float64", name="time", valueReference=str(len(self.variables)),
            causality="independent", variability="continuous", unit="s",
            description="simulation time [s]"))
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        for i, var in enumerate(self.variables):
            if var.kind == "output":
                deps = sorted(self.index[d] for d in dependencies(var.name))
                SubElement(structure, "Output", valueReference=str(i),
                           dependencies=" ".join(map(str, deps)))
        for i, var in enumerate(self.variables):
            if var.kind == "output" and var.initial in ("approx", "calculated"):
                SubElement(structure, "InitialUnknown", valueReference=str(i))
        return root

    def describe(self, root: Element, dependencies) -> Element:
        """Add units, types, ``initial`` and the ``ModelStructure`` to pythonfmu's model description.

        Parameters
        ----------
        root : xml.etree.ElementTree.Element
            ``fmiModelDescription`` as built by ``pythonfmu.Fmi2Slave.to_xml`` (or by
            ``pythonfmu3.Fmi3Slave.to_xml`` when the table was made with ``fmi=3``).
        dependencies : callable
            ``dependencies(output_name)`` → sequence of the variable names the output depends on
            directly (an empty sequence: no direct feedthrough).

        Returns
        -------
        Element
            ``root``, changed in place.
        """
        if self.fmi == 3:
            return self._describe_fmi3(root, dependencies)
        root.insert(list(root).index(root.find("CoSimulation")) + 1, self._unit_definitions())
        elements = root.find("ModelVariables").findall("ScalarVariable")
        if len(elements) != len(self.variables):
            raise RuntimeError("the model description does not list every table variable")
        for var, element in zip(self.variables, elements):
            typed = element.find(var.type)
            if element.get("name") != var.name or typed is None:
                raise RuntimeError(f"model description out of order at {var.name}")
            if var.type == "Real":
                typed.set("unit", var.unit)
                if var.display_unit is not None:
                    typed.set("displayUnit", var.display_unit)
            if var.type == "Integer" and "start" in typed.attrib:
                typed.set("start", str(int(float(typed.get("start")))))

        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        index = {name: i + 1 for i, name in enumerate(self.names)}  # 1-based, FMI 2.0 §2.2.8
        outputs = [v for v in self.variables if v.kind == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for var in outputs:
                deps = sorted(index[d] for d in dependencies(var.name))
                SubElement(node, "Unknown", index=str(index[var.name]),
                           dependencies=" ".join(map(str, deps)))
        initial_unknowns = [v for v in outputs if v.initial in ("approx", "calculated")]
        if initial_unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for var in initial_unknowns:
                SubElement(node, "Unknown", index=str(index[var.name]))
        return root


class TableAccess:
    """FMI value access of a slave whose variables all live in ``self.table`` (a :class:`RealTable`)
    and whose FMI state is ``self.life`` (a :class:`Lifecycle`); mixed in before ``Fmi2Slave``.

    Integer values go through the table with the same checks as Real ones. The FMUs have no
    Boolean or String variables, so every such reference is refused with :class:`FmiInputError`
    (pythonfmu's defaults would raise ``TypeError``, which becomes ``fmi2Fatal``).
    """

    def parameters_settable(self) -> bool:
        """Fixed parameters may be set in the instantiated state and in initialization mode."""
        return self.life.state in ("instantiated", "initialization")

    def get_integer(self, vrs):
        return self.table.get_integer(vrs)

    def set_integer(self, vrs, values):
        self.table.set_integer(vrs, values, allow_parameters=self.parameters_settable())

    # FMI 3.0 names of the same accessors (pythonfmu3's C layer calls these)
    def get_float64(self, vrs):
        return self.get_real(vrs)

    def set_float64(self, vrs, values):
        self.set_real(vrs, values)

    def get_int32(self, vrs):
        return self.get_integer(vrs)

    def set_int32(self, vrs, values):
        self.set_integer(vrs, values)

    def _none_of(self, kind, vrs):
        first = list(vrs)[:1]
        raise FmiInputError(f"this FMU has no {kind} variables (value reference {first})")

    def get_boolean(self, vrs):
        self._none_of("Boolean", vrs)

    def set_boolean(self, vrs, values):
        self._none_of("Boolean", vrs)

    def get_string(self, vrs):
        self._none_of("String", vrs)

    def set_string(self, vrs, values):
        self._none_of("String", vrs)
