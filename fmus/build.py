"""Build ``Vehicle.fmu`` and ``Bridge.fmu`` with pythonfmu.

Each FMU carries a private copy of the code it needs under a package name no other FMU or host
uses (``tb_vehicle_lib``, ``tb_bridge_lib``): two pythonfmu FMUs in one process share
``sys.modules``, and a host that has imported ``fmus`` must not shadow the bundled kernel. The
layout staged for FMU ``<name>`` is::

    tb_<name>_slave.py              the adapter (class <Name>(Fmi2Slave))
    tb_<name>_lib/__init__.py       fmus/__init__.py
    tb_<name>_lib/errors.py         fmus/errors.py
    tb_<name>_lib/linalg.py         fmus/linalg.py
    tb_<name>_lib/newmark.py        fmus/newmark.py
    tb_<name>_lib/slave_support.py  fmus/slave_support.py
    tb_<name>_lib/<name>/*.py       the kernel modules of fmus/<name>/
    tb_<name>_lib/<name>/build_options.py   build-time options (the bridge's contact count)

Kernels import shared code relatively (``from ..newmark import …``), so the copy works unchanged.

On Linux the FMU's binary (``binaries/linux64/<Name>.so`` for FMI 2.0,
``binaries/x86_64-linux/<Name>.so`` for FMI 3.0) is the FMI guard (``fmi2_guard.c`` or
``fmi3_guard.c``, with their shared part ``fmi_guard.h`` and the standard's headers in
``fmi_headers/``), compiled here with the system C compiler (``$CC`` or ``cc``) in front of
pythonfmu's binary, which moves to ``<Name>_pythonfmu.so`` beside it. The guard fixes pythonfmu's
crash at process exit, returns Error for the errors the slave marks recoverable, checks the GUID,
the resource location, the instance and the arrays of every call, and finds libpython at run time
(see ``fmi_guard.h``). The Windows binary pythonfmu ships has no guard and is left out of the FMU.
A build without a C compiler fails (an unguarded FMU would crash hosts at exit). The FMU is
written to a temporary name beside the target and renamed into place.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHARED_MODULES = ("__init__.py", "errors.py", "linalg.py", "newmark.py", "slave_support.py")
DEFAULT_CONTACTS = 32

logger = logging.getLogger(__name__)


#: The FMI 2 adapter's source text → its FMI 3.0 form (see :func:`fmi3_adapter_source`).
_FMI3_EDITS = (
    ("from pythonfmu import Fmi2Slave", "from pythonfmu3 import Fmi3Slave"),
    ("from pythonfmu.default_experiment import", "from pythonfmu3.default_experiment import"),
    ("\nFMI_VERSION = 2\n", "\nFMI_VERSION = 3\n"),
)


def fmi3_adapter_source(name: str) -> str:
    """The FMI 3.0 adapter of FMU ``name``: ``fmus/<name>/tb_<name>_slave.py`` on pythonfmu3.

    One adapter serves both versions: its class differs only in the base (``Fmi2Slave`` or
    ``Fmi3Slave``) and in ``FMI_VERSION``, which selects the pythonfmu3 variable types in
    :class:`~fmus.slave_support.RealTable`. The base is named in the source text, not chosen at
    import time, because pythonfmu3's binary finds the slave class by a regular expression on the
    line ``class <Name>(... Fmi3Slave ...):`` of the script. Each edit must apply (else
    ``RuntimeError``), so a change to the adapter cannot silently leave an FMI 2 base behind.
    """
    text = (HERE / name / f"tb_{name}_slave.py").read_text()
    for old, new in _FMI3_EDITS:
        if old not in text:
            raise RuntimeError(f"tb_{name}_slave.py lacks {old.strip()!r}: cannot derive FMI 3.0")
        text = text.replace(old, new)
    return text.replace("Fmi2Slave", "Fmi3Slave")


def _stage(name: str, stage: Path, options: dict[str, object], fmi: int = 2) -> Path:
    """Copy the adapter and a private package for FMU ``name`` into ``stage``; return the script."""
    script_name = f"tb_{name}_slave.py"
    source_dir = HERE / name
    lib = stage / f"tb_{name}_lib"
    (lib / name).mkdir(parents=True)
    for module in SHARED_MODULES:
        shutil.copy2(HERE / module, lib / module)
    for module in sorted(source_dir.glob("*.py")):
        if module.name != script_name:
            shutil.copy2(module, lib / name / module.name)
    if options:
        lines = [f"{key} = {value!r}" for key, value in options.items()]
        (lib / name / "build_options.py").write_text(
            '"""Options fixed when this FMU was built (written by fmus/build.py)."""\n'
            + "\n".join(lines)
            + "\n"
        )
    (stage / "README.md").write_text((source_dir / "README.md").read_text())
    script = stage / script_name
    if fmi == 3:
        script.write_text(fmi3_adapter_source(name))
    else:
        shutil.copy2(source_dir / script_name, script)
    return script


def _build_one(name: str, out_dir: Path, options: dict[str, object], handle_state: bool,
               fmi: int = 2) -> Path:
    """Build FMU ``name`` into ``out_dir`` atomically: pythonfmu writes into a temporary folder
    beside the target, the guard and the clean zip are made there, and one rename publishes it
    (a reader never sees a partial FMU, and a failed build leaves the previous one in place)."""
    if fmi == 3:
        from pythonfmu3 import FmuBuilder

        state_option = {"canGetAndSetFMUState": handle_state, "canSerializeFMUState": handle_state}
    else:
        from pythonfmu import FmuBuilder

        state_option = {"canGetAndSetFMUstate": handle_state, "canSerializeFMUstate": handle_state}

    with tempfile.TemporaryDirectory(prefix=f"tb_{name}_") as tmp, \
            tempfile.TemporaryDirectory(prefix=f".{name}.partial.", dir=out_dir) as partial:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script = _stage(name, stage, options, fmi)
        lib = stage / f"tb_{name}_lib"
        docs = Path(tmp) / "documentation"
        docs.mkdir()
        shutil.copy2(HERE / name / "README.md", docs / "README.md")
        # pythonfmu imports the script (and through it the bundled package) to read the model
        # description; drop any cached copy so a rebuild sees the current sources.
        for mod in [m for m in sys.modules if m == script.stem or m.startswith(lib.name)]:
            del sys.modules[mod]
        try:
            built = Path(FmuBuilder.build_FMU(
                script,
                dest=partial,
                project_files=[lib],
                documentation_folder=docs,
                **state_option,
            ))
        finally:
            for mod in [m for m in sys.modules if m == script.stem or m.startswith(lib.name)]:
                del sys.modules[mod]
            if str(stage) in sys.path:
                sys.path.remove(str(stage))
        if sys.platform.startswith("linux"):
            _finish(built, name.capitalize(), fmi)
        fmu = out_dir / built.name
        os.replace(built, fmu)
    logger.info("built %s", fmu)
    return fmu


#: The FMU's Linux and Windows binary folders, by FMI version.
LINUX_BINARIES = {2: "binaries/linux64", 3: "binaries/x86_64-linux"}
WINDOWS_BINARIES = {2: "binaries/win64", 3: "binaries/x86_64-windows"}
GUARD_SOURCES = {2: "fmi2_guard.c", 3: "fmi3_guard.c"}


def _libpython_soname() -> str:
    """The soname of this interpreter's shared libpython (``libpython3.11.so.1.0``), or ``""``
    when Python is linked statically (the guard then needs a host that has libpython)."""
    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    return soname if soname.endswith(".so") or ".so." in soname else ""


def compile_guard(dest: Path, fmi: int, guid: str, soname: str | None = None) -> Path:
    """Compile the FMI guard (``fmi2_guard.c`` or ``fmi3_guard.c`` with ``fmi_guard.h``) into
    ``dest`` for the FMU whose GUID (FMI 3: instantiation token) is ``guid``.

    ``soname`` is the libpython the guard looks for when the host has none (default: this
    interpreter's); no path of this machine is compiled in (see ``fmi_guard.h`` for the search).
    Raises ``RuntimeError`` without a C compiler or when the compilation fails.
    """
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("no C compiler (cc, gcc or $CC) to compile the FMI guard")
    if not re.fullmatch(r"[0-9A-Za-z{}_.:-]*", guid):
        raise ValueError(f"guid {guid!r} has characters the guard cannot carry")
    soname = _libpython_soname() if soname is None else soname
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    command = [compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden",
               "-I", str(HERE / "fmi_headers"), f'-DTB_GUID="{guid}"',
               f'-DTB_LIBPYTHON_SONAME="{soname}"', f'-DTB_PYTHON_VERSION="{version}"',
               "-o", str(dest), str(HERE / GUARD_SOURCES[fmi]), "-ldl", "-lpthread", "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"compiling fmus/{GUARD_SOURCES[fmi]} failed:\n{done.stderr}")
    return dest


def zip_info(name: str, date_time=(1980, 1, 1, 0, 0, 0)) -> zipfile.ZipInfo:
    """A zip entry with Unix file-type bits and mode (0755 for binaries, 0644 otherwise)."""
    info = zipfile.ZipInfo(name, date_time=date_time)
    info.create_system = 3  # Unix: external_attr holds st_mode
    if name.endswith("/"):
        info.external_attr = (0o040755 << 16) | 0x10
    else:
        executable = name.endswith((".so", ".dll", ".dylib"))
        info.external_attr = (0o100755 if executable else 0o100644) << 16
        info.compress_type = zipfile.ZIP_DEFLATED
    return info


def _finish(fmu: Path, model_identifier: str, fmi: int) -> None:
    """Rewrite ``fmu`` in place: the guard in front of pythonfmu's Linux binary, no Windows
    binary, and zip entries with Unix modes.

    The Windows binary is pythonfmu's own, without the guard (none is built for Windows here):
    it would lack the error statuses, the resource and call checks and the exit fix, so it is
    left out rather than shipped as if it behaved the same (the FMU's README says so). Without a C
    compiler the build fails: an FMU without its guard would crash hosts at exit.
    """
    linux = LINUX_BINARIES[fmi]
    binary = f"{linux}/{model_identifier}.so"
    with zipfile.ZipFile(fmu) as src:
        root = ET.fromstring(src.read("modelDescription.xml"))
        guid = root.get("guid" if fmi == 2 else "instantiationToken", "")
        with tempfile.TemporaryDirectory(prefix="tb_guard_") as tmp:
            guard = compile_guard(Path(tmp) / f"{model_identifier}.so", fmi, guid)
            rebuilt = Path(tmp) / fmu.name
            with zipfile.ZipFile(rebuilt, "w") as dst:
                for item in src.infolist():
                    if item.filename.startswith(WINDOWS_BINARIES[fmi] + "/") or item.is_dir():
                        continue
                    data = src.read(item)
                    name = item.filename
                    if name == binary:
                        name = f"{linux}/{model_identifier}_pythonfmu.so"
                    dst.writestr(zip_info(name, item.date_time), data)
                dst.writestr(zip_info(binary), guard.read_bytes())
            shutil.move(str(rebuilt), str(fmu))


def _check_fmi(fmi) -> int:
    if fmi not in (2, 3):
        raise ValueError(f"fmi must be 2 or 3, got {fmi!r}")
    return int(fmi)


def build_vehicle(out_dir: str | Path = ".", fmi: int = 2) -> Path:
    """Build ``Vehicle.fmu`` (FMI version ``fmi``, 2 or 3) into ``out_dir`` and return its path."""
    fmi = _check_fmi(fmi)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return _build_one("vehicle", out, {}, handle_state=True, fmi=fmi)


def build_bridge(out_dir: str | Path = ".", n_contacts: int = DEFAULT_CONTACTS,
                 fmi: int = 2) -> Path:
    """Build ``Bridge.fmu`` with ``n_contacts`` contact slots (FMI version ``fmi``, 2 or 3) into
    ``out_dir``; return its path."""
    fmi = _check_fmi(fmi)
    if int(n_contacts) != n_contacts or n_contacts < 1:
        raise ValueError(f"n_contacts must be a positive integer, got {n_contacts}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return _build_one("bridge", out, {"N_CONTACTS": int(n_contacts)}, handle_state=True, fmi=fmi)


def build_all(out_dir: str | Path = ".", n_contacts: int = DEFAULT_CONTACTS,
              native: bool = False, fmi: int = 2) -> tuple[Path, Path]:
    """Build both FMUs; return ``(vehicle_fmu, bridge_fmu)``.

    With ``native``, also compile ``VehicleNative.fmu`` (the C vehicle, ``fmus/native.py``) and
    ``BridgeNative.fmu`` (the C bridge, ``fmus/native_bridge.py``) from the freshly built
    pythonfmu FMUs' interfaces into the same directory. ``fmi = 3`` builds FMI
    3.0 Co-Simulation FMUs with pythonfmu3 (same variables, units and behaviour), and with
    ``native`` the FMI 3.0 variants of the native FMUs from the same C model code
    (``fmus/native_fmi3.py``).
    """
    fmi = _check_fmi(fmi)
    vehicle = build_vehicle(out_dir, fmi)
    bridge = build_bridge(out_dir, n_contacts, fmi)
    if native and fmi == 3:
        from .native_fmi3 import build_native_bridge3, build_native_vehicle3

        build_native_vehicle3(out_dir, vehicle)
        build_native_bridge3(out_dir, bridge)
    elif native:
        from .native import build_native_vehicle
        from .native_bridge import build_native_bridge

        build_native_vehicle(out_dir, vehicle)
        build_native_bridge(out_dir, bridge)
    return vehicle, bridge
