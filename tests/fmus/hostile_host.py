"""A hostile FMI host: one case of raw FMI calls through ctypes, run in a child process.

``python hostile_host.py <fmi version> <unzipped FMU> <model identifier> <guid> <case>`` loads the
FMU's binary with ctypes (no FMPy between the calls and the binary), runs the case and prints one
JSON line ``{"steps": [[call, status], ...], "messages": [[status, text], ...], "result": ...}``
before a normal exit. The parent (``test_hostile_host.py``) asserts the statuses, the messages and
that the process ended with code 0: a crash, an abort at exit or a hang is a failed case.

Each case is a function of a :class:`Host`; :data:`CASES` lists them. The calls are the same for
FMI 2.0 and 3.0 where the standard has the same function (``Host`` translates), so one case
covers every FMU kind.
"""

from __future__ import annotations

import ctypes as C
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
STEP = 1e-3

# ---- FMI 2.0 -----------------------------------------------------------------------------------

LOGGER2 = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)
ALLOC2 = C.CFUNCTYPE(C.c_void_p, C.c_size_t, C.c_size_t)
FREE2 = C.CFUNCTYPE(None, C.c_void_p)
STEPFINISHED2 = C.CFUNCTYPE(None, C.c_void_p, C.c_int)


class Callbacks2(C.Structure):
    _fields_ = [("logger", LOGGER2), ("allocateMemory", ALLOC2), ("freeMemory", FREE2),
                ("stepFinished", STEPFINISHED2), ("componentEnvironment", C.c_void_p)]


LOGGER3 = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)


class Host:
    """Raw calls on one FMU binary; statuses and messages are recorded in order."""

    def __init__(self, fmi: int, root: Path, model_identifier: str, guid: str):
        self.fmi, self.root, self.guid = fmi, root, guid
        folder = "linux64" if fmi == 2 else "x86_64-linux"
        self.lib = C.CDLL(str(root / "binaries" / folder / f"{model_identifier}.so"))
        self.steps: list[list] = []
        self.messages: list[list] = []
        self.libc = C.CDLL(None)
        self.libc.calloc.restype = C.c_void_p
        self.libc.calloc.argtypes = [C.c_size_t, C.c_size_t]
        self.libc.free.argtypes = [C.c_void_p]
        if fmi == 2:
            self._logger = LOGGER2(self._log2)
            self._callbacks = Callbacks2(self._logger, ALLOC2(self.libc.calloc),
                                         FREE2(self.libc.free), STEPFINISHED2(), None)
        else:
            self._logger = LOGGER3(self._log3)

    def _log2(self, env, name, status, category, message):
        self.messages.append([status, (message or b"").decode("utf-8", "replace")])

    def _log3(self, env, status, category, message):
        self.messages.append([status, (message or b"").decode("utf-8", "replace")])

    def _fn(self, name, restype, argtypes):
        f = getattr(self.lib, name)
        f.restype, f.argtypes = restype, argtypes
        return f

    def record(self, call, status):
        self.steps.append([call, int(status)])
        return status

    def real_outputs(self) -> list[int]:
        """Value references of the Real (Float64) outputs, from the model description."""
        root = ET.parse(self.root / "modelDescription.xml").getroot()
        if self.fmi == 2:
            return [int(v.get("valueReference")) for v in root.find("ModelVariables")
                    if v.get("causality") == "output" and v.find("Real") is not None]
        return [int(v.get("valueReference")) for v in root.find("ModelVariables")
                if v.get("causality") == "output" and v.tag == "Float64"]

    # -- lifecycle -----------------------------------------------------------------------------

    def resource_location(self) -> str:
        """The resources folder as FMI wants it: a file URI (2.0) or a path (3.0)."""
        path = (self.root / "resources").resolve()
        return path.as_uri() if self.fmi == 2 else str(path) + "/"

    def instantiate(self, resources: str | None = None, guid: str | None = None):
        resources = self.resource_location() if resources is None else resources
        guid = self.guid if guid is None else guid
        if self.fmi == 2:
            f = self._fn("fmi2Instantiate", C.c_void_p,
                         [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.POINTER(Callbacks2),
                          C.c_int, C.c_int])
            c = f(b"hostile", 1, guid.encode(), resources.encode(), C.byref(self._callbacks), 0, 0)
        else:
            f = self._fn("fmi3InstantiateCoSimulation", C.c_void_p,
                         [C.c_char_p, C.c_char_p, C.c_char_p, C.c_int, C.c_int, C.c_int, C.c_int,
                          C.c_void_p, C.c_size_t, C.c_void_p, LOGGER3, C.c_void_p])
            c = f(b"hostile", guid.encode(), resources.encode(), 0, 0, 0, 0, None, 0, None,
                  self._logger, None)
        self.steps.append(["instantiate", c is not None])
        return c

    def setup(self, c, start: float = 0.0):
        """fmi2SetupExperiment + fmi2EnterInitializationMode, or fmi3EnterInitializationMode."""
        if self.fmi == 2:
            f = self._fn("fmi2SetupExperiment", C.c_int,
                         [C.c_void_p, C.c_int, C.c_double, C.c_double, C.c_int, C.c_double])
            self.record("setupExperiment", f(c, 0, 0.0, start, 0, 0.0))
            f = self._fn("fmi2EnterInitializationMode", C.c_int, [C.c_void_p])
            return self.record("enterInitializationMode", f(c))
        f = self._fn("fmi3EnterInitializationMode", C.c_int,
                     [C.c_void_p, C.c_int, C.c_double, C.c_double, C.c_int, C.c_double])
        return self.record("enterInitializationMode", f(c, 0, 0.0, start, 0, 0.0))

    def call(self, c, name: str):
        """A no-argument function: exitInitializationMode, terminate, reset."""
        f = self._fn(f"fmi{self.fmi}{name[0].upper()}{name[1:]}", C.c_int, [C.c_void_p])
        return self.record(name, f(c))

    def initialize(self, c, start: float = 0.0):
        self.setup(c, start)
        return self.call(c, "exitInitializationMode")

    def do_step(self, c, t: float, h: float = STEP):
        if self.fmi == 2:
            f = self._fn("fmi2DoStep", C.c_int, [C.c_void_p, C.c_double, C.c_double, C.c_int])
            return self.record("doStep", f(c, t, h, 1))
        f = self._fn("fmi3DoStep", C.c_int,
                     [C.c_void_p, C.c_double, C.c_double, C.c_int, C.POINTER(C.c_int),
                      C.POINTER(C.c_int), C.POINTER(C.c_int), C.POINTER(C.c_double)])
        flags = [C.c_int(0) for _ in range(3)]
        last = C.c_double(0.0)
        return self.record("doStep", f(c, t, h, 1, *(C.byref(x) for x in flags), C.byref(last)))

    def get_real(self, c, vrs, null_vr: bool = False):
        n = len(vrs)
        values = (C.c_double * max(n, 1))()
        refs = None if null_vr else (C.c_uint * n)(*vrs)
        if self.fmi == 2:
            f = self._fn("fmi2GetReal", C.c_int, [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p])
            status = f(c, refs, n, values)
        else:
            f = self._fn("fmi3GetFloat64", C.c_int,
                         [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p, C.c_size_t])
            status = f(c, refs, n, values, n)
        self.record("getReal", status)
        return list(values)[:n]

    def set_real(self, c, vrs, vals, null_vr: bool = False):
        n = len(vrs)
        refs = None if null_vr else (C.c_uint * n)(*vrs)
        values = (C.c_double * n)(*vals)
        if self.fmi == 2:
            f = self._fn("fmi2SetReal", C.c_int, [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p])
            return self.record("setReal", f(c, refs, n, values))
        f = self._fn("fmi3SetFloat64", C.c_int,
                     [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p, C.c_size_t])
        return self.record("setReal", f(c, refs, n, values, n))

    def free(self, c):
        f = self._fn(f"fmi{self.fmi}FreeInstance", None, [C.c_void_p])
        f(c)
        self.steps.append(["freeInstance", None])

    # -- FMU state -----------------------------------------------------------------------------

    def _state_name(self, what):
        return {2: {"get": "fmi2GetFMUstate", "set": "fmi2SetFMUstate", "free": "fmi2FreeFMUstate",
                    "size": "fmi2SerializedFMUstateSize", "ser": "fmi2SerializeFMUstate",
                    "de": "fmi2DeSerializeFMUstate"},
                3: {"get": "fmi3GetFMUState", "set": "fmi3SetFMUState", "free": "fmi3FreeFMUState",
                    "size": "fmi3SerializedFMUStateSize", "ser": "fmi3SerializeFMUState",
                    "de": "fmi3DeserializeFMUState"}}[self.fmi][what]

    def get_state(self, c):
        state = C.c_void_p()
        f = self._fn(self._state_name("get"), C.c_int, [C.c_void_p, C.POINTER(C.c_void_p)])
        self.record("getFMUState", f(c, C.byref(state)))
        return state

    def set_state(self, c, state):
        f = self._fn(self._state_name("set"), C.c_int, [C.c_void_p, C.c_void_p])
        return self.record("setFMUState", f(c, state))

    def free_state(self, c, state):
        f = self._fn(self._state_name("free"), C.c_int, [C.c_void_p, C.POINTER(C.c_void_p)])
        return self.record("freeFMUState", f(c, C.byref(state)))

    def serialize(self, c, state) -> bytes:
        size = C.c_size_t()
        f = self._fn(self._state_name("size"), C.c_int, [C.c_void_p, C.c_void_p, C.POINTER(C.c_size_t)])
        self.record("serializedFMUStateSize", f(c, state, C.byref(size)))
        buf = (C.c_char * size.value)()
        f = self._fn(self._state_name("ser"), C.c_int, [C.c_void_p, C.c_void_p, C.c_void_p, C.c_size_t])
        self.record("serializeFMUState", f(c, state, buf, size.value))
        return bytes(buf)

    def deserialize(self, c, data: bytes):
        state = C.c_void_p()
        buf = C.create_string_buffer(data, len(data))
        f = self._fn(self._state_name("de"), C.c_int,
                     [C.c_void_p, C.c_void_p, C.c_size_t, C.POINTER(C.c_void_p)])
        self.record("deserializeFMUState", f(c, buf, len(data), C.byref(state)))
        return state


# ---- the cases ---------------------------------------------------------------------------------

def case_error_path(h: Host):
    """A refused step (wrong communication point), then terminate and free: the error path of
    the exit-corruption reproducer."""
    c = h.instantiate()
    h.initialize(c)
    h.do_step(c, 0.0)
    h.do_step(c, 0.5)  # the FMU is at 0.001
    h.call(c, "terminate")
    h.free(c)


def case_step_from_wrong_point(h: Host):
    """doStep(0.5) at FMU time 0.001, then doStep at the right point still works."""
    c = h.instantiate()
    h.initialize(c)
    h.do_step(c, 0.0)
    h.do_step(c, 0.5)
    h.do_step(c, STEP)
    h.free(c)


def case_step_before_start(h: Host):
    """Start time 5 s, then doStep(0): refused; doStep(5) works."""
    c = h.instantiate()
    h.initialize(c, start=5.0)
    h.do_step(c, 0.0)
    h.do_step(c, 5.0)
    h.free(c)


def case_garbage_state(h: Host):
    """16 garbage bytes to deserialize: an error; the instance still works and frees."""
    c = h.instantiate()
    h.initialize(c)
    h.deserialize(c, bytes(range(1, 17)))
    h.do_step(c, 0.0)
    h.free(c)


def case_state_round_trip(h: Host):
    """Serialize a state, step on, deserialize and restore it: the step is repeated exactly."""
    c = h.instantiate()
    h.initialize(c)
    h.do_step(c, 0.0)
    state = h.get_state(c)
    data = h.serialize(c, state)
    h.do_step(c, STEP)
    vrs = h.real_outputs()
    after = h.get_real(c, vrs)
    restored = h.deserialize(c, data)
    h.set_state(c, restored)
    h.do_step(c, STEP)
    again = h.get_real(c, vrs)
    h.free_state(c, state)
    h.free_state(c, restored)
    h.free(c)
    return {"equal": after == again}


def _resource_case(form):
    def case(h: Host):
        path = (h.root / "resources").resolve()
        location = {"file_slash": f"file:{path}", "file_localhost": f"file://localhost{path}",
                    "file_triple": f"file://{path}", "path": str(path) + "/",
                    "missing": (h.root / "no_such_folder").resolve().as_uri()}[form]
        c = h.instantiate(resources=location)
        if c:
            h.initialize(c)
            h.do_step(c, 0.0)
            h.free(c)
    case.__doc__ = f"Instantiate with the resource location form {form!r}."
    return case


def case_missing_resources_folder(h: Host):
    """The FMU's resources folder deleted before instantiation: NULL with a message."""
    import shutil

    shutil.rmtree(h.root / "resources", ignore_errors=True)
    c = h.instantiate()
    if c:
        h.free(c)


def case_wrong_guid(h: Host):
    """Another FMU's GUID (instantiation token): NULL with a message."""
    c = h.instantiate(guid="{00000000-0000-0000-0000-000000000000}")
    if c:
        h.free(c)


def case_double_free(h: Host):
    c = h.instantiate()
    h.initialize(c)
    h.free(c)
    h.free(c)


def case_call_after_free(h: Host):
    c = h.instantiate()
    h.initialize(c)
    h.free(c)
    h.do_step(c, 0.0)
    h.get_real(c, [0])
    h.call(c, "terminate")


def case_null_value_references(h: Host):
    c = h.instantiate()
    h.initialize(c)
    h.get_real(c, [0, 1, 2], null_vr=True)
    h.set_real(c, [0, 1, 2], [0.0, 0.0, 0.0], null_vr=True)
    h.do_step(c, 0.0)
    h.free(c)


def _variables(h: Host) -> dict[str, tuple[int, str, str]]:
    """``{name: (value reference, causality, type)}`` of an FMI 3.0 model description."""
    root = ET.parse(h.root / "modelDescription.xml").getroot()
    return {v.get("name"): (int(v.get("valueReference")), v.get("causality"), v.tag)
            for v in root.find("ModelVariables")}


def case_fmi3_misuse(h: Host):
    """FMI 3.0 only: every recoverable misuse through raw fmi3 calls, each expected to be
    fmi3Error with a message, with the instance stepping afterwards. Returns the labels of the
    calls in order, the time read through the independent variable, and the two refused
    instantiations (Model Exchange; eventModeUsed)."""
    variables = _variables(h)
    by = {kind: [(n, v) for n, v in variables.items() if v[1] == kind and v[2] == "Float64"]
          for kind in ("parameter", "input", "output", "independent")}
    param, (p_vr, _, _) = by["parameter"][0]
    inp, (in_vr, _, _) = by["input"][0]
    out, (out_vr, _, _) = by["output"][0]
    time_vr = by["independent"][0][1][0]
    ints = [(n, v[0]) for n, v in variables.items() if v[2] == "Int32"]
    labels = []

    def label(text):
        labels.append([text, len(h.steps)])

    def raw(call, restype, argtypes, *args):
        status = h._fn(call, restype, argtypes)(*args)
        h.record(call, status)
        return status

    arr = lambda ctype, values: (ctype * len(values))(*values)  # noqa: E731
    vr_args = [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p, C.c_size_t]
    c = h.instantiate()
    h.setup(c)
    label(f"bad parameter {param}")
    h.set_real(c, [p_vr], [-1.0])
    h.call(c, "exitInitializationMode")
    h.call(c, "reset")
    h.initialize(c)
    label(f"fixed parameter {param} after initialization")
    h.set_real(c, [p_vr], [1.0])
    label(f"non-finite input {inp}")
    h.set_real(c, [in_vr], [float("nan")])
    label(f"output {out} set")
    h.set_real(c, [out_vr], [0.0])
    label("independent variable time set")
    h.set_real(c, [time_vr], [0.0])
    label("unknown value reference 99999")
    h.get_real(c, [99999])
    label(f"{inp} as Float32")
    raw("fmi3GetFloat32", C.c_int, vr_args, c, arr(C.c_uint, [in_vr]), 1, (C.c_float * 1)(), 1)
    label(f"{inp} as Int32")
    raw("fmi3SetInt32", C.c_int, vr_args, c, arr(C.c_uint, [in_vr]), 1, arr(C.c_int32, [0]), 1)
    if ints:
        label(f"{ints[0][0]} as Float64")
        h.get_real(c, [ints[0][1]])
    label("nValues differs from nValueReferences")
    raw("fmi3GetFloat64", C.c_int, vr_args, c, arr(C.c_uint, [in_vr]), 1, (C.c_double * 2)(), 2)
    label("event mode")
    raw("fmi3EnterEventMode", C.c_int, [C.c_void_p], c)
    label("directional derivative")
    raw("fmi3GetDirectionalDerivative", C.c_int, [C.c_void_p] + [C.c_void_p, C.c_size_t] * 4,
        c, arr(C.c_uint, [out_vr]), 1, arr(C.c_uint, [in_vr]), 1, arr(C.c_double, [1.0]), 1,
        (C.c_double * 1)(), 1)
    label("negative step size")
    h.do_step(c, 0.0, -1e-3)
    label("NULL lastSuccessfulTime")
    raw("fmi3DoStep", C.c_int, [C.c_void_p, C.c_double, C.c_double, C.c_int, C.c_void_p,
                                C.c_void_p, C.c_void_p, C.c_void_p],
        c, 0.0, STEP, 1, None, None, None, None)
    label("steps on")
    h.do_step(c, 0.0)
    time = h.get_real(c, [time_vr])[0]
    h.free(c)
    me = h._fn("fmi3InstantiateModelExchange", C.c_void_p,
               [C.c_char_p, C.c_char_p, C.c_char_p, C.c_int, C.c_int, C.c_void_p, LOGGER3])(
        b"me", h.guid.encode(), h.resource_location().encode(), 0, 0, None, h._logger)
    events = h._fn("fmi3InstantiateCoSimulation", C.c_void_p,
                   [C.c_char_p, C.c_char_p, C.c_char_p, C.c_int, C.c_int, C.c_int, C.c_int,
                    C.c_void_p, C.c_size_t, C.c_void_p, LOGGER3, C.c_void_p])(
        b"ev", h.guid.encode(), h.resource_location().encode(), 0, 0, 1, 0, None, 0, None,
        h._logger, None)
    return {"labels": labels, "time": time, "model_exchange": me is not None,
            "event_mode": events is not None}


CASES = {name[len("case_"):]: f for name, f in list(globals().items()) if name.startswith("case_")}
for _form in ("file_slash", "file_localhost", "file_triple", "path", "missing"):
    CASES[f"resources_{_form}"] = _resource_case(_form)


# ---- the parent's side ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FmuKind:
    """One kind of FMU under test: its file, FMI version and what it needs.

    ``needs_resources`` is False for an FMU that runs without its resources folder (the native
    FMUs read only an optional ``start_values.json`` from it). A new kind is one more
    :class:`FmuKind` in :func:`build_kinds`.
    """

    name: str
    fmu: Path
    fmi: int
    needs_resources: bool = True

    def description(self):
        with zipfile.ZipFile(self.fmu) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        cs = root.find("CoSimulation")
        guid = root.get("guid" if self.fmi == 2 else "instantiationToken")
        return cs.get("modelIdentifier"), guid


def build_kinds(out: Path) -> list[FmuKind]:
    """Build every FMU kind into ``out``: pythonfmu FMI 2 and pythonfmu3 FMI 3 (Vehicle, Bridge),
    the native vehicle (FMI 2 and 3) when a C toolchain is there, and the native bridge (FMI 2
    and 3) when a C++ compiler and Eigen are there as well."""
    from fmus.build import build_all
    from fmus.native import NATIVE_VEHICLE_FMU, compiler_available
    from fmus.native_bridge import NATIVE_BRIDGE_FMU, bridge_build_tools_missing
    from fmus.native_fmi3 import build_native_bridge3, build_native_vehicle3

    native = compiler_available() is None and bridge_build_tools_missing() is None
    build_all(out / "fmi2", fmi=2, native=native)
    build_all(out / "fmi3", fmi=3)
    kinds = [FmuKind(f"{name}{fmi}", out / f"fmi{fmi}" / f"{name}.fmu", fmi)
             for fmi in (2, 3) for name in ("Vehicle", "Bridge")]
    if compiler_available() is None:
        if not native:
            from fmus.native import build_native_vehicle

            build_native_vehicle(out / "fmi2", out / "fmi2" / "Vehicle.fmu")
        kinds.append(FmuKind("VehicleNative2", out / "fmi2" / NATIVE_VEHICLE_FMU, 2,
                             needs_resources=False))
        build_native_vehicle3(out / "fmi3", out / "fmi3" / "Vehicle.fmu")
        kinds.append(FmuKind("VehicleNative3", out / "fmi3" / NATIVE_VEHICLE_FMU, 3,
                             needs_resources=False))
    if native:
        kinds.append(FmuKind("BridgeNative2", out / "fmi2" / NATIVE_BRIDGE_FMU, 2,
                             needs_resources=False))
        build_native_bridge3(out / "fmi3", out / "fmi3" / "Bridge.fmu")
        kinds.append(FmuKind("BridgeNative3", out / "fmi3" / NATIVE_BRIDGE_FMU, 3,
                             needs_resources=False))
    return kinds


def run_case(kind: FmuKind, case: str, workdir: Path, timeout: float = 120.0):
    """Run ``case`` on a fresh unzipped copy of ``kind`` in a child process with stdout and
    stderr piped; return ``(exit code, parsed JSON line or None, stderr)``."""
    root = workdir / f"{kind.name}_{case}"
    if root.exists():
        shutil.rmtree(root)
    with zipfile.ZipFile(kind.fmu) as z:
        z.extractall(root)
    model_identifier, guid = kind.description()
    done = subprocess.run([sys.executable, __file__, str(kind.fmi), str(root), model_identifier,
                           guid, case], capture_output=True, text=True, timeout=timeout)
    shutil.rmtree(root, ignore_errors=True)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    return done.returncode, (json.loads(lines[-1]) if lines else None), done.stderr


def main(argv):
    fmi, root, model_identifier, guid, case = argv
    host = Host(int(fmi), Path(root), model_identifier, guid)
    result = CASES[case](host)
    print(json.dumps({"steps": host.steps, "messages": host.messages, "result": result}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
