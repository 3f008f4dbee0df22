"""The FMU build cache: ``Vehicle.fmu``, ``Bridge.fmu`` (and ``VehicleNative.fmu`` where a C
toolchain is found) built once per version of the ``fmus/`` sources.

An entry is keyed by a hash of every ``.py``, ``.md``, ``.c`` and ``.h`` file under ``fmus/`` and
the contact count, so worktrees or installations with different sources never share FMUs. The
root is ``$TRAINBRIDGE_CACHE``, else ``$XDG_CACHE_HOME/trainbridge``, else
``~/.cache/trainbridge``. An entry is built in a temporary folder and renamed into place, so
concurrent processes never see half an entry; a damaged cached FMU is rebuilt, not used.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

logger = logging.getLogger(__name__)

__all__ = ["cache_dir", "cached_fmus", "fmu_problem", "fmi_version_of", "fmu_provenance"]


def cache_dir() -> Path:
    """Root of the FMU build cache."""
    if os.environ.get("TRAINBRIDGE_CACHE"):
        return Path(os.environ["TRAINBRIDGE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
    return Path(base) / "trainbridge"


def _sources_hash(n_contacts: int) -> str:
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256(f"n_contacts={n_contacts}\n".encode())
    for path in sorted(root.rglob("*")):
        if path.suffix in (".py", ".md", ".c", ".cpp", ".h") and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def fmu_problem(path: Path) -> str:
    """Why ``path`` is not a usable FMU archive ("truncated", "corrupt", ...), or ``""``."""
    try:
        with zipfile.ZipFile(path) as z:
            if "modelDescription.xml" not in z.namelist():
                return "not an FMU (it has no modelDescription.xml)"
            bad = z.testzip()
    except zipfile.BadZipFile:
        return "truncated or corrupt (not a zip archive)"
    except (OSError, EOFError) as exc:
        return f"unreadable ({exc})"
    return f"corrupt (member {bad} fails its CRC)" if bad else ""


def fmi_version_of(path: Path) -> str:
    """``fmiVersion`` of the FMU archive ``path`` ("2.0", "3.0", ...)."""
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml")).get("fmiVersion", "")


def fmu_provenance(paths) -> list[dict]:
    """What identifies each FMU that runs: path, sha256, and its model description's stamps.

    Parameters
    ----------
    paths : iterable of Path
        The ``.fmu`` archives.

    Returns
    -------
    list of dict
        Per FMU: ``name``, ``path`` (absolute), ``sha256``, ``size`` [bytes], ``guid``,
        ``generation_tool``, ``generated``, ``fmi_version`` (from ``modelDescription.xml``).
    """
    out = []
    for p in paths:
        p = Path(p).resolve()
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
        with zipfile.ZipFile(p) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        out.append({"name": p.name, "path": str(p), "sha256": digest, "size": p.stat().st_size,
                    "guid": root.get("guid") or root.get("instantiationToken", ""),
                    "generation_tool": root.get("generationTool", ""),
                    "generated": root.get("generationDateAndTime", ""),
                    "fmi_version": root.get("fmiVersion", "")})
    return out


def cached_fmus(n_contacts: int = 32, fmi: int = 2) -> tuple[Path, Path]:
    """Paths of ``Vehicle.fmu`` and ``Bridge.fmu`` in the cache entry of the current sources,
    built first if missing or damaged.

    Parameters
    ----------
    n_contacts : int
        Contact slots the bridge needs (the cache builds at least the default 32).
    fmi : {2, 3}
        FMI version. FMI 2 and FMI 3 builds live in separate entries (the FMI 3 entry's name ends
        in ``-fmi3``; its native FMUs are the FMI 3.0 ones, ``fmus/native_fmi3.py``).

    Returns
    -------
    (Path, Path)
        ``Vehicle.fmu`` (pythonfmu) and ``Bridge.fmu``; the entry also holds
        ``VehicleNative.fmu`` beside them when CMake and a C compiler were found, and
        ``BridgeNative.fmu`` when a C++ compiler and the Eigen headers were found as well.
    """
    from .build import DEFAULT_CONTACTS, build_all
    from .native import build_native_vehicle, compiler_available
    from .native_bridge import bridge_build_tools_missing, build_native_bridge
    from .native_fmi3 import build_native_bridge3, build_native_vehicle3

    if fmi == 3:
        build_native_vehicle, build_native_bridge = build_native_vehicle3, build_native_bridge3

    n = max(int(n_contacts), DEFAULT_CONTACTS)
    entry = cache_dir() / (f"fmus-{_sources_hash(n)}-nc{n}" + ("-fmi3" if fmi == 3 else ""))
    paths = entry / "Vehicle.fmu", entry / "Bridge.fmu"
    if all(p.is_file() for p in paths):
        broken = [(p, fmu_problem(p)) for p in paths]
        broken = [(p, why) for p, why in broken if why]
        if not broken:
            return paths
        for p, why in broken:
            logger.warning("the cached FMU %s is %s: rebuilding the cache entry", p, why)
        shutil.rmtree(entry, ignore_errors=True)
    entry.parent.mkdir(parents=True, exist_ok=True)
    logger.info("building the FMUs into the cache %s (once per version of fmus/)", entry)
    tmp = Path(tempfile.mkdtemp(prefix="build-", dir=entry.parent))
    try:
        vehicle, bridge = build_all(tmp, n) if fmi == 2 else build_all(tmp, n, fmi=3)
        missing = compiler_available()
        if missing is None:
            try:
                build_native_vehicle(tmp, vehicle)
            except RuntimeError as exc:  # a broken toolchain must not stop the python vehicles
                missing = str(exc)
        if missing:
            logger.warning("the native vehicle FMU is not built (%s): the cars run the "
                           "pythonfmu Vehicle.fmu", missing)
        missing = bridge_build_tools_missing()
        if missing is None:
            try:
                build_native_bridge(tmp, bridge)
            except RuntimeError as exc:  # a broken toolchain must not stop the python bridge
                missing = str(exc)
        if missing:
            logger.warning("the native bridge FMU is not built (%s): the bridge runs the "
                           "pythonfmu Bridge.fmu", missing)
        try:
            tmp.rename(entry)
        except OSError:  # another process finished first
            if not all(p.is_file() for p in paths):
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return paths
