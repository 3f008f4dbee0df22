"""The engine seam: every way of running a study returns the same :class:`RunResult`.

An engine is a class registered in :data:`ENGINES` with the constructor ``Engine(study)`` and
``run(irregularity=None) -> RunResult``; engines that solve many samples at once also offer
``run_batch(irregularities) -> dict name → ndarray (n, n_points)``. ``"cosim"`` is the
co-simulation (:class:`orchestrator.engines.cosim.CosimEngine`); ``"monolithic"`` is the reference solver
``orchestrator.engines.monolithic.MonolithicEngine``, imported only when asked for.

FMUs for the co-simulation come from ``--fmu-dir`` / ``engine.fmu_dir`` or are built on demand
into a cache directory keyed by a hash of the ``fmus/`` sources and the contact count
(``$XDG_CACHE_HOME/trainbridge`` or ``~/.cache/trainbridge``; ``$TRAINBRIDGE_CACHE`` overrides).
"""

from __future__ import annotations

import hashlib
import importlib
import logging
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config.study import StudyError

logger = logging.getLogger(__name__)

__all__ = ["RunResult", "ENGINES", "make_engine", "engine_class", "locate_fmus",
           "fmu_cache_dir", "fmu_provenance", "fmu_record"]


@dataclass
class RunResult:
    """Response histories of one deterministic run.

    Parameters
    ----------
    time : ndarray, shape (n_points,)
        ``t_n = n h`` [s].
    front_position : ndarray, shape (n_points,)
        Train-front position ``x`` at ``t_n`` [m] (``x = 0`` is the first abutment).
    channels : dict of str to ndarray, each shape (n_points,)
        Channel name → history.
    units, descriptions : dict of str to str
        Channel name → SI unit, description.
    wall_time : float
        Wall-clock time of the run [s].
    meta : dict
        Engine, coupling, step size and engine-specific figures.
    """

    time: np.ndarray
    front_position: np.ndarray
    channels: dict[str, np.ndarray]
    units: dict[str, str]
    descriptions: dict[str, str]
    wall_time: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        n = self.time.shape
        if self.front_position.shape != n:
            raise ValueError(f"front_position has shape {self.front_position.shape}, time {n}")
        for name, values in self.channels.items():
            if values.shape != n:
                raise ValueError(f"channel {name} has shape {values.shape}, time {n}")
            if name not in self.units or name not in self.descriptions:
                raise ValueError(f"channel {name} lacks a unit or description")

    def peak(self, name: str) -> float:
        """Largest magnitude of a channel."""
        return float(np.abs(self.channels[name]).max())


#: Engine name → ``"module:Class"`` (imported lazily, so the monolithic solver loads only on use).
ENGINES: dict[str, str] = {
    "cosim": "orchestrator.engines.cosim:CosimEngine",
    "monolithic": "orchestrator.engines.monolithic:MonolithicEngine",
}


def engine_class(name: str) -> type:
    """The engine class registered as ``name``."""
    try:
        target = ENGINES[name]
    except KeyError:
        raise ValueError(f"engine must be one of {sorted(ENGINES)}, got {name!r}") from None
    module, cls = target.split(":")
    try:
        return getattr(importlib.import_module(module), cls)
    except ModuleNotFoundError as exc:
        if exc.name == module:
            raise ValueError(f"engine {name!r} is not available in this installation "
                             f"({module} is missing)") from None
        raise


def make_engine(study: Any, name: str | None = None, **options: Any) -> Any:
    """Instantiate the engine ``name`` (default ``study.engine.name``) for ``study``."""
    return engine_class(name or study.engine.name)(study, **options)


# --------------------------------------------------------------------------------------------
# FMUs: explicit directory or build cache
# --------------------------------------------------------------------------------------------


def fmu_cache_dir() -> Path:
    """Root of the FMU build cache."""
    if os.environ.get("TRAINBRIDGE_CACHE"):
        return Path(os.environ["TRAINBRIDGE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
    return Path(base) / "trainbridge"


def _sources_hash(n_contacts: int) -> str:
    import fmus

    root = Path(fmus.__file__).resolve().parent
    digest = hashlib.sha256(f"n_contacts={n_contacts}\n".encode())
    for path in sorted(root.rglob("*")):
        if path.suffix in (".py", ".md", ".c", ".h") and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _fmu_problem(path: Path) -> str:
    """Why ``path`` is not a usable FMU archive ("truncated", "corrupt", ...), or ``""``."""
    import zipfile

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
    import xml.etree.ElementTree as ET
    import zipfile

    out = []
    for p in paths:
        p = Path(p).resolve()
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
        with zipfile.ZipFile(p) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        out.append({"name": p.name, "path": str(p), "sha256": digest, "size": p.stat().st_size,
                    "guid": root.get("guid") or root.get("instantiationToken", ""), "generation_tool": root.get("generationTool", ""),
                    "generated": root.get("generationDateAndTime", ""),
                    "fmi_version": root.get("fmiVersion", "")})
    return out


def fmu_record(study, engine: str | None = None, fmu_dir: str | Path | None = None) -> str:
    """The FMUs a run of ``study`` will execute, as JSON for a result file's ``fmus`` attribute.

    Locates (and checks, :func:`locate_fmus`) the co-simulation's FMUs now, in the calling
    process, so that a missing or damaged FMU is refused before any computation. The monolithic
    engine executes no FMU: ``"[]"``.
    """
    import json

    from ..coupling.layout import train_layout

    if (engine or study.engine.name) != "cosim":
        return "[]"
    paths = locate_fmus(fmu_dir or study.engine.fmu_dir or None,
                        n_contacts=train_layout(study.train.cars).n_contacts,
                        fmi=study.engine.fmi)
    return json.dumps(fmu_provenance(paths))


def _fmi_version_of(path: Path) -> str:
    """``fmiVersion`` of the FMU archive ``path`` ("2.0", "3.0", ...)."""
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml")).get("fmiVersion", "")


def locate_fmus(fmu_dir: str | Path | None = None, n_contacts: int = 32,
                fmi: int = 2) -> tuple[Path, Path]:
    """Paths of ``Vehicle.fmu`` and ``Bridge.fmu``.

    Parameters
    ----------
    fmu_dir : str or Path, optional
        A directory holding both FMUs. Without it, the cache entry for the current ``fmus/``
        sources is used, built first if missing.
    n_contacts : int
        Contact slots the bridge needs (the cache builds at least the default 32).
    fmi : {2, 3}
        FMI version of the FMUs (``engine.fmi``). FMI 2 and FMI 3 builds live in separate cache
        entries (the FMI 3 entry's name ends in ``-fmi3``; it holds no native vehicle, which is
        FMI 2.0 only); FMUs in ``fmu_dir`` must be of this version.

    Returns
    -------
    (Path, Path)
        ``Vehicle.fmu`` (pythonfmu) and ``Bridge.fmu``; a cache entry also holds
        ``VehicleNative.fmu`` beside them when CMake and a C compiler were found when it was
        built (:func:`orchestrator.fmi.vehicle_fmus.vehicle_plan` picks it up).

    Raises
    ------
    StudyError
        ``fmu_dir`` lacks one of the FMUs, or holds a truncated or corrupt one (``--fmu-dir``
        is named). A corrupt FMU in the cache is not an error: the entry is rebuilt.
    """
    if fmu_dir is not None:
        d = Path(fmu_dir)
        paths = d / "Vehicle.fmu", d / "Bridge.fmu"
        for p in paths:
            if not p.is_file():
                raise StudyError("--fmu-dir", f"{d}: {p} does not exist (build it with "
                                              f"`trainbridge build --out {d}`)")
            problem = _fmu_problem(p)
            if problem:
                raise StudyError("--fmu-dir", f"{d}: {p} is {problem}; rebuild it with "
                                              f"`trainbridge build --out {d}`")
            version = _fmi_version_of(p)
            if version != f"{fmi}.0":
                raise StudyError("--fmu-dir", f"{d}: {p.name} is FMI {version}, but engine.fmi "
                                              f"is {fmi} (build it with `trainbridge build "
                                              f"--fmi {fmi} --out {d}`)")
        return paths
    from fmus.build import DEFAULT_CONTACTS, build_all
    from fmus.native import build_native_vehicle, compiler_available

    n = max(int(n_contacts), DEFAULT_CONTACTS)
    entry = fmu_cache_dir() / (f"fmus-{_sources_hash(n)}-nc{n}" + ("-fmi3" if fmi == 3 else ""))
    paths = entry / "Vehicle.fmu", entry / "Bridge.fmu"
    if all(p.is_file() for p in paths):
        broken = [(p, _fmu_problem(p)) for p in paths]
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
        vehicle, _ = build_all(tmp, n) if fmi == 2 else build_all(tmp, n, fmi=3)
        missing = compiler_available() if fmi == 2 else "the native vehicle is FMI 2.0 only"
        if missing is None:
            try:
                build_native_vehicle(tmp, vehicle)
            except RuntimeError as exc:  # a broken toolchain must not stop the python vehicles
                missing = str(exc)
        if missing:
            logger.warning("the native vehicle FMU is not built (%s): the cars run the "
                           "pythonfmu Vehicle.fmu", missing)
        try:
            tmp.rename(entry)
        except OSError:  # another process finished first
            if not all(p.is_file() for p in paths):
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return paths

