"""The FMI layer: one thin wrapper over FMPy's low-level ``FMU2Slave`` (:class:`Slave`), and its
FMI 3.0 counterpart over ``FMU3Slave`` (:class:`Slave3`, same contract; :meth:`FmuArchive.instantiate`
picks it by the FMU's ``fmiVersion``).

This is the only module of the master that speaks FMI. Everything above it works with
:class:`Slave` (an instance: initialise, step, reset, save/restore state) and :class:`Port`
(a fixed list of Real variables moved with one ``fmi2SetReal``/``fmi2GetReal`` call through
preallocated arrays, no allocation per step). Every FMI status goes through :func:`_check`, which
raises :class:`FmiError` carrying the instance name, the simulation time and the call.

An archive is extracted once (:class:`FmuArchive`) and instantiated any number of times from the
same directory. pythonfmu's ``fmi2Reset`` re-creates the Python slave object, so
:meth:`Slave.initialize` sets every parameter again after a reset.
"""

from __future__ import annotations

import collections
import ctypes
import logging
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["FmiError", "NonFiniteValueError", "FmuArchive", "Slave", "Slave3", "Port"]

_STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
_FMI2_WARNING = 1


class FmiError(RuntimeError):
    """An FMI call failed, or an instance produced an unusable value.

    Attributes
    ----------
    instance : str
        Instance name (``"car3"``, ``"bridge"``).
    time : float
        Simulation time of the failing call [s].
    call : str
        The FMI function (``"fmi2DoStep"``) or, for bad values, ``"fmi2GetReal"``.
    variable : str or None
        The variable concerned, where one is.
    """

    def __init__(self, instance: str, time: float, call: str, message: str,
                 variable: str | None = None):
        where = f"{instance} at t = {time:.6g} s, {call}"
        if variable is not None:
            where += f", variable {variable}"
        super().__init__(f"{where}: {message}")
        self.instance = instance
        self.time = time
        self.call = call
        self.variable = variable


class NonFiniteValueError(FmiError):
    """An FMU returned NaN or infinity (or the master was about to hand one over)."""


class FmuArchive:
    """An FMU extracted once, from which instances are made.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    unzip_dir : str or Path, optional
        Where to extract; a private temporary directory by default (removed by :meth:`close`).
    """

    def __init__(self, path: str | Path, unzip_dir: str | Path | None = None):
        from fmpy import extract, read_model_description

        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"FMU not found: {self.path}")
        self.model_description = read_model_description(str(self.path))
        if self.model_description.coSimulation is None:
            raise ValueError(f"{self.path.name} does not support co-simulation")
        self._owns_dir = unzip_dir is None
        target = tempfile.mkdtemp(prefix=f"tb_{self.path.stem}_") if unzip_dir is None \
            else str(unzip_dir)
        self.unzip_dir = Path(extract(str(self.path), unzipdir=target))
        self.value_references = {v.name: v.valueReference
                                 for v in self.model_description.modelVariables}
        self.causality = {v.name: v.causality for v in self.model_description.modelVariables}
        self.types = {v.name: v.type for v in self.model_description.modelVariables}
        self.model_identifier = self.model_description.coSimulation.modelIdentifier
        self.can_get_set_state = bool(self.model_description.coSimulation.canGetAndSetFMUstate)
        self.fmi_version = int(str(self.model_description.fmiVersion).split(".")[0])
        self.guid = (self.model_description.instantiationToken if self.fmi_version == 3
                     else self.model_description.guid)

    def vr(self, name: str) -> int:
        """Value reference of the variable ``name`` (``KeyError`` naming it when absent)."""
        try:
            return self.value_references[name]
        except KeyError:
            raise KeyError(f"{self.path.name} has no variable {name!r}") from None

    def instantiate(self, instance_name: str) -> "Slave":
        """A new instance named ``instance_name`` (a :class:`Slave3` for an FMI 3.0 FMU)."""
        if self.fmi_version == 3:
            return Slave3(self, instance_name)
        return Slave(self, instance_name)

    def close(self) -> None:
        """Remove the extraction directory if this archive created it."""
        if self._owns_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)


class Port:
    """A fixed list of Real variables of one slave, moved with one FMI call.

    Parameters
    ----------
    slave : Slave
    names : sequence of str, shape (n,)
        FMI variable names.
    buffer : ndarray, shape (n,), optional
        A C-contiguous float64 array (possibly a view into a larger block) that holds the values;
        allocated if not given. ``values`` is this array: write to it before :meth:`Slave.set`,
        read it after :meth:`Slave.get`.
    """

    def __init__(self, slave: "Slave", names: Sequence[str], buffer: np.ndarray | None = None):
        self.slave = slave
        self.names = tuple(names)
        n = len(self.names)
        if n == 0:
            raise ValueError("a port needs at least one variable")
        self.n = n
        self.vrs = (ctypes.c_uint * n)(*[slave.archive.vr(name) for name in self.names])
        if buffer is None:
            buffer = np.zeros(n)
        if buffer.shape != (n,) or buffer.dtype != np.float64 or not buffer.flags.c_contiguous:
            raise ValueError(f"buffer must be a C-contiguous float64 array of shape ({n},)")
        self.values = buffer
        self._ptr = buffer.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        #: The arguments of the slave's get and set calls, converted once (the per-step path
        #: passes them to untyped function pointers: no conversion, no object per call).
        self.call_args = slave.port_call_args(self)

    def check_finite(self, time: float) -> None:
        """Raise :class:`NonFiniteValueError` naming the first non-finite value of the port."""
        if not np.isfinite(self.values).all():
            i = int(np.flatnonzero(~np.isfinite(self.values))[0])
            raise NonFiniteValueError(self.slave.name, time, "fmi2GetReal",
                                      f"value is {self.values[i]}", variable=self.names[i])


def untyped(function) -> ctypes._CFuncPtr:
    """The C function behind an FMPy function object, as a pointer without argument types and
    returning ``int`` (an FMI status): called with arguments already converted to ctypes
    objects, ctypes passes them as they are, which costs about half of a typed call."""
    return ctypes.CFUNCTYPE(ctypes.c_int)(ctypes.cast(function, ctypes.c_void_p).value)


class Slave:
    """One FMU instance (FMI 2.0 co-simulation) driven through FMPy's low-level API.

    Parameters
    ----------
    archive : FmuArchive
    name : str
        Instance name used in every error message.
    """

    #: Prefix of the FMI calls named in errors, and the FMI type name of integer variables.
    FMI = "fmi2"
    INTEGER_TYPE = "Integer"


    def __init__(self, archive: FmuArchive, name: str):
        from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE, free)

        self.archive = archive
        self.name = name
        self.time = 0.0
        self._messages: collections.deque = collections.deque(maxlen=8)
        # The instance's own logger callbacks, kept alive with it. FMPy's default callbacks go
        # through one process-wide proxy that the last simulate_fmu(logger=...) repoints at its own,
        # later freed, callback: an FMU logging an error through them can then crash the process.
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._fmu = FMU2Slave(guid=archive.model_description.guid,
                              unzipDirectory=str(archive.unzip_dir),
                              modelIdentifier=archive.model_identifier,
                              instanceName=name)
        functions = self._fmu._functions
        self._set_real = untyped(functions["fmi2SetReal"])
        self._set_integer = functions["fmi2SetInteger"]
        self._get_real = untyped(functions["fmi2GetReal"])
        self._do_step = functions["fmi2DoStep"]
        self._fmu.instantiate(callbacks=self._callbacks)
        self.component = self._fmu.component
        self._component_arg = ctypes.c_void_p(self.component)
        self._initialized = False
        self._states: list = []

    # -- status -------------------------------------------------------------------------------

    def _log(self, env, instance, status, category, message) -> None:
        """The FMU's log messages: to :mod:`logging`, and the last few kept for :class:`FmiError`.

        The project's FMUs pass the text as the format (``%`` doubled), so it needs no formatting.
        """
        text = (message or b"").decode("utf-8", errors="replace").replace("%%", "%")
        if status > _FMI2_WARNING:
            self._messages.append(text.rsplit("\n", 1)[-1])
        logger.log(logging.WARNING if status >= _FMI2_WARNING else logging.DEBUG,
                   "%s (%s): %s", self.name, _STATUS_NAMES.get(status, status), text)

    def _check(self, status: int, call: str) -> None:
        """The one place FMI statuses are judged: above Warning raises :class:`FmiError`."""
        if status > _FMI2_WARNING:
            said = f" ({'; '.join(self._messages)})" if self._messages else ""
            self._messages.clear()
            raise FmiError(self.name, self.time, call,
                           f"returned {_STATUS_NAMES.get(status, status)}{said}")

    def _guard(self, call: str, function, *args):
        """Call an FMPy method and translate its status exception into :class:`FmiError`."""
        from fmpy.fmi1 import FMICallException

        try:
            return function(*args)
        except FMICallException as exc:
            self._check(int(getattr(exc, "status", 3)) or 3, call)
            raise

    # -- life cycle ---------------------------------------------------------------------------

    def port(self, names: Sequence[str], buffer: np.ndarray | None = None) -> Port:
        """A :class:`Port` over ``names`` (see there)."""
        return Port(self, names, buffer)

    def port_call_args(self, port: Port) -> tuple:
        """``fmi2GetReal``/``fmi2SetReal``'s arguments for ``port``, as ctypes objects."""
        return (self._component_arg, ctypes.cast(port.vrs, ctypes.c_void_p),
                ctypes.c_size_t(port.n), ctypes.cast(port._ptr, ctypes.c_void_p))

    def initialize(self, parameters: Mapping[str, float], start_time: float = 0.0,
                   inputs: Sequence[Port] = ()) -> None:
        """Set parameters, then run the FMI initialisation (setup, enter/exit initialisation).

        Parameters
        ----------
        parameters : mapping of str to float
            Parameters by FMI name (set in the *instantiated* state, as FMI 2.0 §4.2.4); those
            the FMU declares Integer go through ``fmi2SetInteger`` (their values must be whole).
        start_time : float
            ``t0`` [s].
        inputs : sequence of Port
            Ports whose current values are set during initialisation mode.
        """
        self.time = float(start_time)
        integers = [n for n in parameters if self.archive.types.get(n) == self.INTEGER_TYPE]
        if integers:
            self.set_integers({n: parameters[n] for n in integers})
        names = [n for n in parameters if n not in integers]
        if names:
            port = Port(self, names, np.array([float(parameters[n]) for n in names]))
            self.set(port)
        self._enter_initialization()
        for p in inputs:
            self.set(p)
        self._guard(f"{self.FMI}ExitInitializationMode", self._fmu.exitInitializationMode)
        self._initialized = True

    def _enter_initialization(self) -> None:
        """FMI 2.0: set up the experiment at ``self.time``, then enter initialisation mode."""
        self._guard("fmi2SetupExperiment", self._fmu.setupExperiment, None, self.time)
        self._guard("fmi2EnterInitializationMode", self._fmu.enterInitializationMode)

    def reset(self) -> None:
        """``fmi2Reset``/``fmi3Reset``: back to the instantiated state; call :meth:`initialize`
        again."""
        self.free_states()
        self._guard(f"{self.FMI}Reset", self._fmu.reset)
        self.time = 0.0
        self._initialized = False

    def terminate(self) -> None:
        self.free_states()
        if self._initialized:
            self._guard(f"{self.FMI}Terminate", self._fmu.terminate)
            self._initialized = False

    def free(self) -> None:
        """Free the instance (``fmi2FreeInstance``, allowed in every state).

        No ``fmi2Terminate`` first: pythonfmu 0.7's ``Terminate`` has crashed the process
        (a freed slave object in ``PySlaveInstance::Terminate``) after a run that failed
        part-way, and freeing does not need it.
        """
        self.free_states()
        self._fmu.fmi2FreeInstance(self.component)
        self._initialized = False

    # -- per step -----------------------------------------------------------------------------

    def set(self, port: Port) -> None:
        """Write ``port.values`` to the FMU (one ``fmi2SetReal``)."""
        status = self._set_real(*port.call_args)
        if status:  # OK is 0: judged by _check only when it is not (the per-step path)
            self._check(status, "fmi2SetReal")

    def set_integers(self, values: Mapping[str, float]) -> None:
        """Set Integer variables by name (one ``fmi2SetInteger``); each value must be whole."""
        names = list(values)
        ints = []
        for name in names:
            value = float(values[name])
            if not value.is_integer():
                raise FmiError(self.name, self.time, "fmi2SetInteger",
                               f"value {value} is not a whole number", variable=name)
            ints.append(int(value))
        vrs = (ctypes.c_uint * len(names))(*[self.archive.vr(n) for n in names])
        buffer = (ctypes.c_int * len(names))(*ints)
        self._check(self._set_integer(self.component, vrs, len(names), buffer), "fmi2SetInteger")

    def get(self, port: Port) -> None:
        """Read the FMU's values into ``port.values`` (one ``fmi2GetReal``)."""
        status = self._get_real(*port.call_args)
        if status:
            self._check(status, "fmi2GetReal")

    def do_step(self, t: float, h: float, rollback_possible: bool = False) -> None:
        """``fmi2DoStep`` from ``t`` over ``h``; ``self.time`` becomes the step's start time."""
        self.time = t
        status = self._do_step(self._component_arg, t, h, 0 if rollback_possible else 1)
        if status:
            self._check(status, "fmi2DoStep")

    # -- state (rollback) ---------------------------------------------------------------------

    #: The FMI state calls of this version: (FMI function, FMPy method) for get, set and free,
    #: and the capability flag that allows them. One implementation below serves both versions.
    _STATE_CALLS = (("fmi2GetFMUstate", "getFMUstate"), ("fmi2SetFMUstate", "setFMUstate"),
                    ("fmi2FreeFMUstate", "freeFMUstate"))
    _STATE_FLAG = "canGetAndSetFMUstate"

    def save_state(self):
        """``fmi2GetFMUstate`` (``fmi3GetFMUState``): a handle to the current state (freed by
        :meth:`free_states`)."""
        call, method = self._STATE_CALLS[0]
        if not self.archive.can_get_set_state:
            raise FmiError(self.name, self.time, call,
                           f"the FMU cannot save its state ({self._STATE_FLAG} is false)")
        state = self._guard(call, getattr(self._fmu, method))
        self._states.append(state)
        return state

    def restore_state(self, state, time: float) -> None:
        """``fmi2SetFMUstate`` (``fmi3SetFMUState``): roll back to ``state`` (taken at ``time``)."""
        call, method = self._STATE_CALLS[1]
        self._guard(call, getattr(self._fmu, method), state)
        self.time = time

    def free_states(self) -> None:
        """``fmi2FreeFMUstate`` (``fmi3FreeFMUState``) on every saved state."""
        call, method = self._STATE_CALLS[2]
        while self._states:
            state = self._states.pop()
            self._guard(call, getattr(self._fmu, method), state)


class Slave3(Slave):
    """One FMI 3.0 Co-Simulation instance through FMPy's ``FMU3Slave``: the :class:`Slave` contract.

    The same ports (value references are ``fmi3ValueReference``, ``unsigned int`` as in FMI 2.0),
    the same single status check (:meth:`Slave._check`, FMI 3.0 keeps the status codes 0-4) and
    the same typed errors; the calls are named ``fmi3...``. Real variables are ``Float64`` and
    Integer ones ``Int32``. FMI 3.0 has no ``fmi3SetupExperiment``: the start time goes with
    ``fmi3EnterInitializationMode``, and co-simulation enters step mode at its exit.
    """

    FMI = "fmi3"
    INTEGER_TYPE = "Int32"


    def __init__(self, archive: FmuArchive, name: str):
        from fmpy.fmi3 import FMU3Slave

        self.archive = archive
        self.name = name
        self.time = 0.0
        self._messages = collections.deque(maxlen=8)
        self._fmu = FMU3Slave(guid=archive.guid, unzipDirectory=str(archive.unzip_dir),
                              modelIdentifier=archive.model_identifier, instanceName=name)
        functions = self._fmu._functions
        self._set_real = untyped(functions["fmi3SetFloat64"])
        self._set_integer = functions["fmi3SetInt32"]
        self._get_real = untyped(functions["fmi3GetFloat64"])
        self._do_step3 = functions["fmi3DoStep"]
        self._fmu.instantiate(logMessage=self._log3)
        self.component = self._fmu.component
        self._component_arg = ctypes.c_void_p(self.component)
        self._initialized = False
        self._states: list = []
        # doStep's output flags, allocated once
        self._event = ctypes.c_bool()
        self._terminate_flag = ctypes.c_bool()
        self._early = ctypes.c_bool()
        self._last_time = ctypes.c_double()
        self._flag_refs = (ctypes.byref(self._event), ctypes.byref(self._terminate_flag),
                           ctypes.byref(self._early), ctypes.byref(self._last_time))

    def _log3(self, env, status, category, message) -> None:
        """FMI 3.0 logger callback (no instance argument): as :meth:`Slave._log`."""
        self._log(env, None, status, category, message)

    def _enter_initialization(self) -> None:
        """FMI 3.0 has no setup call: the start time goes with entering initialisation mode
        (parameters are set while instantiated, as in :meth:`Slave.initialize`)."""
        self._guard("fmi3EnterInitializationMode", self._fmu.enterInitializationMode,
                    None, self.time)

    def free(self) -> None:
        """Free the instance (``fmi3FreeInstance``, allowed in every state)."""
        self.free_states()
        self._fmu.fmi3FreeInstance(self.component)
        self._initialized = False

    def port_call_args(self, port: Port) -> tuple:
        """``fmi3GetFloat64``/``fmi3SetFloat64``'s arguments for ``port`` (nValues = n)."""
        return (*super().port_call_args(port), ctypes.c_size_t(port.n))

    def set(self, port: Port) -> None:
        """Write ``port.values`` to the FMU (one ``fmi3SetFloat64``)."""
        status = self._set_real(*port.call_args)
        if status:
            self._check(status, "fmi3SetFloat64")

    def set_integers(self, values: Mapping[str, float]) -> None:
        """Set Int32 variables by name (one ``fmi3SetInt32``); each value must be whole."""
        names = list(values)
        ints = []
        for name in names:
            value = float(values[name])
            if not value.is_integer():
                raise FmiError(self.name, self.time, "fmi3SetInt32",
                               f"value {value} is not a whole number", variable=name)
            ints.append(int(value))
        vrs = (ctypes.c_uint * len(names))(*[self.archive.vr(n) for n in names])
        buffer = (ctypes.c_int32 * len(names))(*ints)
        self._check(self._set_integer(self.component, vrs, len(names), buffer, len(names)),
                    "fmi3SetInt32")

    def get(self, port: Port) -> None:
        """Read the FMU's values into ``port.values`` (one ``fmi3GetFloat64``)."""
        status = self._get_real(*port.call_args)
        if status:
            self._check(status, "fmi3GetFloat64")

    def do_step(self, t: float, h: float, rollback_possible: bool = False) -> None:
        """``fmi3DoStep`` from ``t`` over ``h``; ``self.time`` becomes the step's start time."""
        self.time = t
        status = self._do_step3(self._component_arg, t, h, not rollback_possible,
                                *self._flag_refs)
        if status:
            self._check(status, "fmi3DoStep")

    _STATE_CALLS = (("fmi3GetFMUState", "getFMUState"), ("fmi3SetFMUState", "setFMUState"),
                    ("fmi3FreeFMUState", "freeFMUState"))
    _STATE_FLAG = "canGetAndSetFMUState"
