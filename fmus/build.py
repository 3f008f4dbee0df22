"""Build ``Vehicle.fmu`` and ``Bridge.fmu`` with pythonfmu.

Each FMU carries a private copy of the code it needs under a package name no other FMU or host
uses (``tb_vehicle_lib``, ``tb_bridge_lib``): two pythonfmu FMUs in one process share
``sys.modules``, and a host that has imported ``fmus`` must not shadow the bundled kernel. The
layout staged for FMU ``<name>`` is::

    tb_<name>_slave.py              the adapter (class <Name>(Fmi2Slave))
    tb_<name>_lib/__init__.py       fmus/__init__.py
    tb_<name>_lib/linalg.py         fmus/linalg.py
    tb_<name>_lib/newmark.py        fmus/newmark.py
    tb_<name>_lib/slave_support.py  fmus/slave_support.py
    tb_<name>_lib/<name>/*.py       the kernel modules of fmus/<name>/
    tb_<name>_lib/<name>/build_options.py   build-time options (the bridge's contact count)

Kernels import shared code relatively (``from ..newmark import …``), so the copy works unchanged.

On Linux the FMU's binary ``binaries/linux64/<Name>.so`` is the FMI guard ``fmi2_guard.c``, compiled
here with the system C compiler (``$CC`` or ``cc``), in front of pythonfmu's binary, which moves to
``binaries/linux64/<Name>_pythonfmu.so``: the guard returns ``fmi2Error`` for the errors the slave
marks recoverable and loads libpython into a host that lacks it (see the C file). Without a
compiler the FMU keeps pythonfmu's binary alone (a warning says so): it then reports every error as
``fmi2Fatal`` and needs ``LD_PRELOAD`` of libpython in a non-Python host.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHARED_MODULES = ("__init__.py", "linalg.py", "newmark.py", "slave_support.py")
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
    if fmi == 3:
        from pythonfmu3 import FmuBuilder

        state_option = {"canGetAndSetFMUState": handle_state}
    else:
        from pythonfmu import FmuBuilder

        state_option = {"canGetAndSetFMUstate": handle_state}

    with tempfile.TemporaryDirectory(prefix=f"tb_{name}_") as tmp:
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
            fmu = FmuBuilder.build_FMU(
                script,
                dest=out_dir,
                project_files=[lib],
                documentation_folder=docs,
                **state_option,
            )
        finally:
            for mod in [m for m in sys.modules if m == script.stem or m.startswith(lib.name)]:
                del sys.modules[mod]
            if str(stage) in sys.path:
                sys.path.remove(str(stage))
    if sys.platform.startswith("linux") and fmi == 2:  # the guard speaks FMI 2.0 only
        _add_guard(Path(fmu), name.capitalize())
    logger.info("built %s", fmu)
    return Path(fmu)


def _libpython() -> tuple[str, str]:
    """``(path, soname)`` of the shared libpython of this interpreter (empty strings if none)."""
    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    for folder in (sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LIBPL")):
        if folder and soname and (Path(folder) / soname).exists():
            return str(Path(folder) / soname), soname
    return "", soname if soname.endswith(".so") or ".so." in soname else ""


def _add_guard(fmu: Path, model_identifier: str) -> None:
    """Put the compiled FMI guard in front of pythonfmu's Linux binary inside ``fmu``."""
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        logger.warning("no C compiler: %s keeps pythonfmu's binary alone (errors are fmi2Fatal, "
                       "and a non-Python host needs LD_PRELOAD of libpython)", fmu.name)
        return
    path, soname = _libpython()
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    with tempfile.TemporaryDirectory(prefix="tb_guard_") as tmp:
        guard = Path(tmp) / f"{model_identifier}.so"
        command = [compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden",
                   f'-DTB_LIBPYTHON="{path}"', f'-DTB_LIBPYTHON_SONAME="{soname}"',
                   f'-DTB_PYTHON_VERSION="{version}"', "-o", str(guard), str(HERE / "fmi2_guard.c"),
                   "-ldl"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"compiling fmus/fmi2_guard.c failed:\n{done.stderr}")
        binary = f"binaries/linux64/{model_identifier}.so"
        rebuilt = Path(tmp) / fmu.name
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                data = src.read(item)
                if item.filename == binary:
                    dst.writestr(f"binaries/linux64/{model_identifier}_pythonfmu.so", data)
                else:
                    dst.writestr(item, data)
            dst.write(guard, binary)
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
    3.0 Co-Simulation FMUs with pythonfmu3 (same variables, units and behaviour); the native
    vehicle is FMI 2.0 only, so ``native`` with ``fmi = 3`` is refused.
    """
    fmi = _check_fmi(fmi)
    if native and fmi == 3:
        raise ValueError("the native C vehicle is FMI 2.0 only: build it with fmi = 2")
    vehicle = build_vehicle(out_dir, fmi)
    bridge = build_bridge(out_dir, n_contacts, fmi)
    if native:
        from .native import build_native_vehicle
        from .native_bridge import build_native_bridge

        build_native_vehicle(out_dir, vehicle)
        build_native_bridge(out_dir, bridge)
    return vehicle, bridge
