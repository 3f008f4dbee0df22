"""Build the native (C) Vehicle FMU, ``VehicleNative.fmu``, from ``fmus/vehicle/native/``.

The interface is not written twice. The pythonfmu ``Vehicle.fmu`` is built first (or given), and
its ``modelDescription.xml`` is the source of truth:

* the native FMU's ``modelDescription.xml`` is a copy of it in which only the implementation part
  changes (``modelIdentifier``, ``guid``, ``generationTool``, the ``CoSimulation`` capabilities and
  the ``SourceFiles`` list); variables, units, descriptions, log categories and the model
  structure are copied verbatim;
* ``sources/vehicle_vars.h`` is generated from the same variables: one ``VR_<name>`` macro per
  Real variable (``wheelset[1].Fz`` → ``VR_wheelset_1_Fz``), their names, start values and kinds,
  and the GUID. The C code addresses variables only through these macros, so a renamed or missing
  variable stops the compile instead of drifting.

The FMI headers are the standard's (``fmus/fmi_headers``, FMI 2.0, 2-clause BSD), so
``FMI2_FUNCTION_PREFIX`` works for tools that compile the sources statically. The binary is compiled
by FMPy's source-FMU build (FMPy's CMake project and settings, the system C compiler) from the
``sources/`` the FMU carries, with ``-fvisibility=hidden``: it exports the FMI functions only. FMI
2.0 tools find the files in the ``SourceFiles`` list of ``modelDescription.xml`` (a
``buildDescription.xml`` belongs to FMI 3.0 and is not shipped in this FMI 2.0 FMU).
"""

from __future__ import annotations

import hashlib
import logging
import re
import shutil
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .build import zip_info

logger = logging.getLogger(__name__)

__all__ = ["NATIVE_VEHICLE_FMU", "MODEL_IDENTIFIER", "compiler_available", "build_native_vehicle",
           "vars_header", "native_model_description"]

HERE = Path(__file__).resolve().parent
NATIVE_DIR = HERE / "vehicle" / "native"
#: File name of the native vehicle FMU in a build directory (beside ``Vehicle.fmu``).
NATIVE_VEHICLE_FMU = "VehicleNative.fmu"
MODEL_IDENTIFIER = "VehicleNative"
#: The C layer both native FMUs share: the FMI 2.0 plumbing (registry, logging, instantiation,
#: get/set/step checks, serialized states, the FMI functions alike in both) and start_values.json.
SHARED_DIR = HERE / "native_fmi"
SHARED_SOURCES = ("start_values.c", "tb_fmi2.c")
SHARED_HEADERS = ("start_values.h", "tb_fmi2.h", "tb_fmi2_calls.h")
#: The FMU's C sources, in compile order: the equations (model.c), the shared layer, and the
#: vehicle's own FMI plumbing (fmi2.c).
C_SOURCES = ("model.c", *SHARED_SOURCES, "fmi2.c")
C_HEADERS = ("model.h", *SHARED_HEADERS)
#: The standard's FMI 2.0 headers, vendored in fmus/fmi_headers.
FMI_HEADER_DIR = HERE / "fmi_headers"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_KINDS = {"parameter": 0, "input": 1, "output": 2}


def native_source(native_dir: Path, name: str) -> Path:
    """The file ``name`` of a native FMU's ``sources/``: the FMU's own (in ``native_dir``) or,
    when it has none of that name, the shared layer's (``fmus/native_fmi``)."""
    own = native_dir / name
    return own if own.is_file() else SHARED_DIR / name


def compiler_available() -> str | None:
    """Why the native FMU cannot be built here (no CMake, no C compiler), or ``None`` if it can."""
    if shutil.which("cmake") is None:
        return "cmake was not found on PATH"
    if not any(shutil.which(cc) for cc in ("cc", "gcc", "clang")):
        return "no C compiler (cc, gcc, clang) was found on PATH"
    return None


def c_name(name: str) -> str:
    """The C identifier of an FMI variable name: ``wheelset[1].Fz`` → ``wheelset_1_Fz``."""
    ident = re.sub(r"[^0-9A-Za-z_]", "_", name.replace("]", ""))
    if not re.fullmatch(r"[A-Za-z_][0-9A-Za-z_]*", ident):
        raise ValueError(f"variable {name!r} has no C identifier")
    return ident


def _real_variables(root: ET.Element):
    """``(name, value reference, kind, start)`` of every variable; value references 0..n-1."""
    rows = []
    for sv in root.find("ModelVariables"):
        real = sv.find("Real")
        if real is None:
            raise ValueError(f"variable {sv.get('name')} is not Real: the native vehicle has "
                             "Real variables only")
        causality = sv.get("causality", "local")
        if causality not in _KINDS:
            raise ValueError(f"variable {sv.get('name')} has causality {causality!r}")
        rows.append((sv.get("name"), int(sv.get("valueReference")), causality,
                     float(real.get("start", "0"))))
    vrs = sorted(r[1] for r in rows)
    if vrs != list(range(len(rows))):
        raise ValueError("the Vehicle's value references must be 0..n-1 (one table)")
    return sorted(rows, key=lambda r: r[1])


def _guid(root: ET.Element) -> str:
    """A GUID fixed by the interface (variables, model structure) and the C sources: the same
    sources give the same GUID (the reference's own GUID and build date do not enter)."""
    digest = hashlib.sha256()
    for part in ("UnitDefinitions", "TypeDefinitions", "ModelVariables", "ModelStructure"):
        element = root.find(part)
        if element is not None:
            digest.update(ET.tostring(element))
    for name in (*C_SOURCES, *C_HEADERS):
        digest.update(native_source(NATIVE_DIR, name).read_bytes())
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=5)) + "}"


def vars_header(root: ET.Element, guid: str) -> str:
    """Text of ``vehicle_vars.h`` for the variables of the modelDescription ``root``."""
    rows = _real_variables(root)
    lines = [
        "/* Generated by fmus/native.py from the pythonfmu Vehicle's modelDescription.xml.",
        "   Do not edit: rebuild with `trainbridge build --native`. */",
        "#ifndef TB_VEHICLE_VARS_H", "#define TB_VEHICLE_VARS_H", "",
        f'#define TB_MODEL_GUID "{guid}"', f"#define TB_N_REALS {len(rows)}", "",
    ]
    lines += [f"#define VR_{c_name(name)} {vr}" for name, vr, _, _ in rows]
    lines += ["", "static const char *const TB_REAL_NAMES[TB_N_REALS] = {"]
    lines += [f'    "{name}",' for name, _, _, _ in rows]
    lines += ["};", "", "/* 0 parameter, 1 input, 2 output */",
              "static const unsigned char TB_REAL_KIND[TB_N_REALS] = {"]
    lines += [f"    {_KINDS[kind]}, /* {name} */" for name, _, kind, _ in rows]
    lines += ["};", "", "static const double TB_REAL_START[TB_N_REALS] = {"]
    lines += [f"    {start!r}, /* {name} */" for name, _, _, start in rows]
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)


def native_model_description(root: ET.Element, guid: str) -> str:
    """The native FMU's ``modelDescription.xml``: ``root`` with the implementation part changed."""
    return native_cs_description(root, guid, MODEL_IDENTIFIER, C_SOURCES,
                                 "trainbridge fmus/native.py (C, FMI 2.0; interface of "
                                 f"{root.get('generationTool', 'the pythonfmu Vehicle')})")


def native_cs_description(root: ET.Element, guid: str, model_identifier: str,
                          sources: tuple[str, ...], generation_tool: str) -> str:
    """``root`` (a pythonfmu FMI 2.0 model description) as a native FMU's: ``guid``, the
    ``generation_tool``, and a ``CoSimulation`` element of ``model_identifier`` listing its
    ``sources``; the variables are left as they are (one interface for both builds)."""
    root = ET.fromstring(ET.tostring(root))
    root.set("guid", guid)
    root.set("generationTool", generation_tool)
    root.set("description", (root.get("description") or "") + " [native C implementation]")
    cs = root.find("CoSimulation")
    for key in list(cs.attrib):
        del cs.attrib[key]
    for child in list(cs):
        cs.remove(child)
    cs.attrib.update({
        "modelIdentifier": model_identifier,
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false",
    })
    files = ET.SubElement(cs, "SourceFiles")
    for name in sources:
        ET.SubElement(files, "File", name=name)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _reference_xml(reference_fmu: Path) -> bytes:
    with zipfile.ZipFile(reference_fmu) as z:
        return z.read("modelDescription.xml")


def stage_native_vehicle(stage: Path, reference_fmu: Path) -> Path:
    """Lay out the unzipped native FMU (without binaries) in ``stage``; return ``stage``."""
    xml = _reference_xml(reference_fmu)
    root = ET.fromstring(xml)
    guid = _guid(root)
    sources = stage / "sources"
    sources.mkdir(parents=True)
    for name in (*C_SOURCES, *C_HEADERS):
        shutil.copy2(native_source(NATIVE_DIR, name), sources / name)
    for name in FMI_HEADERS:
        shutil.copy2(FMI_HEADER_DIR / name, sources / name)
    (sources / "vehicle_vars.h").write_text(vars_header(root, guid))
    (stage / "modelDescription.xml").write_text(native_model_description(root, guid))
    docs = stage / "documentation"
    docs.mkdir()
    shutil.copy2(NATIVE_DIR / "README.md", docs / "README.md")
    shutil.copy2(HERE / "vehicle" / "README.md", docs / "Vehicle.md")
    return stage


def _compile(stage: Path, build_dir: Path, configuration: str, options: dict[str, str]) -> None:
    """FMPy's source-FMU build (``fmpy.build.build_platform_binary``: its CMake project and
    settings), with CMake's output captured: logged at debug level, shown when it fails."""
    import fmpy
    from fmpy.build import create_cmake_settings

    create_cmake_settings(stage, build_dir, configuration=configuration, cmake_options=options)
    project = Path(fmpy.__file__).resolve().parent / "c-code"
    cmake = shutil.which("cmake") or "cmake"
    for command in ([cmake, "-S", project.as_posix(), "-B", build_dir.as_posix()],
                    [cmake, "--build", build_dir.as_posix(), "--target", "install", "--config",
                     configuration]):
        done = subprocess.run(command, capture_output=True, text=True)
        logger.debug("%s\n%s%s", " ".join(command), done.stdout, done.stderr)
        if done.returncode != 0:
            raise RuntimeError(f"compiling the native vehicle FMU failed ({' '.join(command)} "
                               f"exited with {done.returncode}):\n"
                               f"{(done.stdout + done.stderr)[-3000:]}")


def build_native_vehicle(out_dir: str | Path = ".", reference_fmu: str | Path | None = None, *,
                         sanitize: bool = False, file_name: str = NATIVE_VEHICLE_FMU) -> Path:
    """Compile the native vehicle into ``out_dir/VehicleNative.fmu``; return its path.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    reference_fmu : str or Path, optional
        The pythonfmu ``Vehicle.fmu`` whose interface the native FMU takes; built into a
        temporary directory when not given.
    sanitize : bool
        Build with ``-fsanitize=address,undefined`` (debug, for the robustness tests; the host
        process must then preload ``libasan``).
    file_name : str
        Name of the FMU file.

    Raises
    ------
    RuntimeError
        No C compiler or CMake (the message says which), or the compilation failed.
    """
    missing = compiler_available()
    if missing:
        raise RuntimeError(f"cannot build the native vehicle FMU: {missing}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tb_native_") as tmp:
        tmp = Path(tmp)
        if reference_fmu is None:
            from .build import build_vehicle

            reference_fmu = build_vehicle(tmp / "reference")
        stage = stage_native_vehicle(tmp / "fmu", Path(reference_fmu))
        build_dir = tmp / "build"
        build_dir.mkdir()
        options = {"CMAKE_C_FLAGS:STRING": "-std=c99 -Wall -Wextra -fvisibility=hidden",
                   "CMAKE_SHARED_LINKER_FLAGS:STRING": "-lm -lpthread"}
        configuration = "Release"
        if sanitize:
            flags = "-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all"
            options = {"CMAKE_C_FLAGS:STRING": f"-std=c99 -g -fvisibility=hidden {flags}",
                       "CMAKE_SHARED_LINKER_FLAGS:STRING": f"{flags} -lm -lpthread"}
            configuration = "Debug"
        _compile(stage, build_dir, configuration, options)
        fmu = out / file_name
        partial = out / f".{file_name}.partial"
        with zipfile.ZipFile(partial, "w") as z:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    z.writestr(zip_info(path.relative_to(stage).as_posix()), path.read_bytes())
        partial.replace(fmu)
    logger.info("built %s", fmu)
    return fmu
