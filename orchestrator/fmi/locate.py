"""Which FMU files a co-simulation runs: a user's folder (checked) or the build cache.

The cache itself is FMU plumbing and lives beside the builder (:mod:`fmus.cache`); this module
adds what only the master knows: the study's ``engine.fmu_dir`` and ``engine.fmi``, the contact
count of its train, and the refusal of a folder that cannot run (:class:`StudyError`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from fmus.cache import cached_fmus, fmi_version_of, fmu_problem, fmu_provenance

from ..coupling.layout import train_layout
from ..errors import StudyError

if TYPE_CHECKING:
    from ..config.study import Study

__all__ = ["locate_fmus", "fmu_record"]


def locate_fmus(fmu_dir: str | Path | None = None, n_contacts: int = 32,
                fmi: int = 2) -> tuple[Path, Path]:
    """Paths of ``Vehicle.fmu`` and ``Bridge.fmu``.

    Parameters
    ----------
    fmu_dir : str or Path, optional
        A directory holding both FMUs. Without it, the cache entry for the current ``fmus/``
        sources is used, built first if missing (:func:`fmus.cache.cached_fmus`).
    n_contacts : int
        Contact slots the bridge needs (the cache builds at least the default 32).
    fmi : {2, 3}
        FMI version of the FMUs (``engine.fmi``); FMUs in ``fmu_dir`` must be of this version.

    Returns
    -------
    (Path, Path)
        ``Vehicle.fmu`` (pythonfmu) and ``Bridge.fmu``; a cache entry also holds
        ``VehicleNative.fmu`` beside them when CMake and a C compiler were found when it was
        built (:func:`orchestrator.fmi.vehicle_fmus.vehicle_plan` picks it up).

    Raises
    ------
    StudyError
        ``fmu_dir`` lacks one of the FMUs, or holds a truncated or corrupt one (the setting
        ``engine.fmu_dir`` is named). A corrupt FMU in the cache is not an error: the entry is
        rebuilt.
    """
    if fmu_dir is None:
        return cached_fmus(n_contacts, fmi)
    d = Path(fmu_dir)
    paths = d / "Vehicle.fmu", d / "Bridge.fmu"
    for p in paths:
        if not p.is_file():
            raise StudyError("fmu_dir", f"{d}: {p} does not exist (build it with "
                                          f"trainbridge build `out` {d})")
        problem = fmu_problem(p)
        if problem:
            raise StudyError("fmu_dir", f"{d}: {p} is {problem}; rebuild it with "
                                          f"trainbridge build `out` {d}")
        version = fmi_version_of(p)
        if version != f"{fmi}.0":
            raise StudyError("fmu_dir", f"{d}: {p.name} is FMI {version}, but engine.fmi "
                                          f"is {fmi} (build it with trainbridge build "
                                          f"`fmi` {fmi} `out` {d})")
    return paths


def fmu_record(study: Study, fmu_dir: str | Path | None = None) -> str:
    """The FMUs a co-simulation of ``study`` will execute, as JSON for a result file's ``fmus``
    attribute (the bridge that runs: ``BridgeNative.fmu`` where ``engine.bridge_fmu`` picks it).

    Locates (and checks, :func:`locate_fmus`) the FMUs now, in the calling process, so that a
    missing or damaged FMU is refused before any computation. Callers ask only for engines that
    run FMUs (``Engine.runs_fmus``); an engine that runs none records ``"[]"``.
    """
    from .vehicle_fmus import bridge_choice

    vehicle, bridge = locate_fmus(fmu_dir or study.engine.fmu_dir or None,
                                  n_contacts=train_layout(study.train.cars).n_contacts,
                                  fmi=study.engine.fmi)
    return json.dumps(fmu_provenance((vehicle, bridge_choice(study, bridge)[0])))
