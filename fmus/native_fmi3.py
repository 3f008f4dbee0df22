"""Build the FMI 3.0 Co-Simulation variants of the native FMUs, ``VehicleNative.fmu`` and
``BridgeNative.fmu``, from the same C model code as the FMI 2.0 ones.

The interface is the pythonfmu3 FMU's: its ``modelDescription.xml`` (FMI 3.0) is copied with only
the implementation part changed (``modelIdentifier``, ``instantiationToken``, generation tool, the
``CoSimulation`` capabilities), so variables, units, descriptions and model structure are those of
the FMI 3.0 pythonfmu FMU. The C code is the FMI 2.0 FMU's: ``fmi3.c`` compiles ``fmi2.c`` into its
own translation unit as static functions and puts the FMI 3.0 functions of ``fmi3_over_fmi2.h``
over them (``fmus/native_fmi/fmi3_over_fmi2.h`` says how each maps). The generated variable header
(``vehicle_vars.h``, ``bridge_vars.h``) is made by the FMI 2.0 builders from an FMI 2.0 view of
the FMI 3.0 variables (same names, value references, causalities and start values; the FMI 3.0
independent variable ``time`` is the one variable past the FMI 2.0 table), so the two versions
cannot drift apart.

The FMU carries ``sources/`` and ``sources/buildDescription.xml`` (FMI 3.0), and is compiled, as
the FMI 2.0 ones, by FMPy's source-FMU build (its CMake project) from those sources.
"""

from __future__ import annotations

import hashlib
import logging
import shutil
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import native, native_bridge
from .build import zip_info

logger = logging.getLogger(__name__)

__all__ = ["build_native_vehicle3", "build_native_bridge3", "fmi2_view",
           "native_model_description3"]

FMI3_SOURCES = ("fmi3.c",)
SHARED_HEADER = "fmi3_over_fmi2.h"
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
_TYPES = {"Float64": "Real", "Int32": "Integer"}


def fmi2_view(root: ET.Element) -> ET.Element:
    """An FMI 2.0 ``ModelVariables`` view of the FMI 3.0 description ``root``: one
    ``ScalarVariable`` with a ``Real`` (Float64) or ``Integer`` (Int32) child per variable, the
    independent variable left out. Raises ``ValueError`` for a type the native FMUs do not have."""
    view = ET.Element("fmiModelDescription", fmiVersion="2.0")
    variables = ET.SubElement(view, "ModelVariables")
    for sv in root.find("ModelVariables"):
        if sv.get("causality") == "independent":
            continue
        if sv.tag not in _TYPES:
            raise ValueError(f"variable {sv.get('name')} is {sv.tag}: the native FMUs have "
                             "Float64 and Int32 variables only")
        scalar = ET.SubElement(variables, "ScalarVariable", name=sv.get("name"),
                               valueReference=sv.get("valueReference"),
                               causality=sv.get("causality", "local"))
        typed = ET.SubElement(scalar, _TYPES[sv.tag])
        if sv.get("start") is not None:
            typed.set("start", sv.get("start"))
    return view


def _check_time(root: ET.Element, n_table: int) -> None:
    """The independent variable must be ``time``, value reference one past the FMI 2.0 table."""
    times = [sv for sv in root.find("ModelVariables") if sv.get("causality") == "independent"]
    if len(times) != 1 or times[0].get("name") != "time" \
            or int(times[0].get("valueReference")) != n_table:
        raise ValueError(f"the FMI 3.0 description must have one independent variable 'time' "
                         f"with value reference {n_table} (one past the table)")


def _token(root: ET.Element, native_dir: Path, names: tuple[str, ...], salt: bytes) -> str:
    """An instantiation token fixed by the interface and every C source the binary compiles."""
    digest = hashlib.sha256(salt)
    for part in ("UnitDefinitions", "TypeDefinitions", "ModelVariables", "ModelStructure"):
        element = root.find(part)
        if element is not None:
            digest.update(ET.tostring(element))
    for name in names:
        digest.update(native.native_source(native_dir, name).read_bytes())
    digest.update((native.SHARED_DIR / SHARED_HEADER).read_bytes())
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=5)) + "}"


def native_model_description3(root: ET.Element, model_identifier: str, token: str,
                              what: str) -> str:
    """The FMI 3.0 native FMU's ``modelDescription.xml``: ``root`` (the pythonfmu3 FMU's) with
    the implementation part changed."""
    root = ET.fromstring(ET.tostring(root))
    if root.get("fmiVersion") != "3.0":
        raise ValueError(f"the reference is FMI {root.get('fmiVersion')}, not 3.0")
    root.set("instantiationToken", token)
    root.set("generationTool", f"trainbridge fmus/native_fmi3.py ({what}, FMI 3.0; interface of "
                               f"{root.get('generationTool', 'the pythonfmu3 FMU')})")
    root.set("description", (root.get("description") or "") + " [native C implementation]")
    cs = root.find("CoSimulation")
    for key in list(cs.attrib):
        del cs.attrib[key]
    for child in list(cs):
        cs.remove(child)
    cs.attrib.update({
        "modelIdentifier": model_identifier,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivative": "false",
        "providesAdjointDerivatives": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false",
    })
    ET.indent(root, space="\t")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def build_description3(model_identifier: str, sources: tuple[str, ...], description: str,
                       libraries: tuple[tuple[str, str], ...]) -> str:
    """``sources/buildDescription.xml`` (FMI 3.0) listing the files the binary compiles (one
    source file set; C99 when it has no C++ file)."""
    files = "\n".join(f'      <SourceFile name="{n}"/>' for n in sources)
    libs = "".join(f'    <Library name="{n}" description="{d}"/>\n' for n, d in libraries)
    language = "" if any(s.endswith(".cpp") for s in sources) else ' language="C99"'
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model_identifier}" '
            f'description="{description}">\n'
            f"    <SourceFileSet{language}>\n"
            f"{files}\n"
            "    </SourceFileSet>\n"
            f"{libs}"
            "  </BuildConfiguration>\n"
            "</fmiBuildDescription>\n")


def _reference_root(reference_fmu: Path) -> ET.Element:
    return ET.fromstring(native._reference_xml(reference_fmu))


def _copy_sources(sources: Path, native_dir: Path, names: tuple[str, ...]) -> None:
    for name in names:
        shutil.copy2(native.native_source(native_dir, name), sources / name)
    shutil.copy2(native.SHARED_DIR / SHARED_HEADER, sources / SHARED_HEADER)
    for name in (*native.FMI_HEADERS, *FMI3_HEADERS):
        shutil.copy2(native.FMI_HEADER_DIR / name, sources / name)


def _zip(stage: Path, out: Path, file_name: str) -> Path:
    fmu = out / file_name
    partial = out / f".{file_name}.partial"
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(stage.rglob("*")):
            if path.is_file():
                info = zip_info(path.relative_to(stage).as_posix())
                info.compress_type = zipfile.ZIP_DEFLATED
                z.writestr(info, path.read_bytes())
    partial.replace(fmu)
    return fmu


def stage_native_vehicle3(stage: Path, reference_fmu: Path) -> Path:
    """Lay out the unzipped FMI 3.0 native vehicle (without binaries) in ``stage``."""
    root = _reference_root(reference_fmu)
    view = fmi2_view(root)
    _check_time(root, len(view.find("ModelVariables")))
    files = (*native.C_SOURCES, *native.C_HEADERS, *FMI3_SOURCES)
    token = _token(root, native.NATIVE_DIR, files, b"VehicleNative FMI 3.0")
    sources = stage / "sources"
    sources.mkdir(parents=True)
    _copy_sources(sources, native.NATIVE_DIR, files)
    (sources / "vehicle_vars.h").write_text(native.vars_header(view, token))
    (sources / "buildDescription.xml").write_text(build_description3(
        native.MODEL_IDENTIFIER, tuple("fmi3.c" if n == "fmi2.c" else n for n in native.C_SOURCES),
        "C99: model.c (the car), start_values.c and tb_fmi2.c (the layer shared with the native "
        "bridge) and fmi3.c (FMI 3.0 over the FMI 2.0 plumbing of fmi2.c, which fmi3.c "
        "includes)", (("m", "C maths library"),)))
    (stage / "modelDescription.xml").write_text(
        native_model_description3(root, native.MODEL_IDENTIFIER, token, "C"))
    docs = stage / "documentation"
    docs.mkdir()
    shutil.copy2(native.NATIVE_DIR / "README.md", docs / "README.md")
    shutil.copy2(native.HERE / "vehicle" / "README.md", docs / "Vehicle.md")
    return stage


def stage_native_bridge3(stage: Path, reference_fmu: Path) -> Path:
    """Lay out the unzipped FMI 3.0 native bridge (without binaries) in ``stage``."""
    nb = native_bridge
    root = _reference_root(reference_fmu)
    view = fmi2_view(root)
    _check_time(root, len(view.find("ModelVariables")))
    files = (*nb.C_SOURCES, *nb.C_HEADERS, *FMI3_SOURCES)
    token = _token(root, nb.NATIVE_DIR, files, b"BridgeNative FMI 3.0")
    sources = stage / "sources"
    sources.mkdir(parents=True)
    _copy_sources(sources, nb.NATIVE_DIR, files)
    nb._copy_eigen(sources)
    (sources / "bridge_vars.h").write_text(nb.bridge_vars_header(view, token))
    compiled = tuple("fmi3.c" if n == "fmi2.c" else n for n in nb.C_SOURCES)
    (sources / "buildDescription.xml").write_text(build_description3(
        nb.MODEL_IDENTIFIER, compiled,
        "C99 (model.c, start_values.c, tb_fmi2.c, fmi3.c: FMI 3.0 over the FMI 2.0 plumbing of "
        "fmi2.c, which fmi3.c includes) and C++11 (eigen_sygv.cpp: the span eigen-solution by "
        "the bundled header-only Eigen 3, sources/Eigen, MPL 2.0)",
        (("m", "C maths library"), ("stdc++", "C++ runtime (eigen_sygv.cpp)"))))
    (stage / "modelDescription.xml").write_text(
        native_model_description3(root, nb.MODEL_IDENTIFIER, token, "C and Eigen"))
    docs = stage / "documentation"
    docs.mkdir()
    shutil.copy2(nb.NATIVE_DIR / "README.md", docs / "README.md")
    shutil.copy2(native.HERE / "bridge" / "README.md", docs / "Bridge.md")
    return stage


def _build(stage_fn, reference_fmu, out_dir, file_name, options, sanitize) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tb_native3_") as tmp:
        tmp = Path(tmp)
        stage = stage_fn(tmp / "fmu", Path(reference_fmu))
        build_dir = tmp / "build"
        build_dir.mkdir()
        configuration = "Release"
        if sanitize:
            flags = "-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all"
            options = {key: (f"{value} -g {flags}" if "FLAGS" in key and "LINKER" not in key
                             else f"{flags} {value}") for key, value in options.items()}
            configuration = "Debug"
        native._compile(stage, build_dir, configuration, options)
        fmu = _zip(stage, out, file_name)
    logger.info("built %s (FMI 3.0)", fmu)
    return fmu


def build_native_vehicle3(out_dir: str | Path, reference_fmu: str | Path, *,
                          sanitize: bool = False,
                          file_name: str = native.NATIVE_VEHICLE_FMU) -> Path:
    """Compile the FMI 3.0 native vehicle into ``out_dir/VehicleNative.fmu``; return its path.

    ``reference_fmu`` is the pythonfmu3 (FMI 3.0) ``Vehicle.fmu`` whose interface it takes.
    Raises ``RuntimeError`` when CMake or a C compiler is missing or the compilation fails.
    """
    missing = native.compiler_available()
    if missing:
        raise RuntimeError(f"cannot build the native vehicle FMU: {missing}")
    options = {"CMAKE_C_FLAGS:STRING": "-std=c99 -Wall -Wextra -fvisibility=hidden",
               "CMAKE_SHARED_LINKER_FLAGS:STRING": "-lm -lpthread"}
    return _build(stage_native_vehicle3, reference_fmu, out_dir, file_name, options, sanitize)


def build_native_bridge3(out_dir: str | Path, reference_fmu: str | Path, *,
                         sanitize: bool = False,
                         file_name: str = native_bridge.NATIVE_BRIDGE_FMU) -> Path:
    """Compile the FMI 3.0 native bridge into ``out_dir/BridgeNative.fmu``; return its path.

    ``reference_fmu`` is the pythonfmu3 (FMI 3.0) ``Bridge.fmu`` whose interface (contact slots,
    monitored spans) it takes. Raises ``RuntimeError`` when a tool (CMake, C or C++ compiler,
    Eigen headers) is missing or the compilation fails.
    """
    missing = native_bridge.bridge_build_tools_missing()
    if missing:
        raise RuntimeError(f"cannot build the native bridge FMU: {missing}")
    options = {"CMAKE_C_FLAGS:STRING": "-std=c99 -Wall -Wextra -fvisibility=hidden",
               "CMAKE_CXX_FLAGS:STRING": "-std=c++11 -Wall -fvisibility=hidden",
               "CMAKE_SHARED_LINKER_FLAGS:STRING": "-lm -lpthread"}
    return _build(stage_native_bridge3, reference_fmu, out_dir, file_name, options, sanitize)
