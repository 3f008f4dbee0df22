"""Memory, disk and time a command will need, estimated before anything is computed.

A study whose step count, sample count or grid would exhaust the machine is refused up front
(:class:`~orchestrator.config.study.StudyError`, exit code 2) with the estimate in the message, instead
of failing with a ``MemoryError`` minutes later or taking the machine down. The estimates count
the arrays that grow with the study (docs/results.md, "Limits"):

* one deterministic run: the recorded channels ``(n_channels, n_instants)`` plus the irregularity
  at the contacts (3 fields × value, slope, curvature × n_wheelsets per point), float64;
* a task of ``batch`` samples holds ``batch`` such runs (the monolithic engine integrates them
  together);
* the point set, ``(n_samples, n_dim)``, built twice over while it is generated;
* the statistics of one channel: its samples ``(n_samples, n_instants)`` four times over (samples,
  centred samples, rates, and the solver's copy) plus the density ``(n_instants, n_grid)`` twice;
* the result file: ``n_samples × n_instants × n_channels`` float64 on disk.

Time is estimated from the per-step costs measured by ``benchmarks/bench.py`` and only reported.
"""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..config.study import Study
from ..coupling.layout import time_grid
from ..coupling.observers import channel_catalogue
from ..engines.registry import engine_class
from ..errors import StudyError

logger = logging.getLogger(__name__)

__all__ = ["Estimate", "estimate", "check_budget", "step_setting", "available_memory",
           "MAX_STEPS"]

#: The largest time grid a run may have (steps). The paper's case has about 6 000; a study
#: beyond this is a mistake (a tiny ``run.dt`` or ``track.wavelength_min``), not a study.
MAX_STEPS = 5_000_000

#: Fraction of the available memory a command may plan to use.
MEMORY_FRACTION = 0.8

#: Per-step cost of the GPDEE [s] for the time estimate (benchmarks/bench.py, idle 2-core
#: machine); the engines' own per-step costs are ``Engine.step_seconds``.
GPDEE_SAMPLE_STEP_S = 3e-6

_GIB = 1024 ** 3


def available_memory() -> int:
    """Memory the kernel could give this process now [bytes] (``MemAvailable``)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 2 ** 62


@dataclass(frozen=True)
class Estimate:
    """What a command needs.

    Attributes
    ----------
    n_instants : int
        Instants of the time grid.
    memory : int
        Peak memory [bytes].
    run_memory : int
        The part of it that one task's runs need (the rest grows with the sample count).
    disk : int
        Size of the result file [bytes].
    seconds : float
        Computing time on one core [s] (a rough figure).
    """

    n_instants: int
    memory: int
    run_memory: int
    disk: int
    seconds: float

    def describe(self) -> str:
        """``"6 001 steps, 0.1 GiB memory, 0.2 GiB on disk, about 3 min on one core"``."""
        minutes = self.seconds / 60
        when = f"{self.seconds:.0f} s" if minutes < 2 else (
            f"{minutes:.0f} min" if minutes < 120 else f"{minutes / 60:.1f} h")
        return (f"{self.n_instants - 1:,} steps, {self.memory / _GIB:.3g} GiB memory, "
                f"{self.disk / _GIB:.3g} GiB on disk, about {when} on one core")


def estimate(study: Study, *, n_samples: int = 1, n_dim: int = 0,
             n_channels: int | None = None, n_grid: int = 0, batch: int = 1,
             engine: str | None = None, kept: int | None = None,
             value_bytes: int = 8) -> Estimate:
    """Estimate a run (``n_samples = 1``) or a stochastic study of ``study``.

    Parameters
    ----------
    study : Study
    n_samples : int
        Samples (points) of the study.
    n_dim : int
        Dimension of the points.
    n_channels : int, optional
        Channels stored per sample (default: every recorded channel of the study).
    n_grid : int
        GPDEE grid nodes (0: no density).
    batch : int
        Samples integrated together in one task.
    engine : str, optional
        Default: the study's.
    kept : int, optional
        Samples whose histories are stored (default all; an MCS keeps the first
        ``keep_samples`` and streams its statistics).
    value_bytes : int
        Bytes per stored history value (4: float32, the studies' default; 8: float64).

    Returns
    -------
    Estimate
    """
    n_instants = time_grid(study).n_instants
    recorded = len(study.output.select(list(channel_catalogue(study.train.n_cars,
                                                              study.bridge.n_spans))))
    stored = recorded if n_channels is None else int(n_channels)
    per_run = 8 * n_instants * (recorded + 9 * study.train.n_wheelsets)
    run_memory = per_run * max(1, int(batch))
    kept = n_samples if kept is None else int(kept)
    # points and probabilities, the maxima of every sample, one run (batch) of histories
    memory = run_memory + 2 * 8 * n_samples * n_dim + 8 * n_samples * stored
    if n_samples > 1 and n_grid:  # the GPDEE reads one channel's histories of every sample
        memory = max(memory, 4 * 8 * n_samples * n_instants + 2 * 8 * n_instants * n_grid)
    disk = value_bytes * kept * n_instants * stored + 8 * n_samples * stored  # uncompressed
    step = engine_class(engine or study.engine.name).step_seconds(study)
    seconds = n_samples * n_instants * step
    if n_grid:
        seconds += n_samples * n_instants * stored * GPDEE_SAMPLE_STEP_S
    return Estimate(n_instants=n_instants, memory=int(memory), run_memory=int(run_memory),
                    disk=int(disk), seconds=seconds)


def step_setting(study: Study) -> str:
    """The setting that sets the step count: ``track.wavelength_min`` when it reduced ``run.dt``."""
    return "track.wavelength_min" if study.run.dt < study.run.dt_requested else "run.dt"


def check_budget(est: Estimate, *, steps: str, samples: str | None = None,
                 out: str | Path | None = None) -> None:
    """Refuse what cannot fit, naming the setting that drives it and giving the estimate.

    Parameters
    ----------
    est : Estimate
    steps : str
        The setting behind the step count (:func:`step_setting`).
    samples : str, optional
        The setting behind the sample count (``"points"``, ``"samples"``).
    out : str or Path, optional
        The result file, whose folder must have room for ``est.disk``.

    Raises
    ------
    StudyError
    """
    by_samples = samples is not None and est.memory - est.run_memory > est.run_memory
    setting = samples if by_samples else steps
    if est.n_instants - 1 > MAX_STEPS:
        raise StudyError(steps, f"gives a time grid of {est.n_instants - 1:,} steps, more than "
                                  f"the limit of {MAX_STEPS:,} ({est.describe()}); check "
                                  "run.dt, track.wavelength_min and train.speed_kmh")
    avail = available_memory()
    if est.memory > MEMORY_FRACTION * avail:
        raise StudyError(setting, f"needs about {est.memory / _GIB:.3g} GiB of memory, more "
                                  f"than {MEMORY_FRACTION:.0%} of the "
                                  f"{avail / _GIB:.3g} GiB available ({est.describe()})")
    if out is not None:
        folder = Path(out).parent
        try:
            free = shutil.disk_usage(folder if folder.exists() else Path.cwd()).free
        except OSError:
            free = None
        if free is not None and est.disk > free:
            raise StudyError(samples or steps, f"needs about {est.disk / _GIB:.3g} GiB on disk, more "
                                      f"than the {free / _GIB:.3g} GiB free in {folder} "
                                      f"({est.describe()})")
    logger.info("estimate: %s", est.describe())
