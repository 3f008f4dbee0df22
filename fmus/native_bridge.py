"""Build the native (C) Bridge FMU, ``BridgeNative.fmu``, from ``fmus/bridge/native/``.

The same scheme as the native vehicle (:mod:`fmus.native`): the pythonfmu ``Bridge.fmu`` is built
first (or given) and its ``modelDescription.xml`` is the source of truth. The native FMU's model
description is a copy in which only the implementation part changes, and ``sources/bridge_vars.h``
is generated from the same variables: names, kinds, types (Real or Integer), start values, the
value references of the parameters, of every contact's inputs and outputs and of the monitors, the
number of contact slots and monitored spans, and the GUID. A variable the C code needs that the
reference lacks stops the build (``KeyError`` naming it).

The span's generalized symmetric eigenproblem is solved once at initialisation by Eigen 3
(header-only, MPL 2.0), the only C++ in the FMU (``eigen_sygv.cpp``). The FMU carries the Eigen
headers it uses in ``sources/Eigen`` so that it rebuilds from its sources alone; at build time they
come from ``TB_EIGEN_INCLUDE`` or the system's ``eigen3`` include directory (Debian
``libeigen3-dev``).
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import native
from .native import (FMI_HEADERS, HERE, SHARED_HEADERS, SHARED_SOURCES, _compile, _reference_xml,
                     c_name, native_source)

logger = logging.getLogger(__name__)

__all__ = ["NATIVE_BRIDGE_FMU", "MODEL_IDENTIFIER", "bridge_build_tools_missing",
           "build_native_bridge", "bridge_vars_header", "eigen_include_dir"]

NATIVE_DIR = HERE / "bridge" / "native"
#: File name of the native bridge FMU in a build directory (beside ``Bridge.fmu``).
NATIVE_BRIDGE_FMU = "BridgeNative.fmu"
MODEL_IDENTIFIER = "BridgeNative"
#: The FMU's sources in compile order: the equations, the layer shared with the native vehicle
#: (fmus/native_fmi), the bridge's own FMI plumbing and the call into Eigen.
C_SOURCES = ("model.c", *SHARED_SOURCES, "fmi2.c", "eigen_sygv.cpp")
C_HEADERS = ("model.h", *SHARED_HEADERS)
#: The Eigen modules ``eigen_sygv.cpp`` includes and the modules they include.
EIGEN_MODULES = ("Core", "Cholesky", "Eigenvalues", "Householder", "Jacobi", "LU", "Geometry",
                 "SVD", "QR")
#: Parameters in the field order of ``BridgeParams`` (model.h), as the C code reads them.
PARAMETERS = ("n_spans", "span_length", "n_elements", "m", "EI_y", "EI_z", "GI_t", "I_0", "rho",
              "E", "damping_ratio", "e", "h4", "n_modes")
CONTACT_INPUTS = ("x", "Fy", "Mx", "Fz", "m", "J")
CONTACT_OUTPUTS = ("y", "roll", "z", "vy", "vroll", "vz", "ay", "aroll", "az")
MONITORS = ("z", "az", "y", "ay", "roll")
_KINDS = {"parameter": 0, "input": 1, "output": 2}


def eigen_include_dir() -> Path | None:
    """The directory holding ``Eigen/Core``: ``$TB_EIGEN_INCLUDE`` or a system location."""
    candidates = [os.environ.get("TB_EIGEN_INCLUDE", ""), "/usr/include/eigen3",
                  "/usr/local/include/eigen3", "/opt/homebrew/include/eigen3"]
    for c in candidates:
        if c and (Path(c) / "Eigen" / "Eigenvalues").is_file():
            return Path(c)
    return None


def bridge_build_tools_missing() -> str | None:
    """Why the native bridge cannot be built here, or ``None`` if it can."""
    missing = native.compiler_available()  # CMake and a C compiler, as the native vehicle
    if missing:
        return missing
    if not any(shutil.which(cxx) for cxx in ("c++", "g++", "clang++")):
        return "no C++ compiler (c++, g++, clang++) was found on PATH (the eigen-solution is Eigen's)"
    if eigen_include_dir() is None:
        return ("the Eigen 3 headers were not found (apt-get install libeigen3-dev, or set "
                "TB_EIGEN_INCLUDE to the directory holding Eigen/)")
    return None


def _variables(root: ET.Element):
    """``(name, value reference, kind, is_integer, start)`` by value reference 0..n-1."""
    rows = []
    for sv in root.find("ModelVariables"):
        typed = sv.find("Real")
        integer = typed is None
        if integer:
            typed = sv.find("Integer")
        if typed is None:
            raise ValueError(f"variable {sv.get('name')} is neither Real nor Integer")
        causality = sv.get("causality", "local")
        if causality not in _KINDS:
            raise ValueError(f"variable {sv.get('name')} has causality {causality!r}")
        rows.append((sv.get("name"), int(sv.get("valueReference")), causality, integer,
                     float(typed.get("start", "0"))))
    rows.sort(key=lambda r: r[1])
    if [r[1] for r in rows] != list(range(len(rows))):
        raise ValueError("the Bridge's value references must be 0..n-1 (one table)")
    return rows


def _guid(root: ET.Element) -> str:
    """A GUID fixed by the interface and the C sources (see :func:`fmus.native._guid`)."""
    digest = hashlib.sha256(b"BridgeNative")
    for part in ("UnitDefinitions", "TypeDefinitions", "ModelVariables", "ModelStructure"):
        element = root.find(part)
        if element is not None:
            digest.update(ET.tostring(element))
    for name in (*C_SOURCES, *C_HEADERS):
        digest.update(native_source(NATIVE_DIR, name).read_bytes())
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=5)) + "}"


def bridge_vars_header(root: ET.Element, guid: str) -> str:
    """Text of ``bridge_vars.h`` for the variables of the pythonfmu Bridge's description."""
    rows = _variables(root)
    vr = {name: ref for name, ref, *_ in rows}
    n_contacts = sum(1 for name in vr if name.startswith("contact[") and name.endswith("].x"))
    n_monitored = sum(1 for name in vr if name.startswith("span[") and name.endswith("].mid.z"))
    if n_contacts < 1:
        raise ValueError("the Bridge has no contact[c].x input")

    def table(ctype, name, values):
        body = ", ".join(str(v) for v in values)
        return [f"static const {ctype} {name} = {{{body}}};"]

    lines = [
        "/* Generated by fmus/native_bridge.py from the pythonfmu Bridge's modelDescription.xml.",
        "   Do not edit: rebuild with `trainbridge build --native`. */",
        "#ifndef TB_BRIDGE_VARS_H", "#define TB_BRIDGE_VARS_H", "",
        f'#define TB_MODEL_GUID "{guid}"', f"#define TB_N_VARS {len(rows)}",
        f"#define TB_N_CONTACTS {n_contacts}", f"#define TB_N_SPANS_MONITORED {max(n_monitored, 1)}",
        "",
    ]
    lines += [f"#define VR_{c_name(name)} {ref}" for name, ref, *_ in rows]
    lines += ["", "static const char *const TB_VAR_NAMES[TB_N_VARS] = {"]
    lines += [f'    "{name}",' for name, *_ in rows]
    lines += ["};", "/* 0 parameter, 1 input, 2 output */"]
    lines += table("unsigned char", "TB_VAR_KIND[TB_N_VARS]", [_KINDS[r[2]] for r in rows])
    lines += table("unsigned char", "TB_VAR_INTEGER[TB_N_VARS]", [int(r[3]) for r in rows])
    lines += table("unsigned char", "TB_VAR_IS_X[TB_N_VARS]",
                   [int(r[0].startswith("contact[") and r[0].endswith("].x")) for r in rows])
    lines += table("double", "TB_VAR_START[TB_N_VARS]", [repr(r[4]) for r in rows])
    lines += table("unsigned", "TB_PARAM_VR[14]", [vr[p] for p in PARAMETERS])
    contacts = range(1, n_contacts + 1)
    lines += ["static const unsigned TB_CONTACT_IN_VR[6][TB_N_CONTACTS] = {"]
    lines += ["    {" + ", ".join(str(vr[f"contact[{c}].{q}"]) for c in contacts) + "},"
              for q in CONTACT_INPUTS]
    lines += ["};", "static const unsigned TB_CONTACT_OUT_VR[9][TB_N_CONTACTS] = {"]
    lines += ["    {" + ", ".join(str(vr[f"contact[{c}].{q}"]) for c in contacts) + "},"
              for q in CONTACT_OUTPUTS]
    lines += ["};", "static const unsigned TB_MONITOR_VR[TB_N_SPANS_MONITORED][5] = {"]
    lines += ["    {" + ", ".join(str(vr[f"span[{s}].mid.{q}"]) for q in MONITORS) + "},"
              for s in range(1, n_monitored + 1)] or ["    {0, 0, 0, 0, 0},"]
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)


def native_model_description(root: ET.Element, guid: str) -> str:
    """The native FMU's ``modelDescription.xml``: ``root`` with the implementation part changed."""
    return native.native_cs_description(
        root, guid, MODEL_IDENTIFIER, C_SOURCES,
        "trainbridge fmus/native_bridge.py (C and Eigen, FMI 2.0; interface of "
        f"{root.get('generationTool', 'the pythonfmu Bridge')})")


def build_description() -> str:
    """``sources/buildDescription.xml`` (FMI 3.0 schema) for tools that rebuild the sources.

    One source file set (FMPy builds the first only): four C99 files and one C++ file, the call
    into Eigen, which a C and C++ toolchain such as CMake's compiles by its extension.
    """
    files = "\n".join(f'      <SourceFile name="{n}"/>' for n in C_SOURCES)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<fmiBuildDescription fmiVersion="3.0">\n'
        f'  <BuildConfiguration modelIdentifier="{MODEL_IDENTIFIER}" '
        'description="C99 (model.c, start_values.c, tb_fmi2.c, fmi2.c) and C++11 '
        '(eigen_sygv.cpp: the span eigen-solution by the bundled header-only Eigen 3, '
        'sources/Eigen, MPL 2.0)">\n'
        '    <SourceFileSet>\n'
        f"{files}\n"
        "    </SourceFileSet>\n"
        '    <Library name="m" description="C maths library"/>\n'
        '    <Library name="stdc++" description="C++ runtime (eigen_sygv.cpp)"/>\n'
        "  </BuildConfiguration>\n"
        "</fmiBuildDescription>\n")


def _copy_eigen(target: Path) -> None:
    """The Eigen modules of :data:`EIGEN_MODULES` and their ``src`` trees, with the licence."""
    source = eigen_include_dir()
    if source is None:
        raise RuntimeError(bridge_build_tools_missing() or "Eigen headers not found")
    eigen = source / "Eigen"
    out = target / "Eigen"
    out.mkdir(parents=True)
    for module in EIGEN_MODULES:
        shutil.copy2(eigen / module, out / module)
        if (eigen / "src" / module).is_dir():
            shutil.copytree(eigen / "src" / module, out / "src" / module)
    for shared in ("misc", "plugins"):
        shutil.copytree(eigen / "src" / shared, out / "src" / shared)
    licence = [p for p in (source / "COPYING.MPL2", Path("/usr/share/doc/libeigen3-dev/copyright"))
               if p.is_file()]
    text = ("Eigen 3 (https://eigen.tuxfamily.org), header-only, Mozilla Public License 2.0 "
            "(https://www.mozilla.org/MPL/2.0/). Unmodified copies of the headers the native "
            "bridge uses.\n")
    (out / "README.trainbridge").write_text(text)
    if licence:
        shutil.copy2(licence[0], out / "COPYING")


def stage_native_bridge(stage: Path, reference_fmu: Path) -> Path:
    """Lay out the unzipped native bridge FMU (without binaries) in ``stage``; return ``stage``."""
    import fmpy

    root = ET.fromstring(_reference_xml(reference_fmu))
    guid = _guid(root)
    sources = stage / "sources"
    sources.mkdir(parents=True)
    for name in (*C_SOURCES, *C_HEADERS):
        shutil.copy2(native_source(NATIVE_DIR, name), sources / name)
    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    for name in FMI_HEADERS:
        shutil.copy2(headers / name, sources / name)
    _copy_eigen(sources)
    (sources / "bridge_vars.h").write_text(bridge_vars_header(root, guid))
    (sources / "buildDescription.xml").write_text(build_description())
    (stage / "modelDescription.xml").write_text(native_model_description(root, guid))
    docs = stage / "documentation"
    docs.mkdir()
    shutil.copy2(NATIVE_DIR / "README.md", docs / "README.md")
    shutil.copy2(HERE / "bridge" / "README.md", docs / "Bridge.md")
    return stage


def build_native_bridge(out_dir: str | Path = ".", reference_fmu: str | Path | None = None, *,
                        sanitize: bool = False, file_name: str = NATIVE_BRIDGE_FMU) -> Path:
    """Compile the native bridge into ``out_dir/BridgeNative.fmu``; return its path.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    reference_fmu : str or Path, optional
        The pythonfmu ``Bridge.fmu`` whose interface (contact slots, monitored spans) the native
        FMU takes; built with the default options into a temporary directory when not given.
    sanitize : bool
        Build with ``-fsanitize=address,undefined`` (debug, for the robustness tests).
    file_name : str
        Name of the FMU file.

    Raises
    ------
    RuntimeError
        No C or C++ compiler, CMake or Eigen (the message says which), or the compilation failed.
    """
    missing = bridge_build_tools_missing()
    if missing:
        raise RuntimeError(f"cannot build the native bridge FMU: {missing}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tb_native_bridge_") as tmp:
        tmp = Path(tmp)
        if reference_fmu is None:
            from .build import build_bridge

            reference_fmu = build_bridge(tmp / "reference")
        stage = stage_native_bridge(tmp / "fmu", Path(reference_fmu))
        build_dir = tmp / "build"
        build_dir.mkdir()
        options = {"CMAKE_C_FLAGS:STRING": "-std=c99 -Wall -Wextra",
                   "CMAKE_CXX_FLAGS:STRING": "-std=c++11 -Wall",
                   "CMAKE_SHARED_LINKER_FLAGS:STRING": "-lm -lpthread"}
        configuration = "Release"
        if sanitize:
            flags = "-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all"
            options = {"CMAKE_C_FLAGS:STRING": f"-std=c99 -g {flags}",
                       "CMAKE_CXX_FLAGS:STRING": f"-std=c++11 -g {flags}",
                       "CMAKE_SHARED_LINKER_FLAGS:STRING": f"{flags} -lm -lpthread"}
            configuration = "Debug"
        _compile(stage, build_dir, configuration, options)
        fmu = out / file_name
        partial = out / f".{file_name}.partial"
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    z.write(path, path.relative_to(stage).as_posix())
        partial.replace(fmu)
    logger.info("built %s", fmu)
    return fmu
