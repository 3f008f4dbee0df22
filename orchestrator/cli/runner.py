"""Library functions behind the ``trainbridge`` subcommands of this package.

Each takes keyword arguments and returns what it wrote, so the CLI stays a thin layer and the
same work can be scripted.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..engines.registry import engine_class, make_engine
from ..engines.result import RunResult
from ..coupling.interface import irregularity_sample
from ..io.results import check_replaceable, write_run
from ..config.study import Study
from ..errors import StudyError

logger = logging.getLogger(__name__)

__all__ = ["RunOutcome", "run_once", "build_fmus", "modes_report"]


@dataclass
class RunOutcome:
    """What :func:`run_once` produced."""

    result: RunResult
    path: Path
    figures: list[Path] = field(default_factory=list)


def run_once(study: Study, *, out: str | Path, seed: int | None = None,
             plot_dir: str | Path | None = None,
             progress: Callable[[int], None] | None = None,
             fmu_dir: str | Path | None = None, overwrite: bool = False) -> RunOutcome:
    """One deterministic run of a study (smooth rail or one irregularity sample), written to HDF5.

    Parameters
    ----------
    study : Study
        Its ``engine.name``, ``coupling.name`` and ``track.irregularity`` choose what runs.
    out : str or Path
        Result file (``.h5``), replaced if present.
    seed : int, optional
        Irregularity sample seed; default ``study.track.seed``.
    plot_dir : str or Path, optional
        Also write the time-history figures there.
    progress : callable, optional
        ``progress(n_steps_done)`` (:data:`orchestrator.engines.base.Progress`).
    fmu_dir : str or Path, optional
        FMU directory for the co-simulation (default: study, then build cache).
    overwrite : bool
        Replace ``out`` even when it holds a PDEM or MCS study or a foreign file (an earlier
        single run is always replaced).

    Returns
    -------
    RunOutcome

    Raises
    ------
    StudyError
        Before any computation: ``out`` is locked by another command, is a file ``run`` must
        not replace, or its folder cannot be written; ``plot_dir`` is a file; the FMUs are
        missing or damaged; the run would not fit in memory (the estimate is named).
    """
    from ..analysis.budget import check_budget, estimate, step_setting
    from ..fmi.locate import fmu_record
    from ..io.filelock import check_output_folder, output_lock
    from ..analysis.stochastic import check_figure_folder

    path = check_output_folder(out, "out")
    if plot_dir is not None:
        check_figure_folder(plot_dir, "plot_dir")
    check_budget(estimate(study), steps=step_setting(study), out=path)
    fmus = fmu_record(study, fmu_dir) if engine_class(study.engine.name).runs_fmus else "[]"
    with output_lock(path, "out"):
        check_replaceable(path, overwrite)
        return _run_once_locked(study, path, seed, plot_dir, progress, fmu_dir, fmus)


def _run_once_locked(study: Study, out: Path, seed, plot_dir, progress, fmu_dir,
                     fmus: str) -> RunOutcome:
    irregularity = irregularity_sample(study, seed=seed)
    options = {"fmu_dir": fmu_dir} if engine_class(study.engine.name).runs_fmus else {}
    with make_engine(study, **options) as engine:
        result = engine.run(irregularity, progress=progress)
    _add_wheel_loads(study, result)
    result.meta.setdefault("irregularity", study.track.irregularity)
    if study.track.profile:
        result.meta.setdefault("profile", study.track.profile)
    result.meta.setdefault("seed", int(study.track.seed if seed is None else seed))
    path = write_run(out, result, study.stored_toml_text, attrs={"fmus": fmus})
    figures = []
    if plot_dir is not None:
        from ..report.plots import plot_run

        figures = plot_run(result, plot_dir, bridge_length=study.bridge.length,
                           n_spans=study.bridge.n_spans)
    return RunOutcome(result=result, path=path, figures=figures)


#: Derived channels a run adds for every wheelset whose Fz, Fy and Mx it recorded.
RUN_WHEEL_INDICES = ("Fz_left", "Fz_right", "unloading", "contact_loss")


def _add_wheel_loads(study: Study, result: RunResult) -> None:
    """The wheel loads at ``±b``, ``ΔP/P`` and the contact loss of each recorded wheelset, added
    to ``result`` (:mod:`orchestrator.coupling.indices`)."""
    from ..coupling import indices

    names = [f"{base}.{suffix}" for base in dict.fromkeys(
        c.rsplit(".", 1)[0] for c in result.channels if ".wheelset" in c)
        for suffix in RUN_WHEEL_INDICES]
    names = [n for n in names if all(c in result.channels for c in indices.index_inputs(n))]
    if not names:
        return
    catalogue = indices.index_catalogue(study.train.n_cars)
    derived = indices.compute_indices(names, result.channels, indices.IndexContext.from_study(study))
    for name in names:
        result.channels[name] = derived[name]
        result.units[name] = catalogue[name].unit
        result.descriptions[name] = catalogue[name].description


def build_fmus(*, out: str | Path, n_contacts: int, native: bool = False,
               fmi: int = 2) -> tuple[Path, Path]:
    """Build ``Vehicle.fmu`` and ``Bridge.fmu`` into ``out`` (``fmus.build.build_all``); with
    ``native`` also ``VehicleNative.fmu`` and ``BridgeNative.fmu`` (the C vehicle and bridge;
    need CMake, a C and C++ compiler and the Eigen headers). ``fmi``
    is the FMI version (2: pythonfmu, 3: pythonfmu3; the native FMUs are built for either)."""
    from ..config.study import FMI_VERSIONS

    if isinstance(fmi, bool) or fmi not in FMI_VERSIONS:
        raise StudyError("fmi", f"must be one of {', '.join(map(str, FMI_VERSIONS))}, "
                                f"got {fmi!r}")
    if isinstance(n_contacts, bool) or int(n_contacts) != n_contacts or n_contacts < 1:
        raise StudyError("n_contacts", f"must be a positive integer (four per car of the "
                                       f"longest train), got {n_contacts}")
    from ..io.filelock import check_output_folder

    check_output_folder(Path(out) / "Vehicle.fmu", "out")
    from fmus.build import build_all

    if native:
        from fmus.native import compiler_available

        from fmus.native_bridge import bridge_build_tools_missing

        missing = compiler_available()
        if missing:
            raise StudyError("native", f"needs CMake and a C compiler: {missing}")
        missing = bridge_build_tools_missing()
        if missing:
            raise StudyError("native", f"the native bridge needs a C++ compiler and the Eigen "
                                         f"headers: {missing}")
    return build_all(out, int(n_contacts), native=native, fmi=fmi)


def modes_report(study: Study) -> dict:
    """Natural frequencies and mode types of the bridge spans and of the study's cars.

    Calls ``fmus.modes.report(bridge_params, car_params_list)``.
    """
    from fmus.modes import report

    return report(study.bridge.fmu_parameters(), [dict(c) for c in study.train.cars])
