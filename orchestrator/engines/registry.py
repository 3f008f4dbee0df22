"""The engine seam: every way of running a study returns the same :class:`RunResult`.

An engine is a class registered in :data:`ENGINES` with the constructor ``Engine(study)`` and
``run(irregularity=None) -> RunResult``; engines that solve many samples at once also offer
``run_batch(irregularities) -> dict name → ndarray (n, n_points)``. ``"cosim"`` is the
co-simulation (:class:`orchestrator.engines.cosim.CosimEngine`); ``"monolithic"`` is the reference solver
``orchestrator.engines.monolithic.MonolithicEngine``, imported only when asked for.
"""

from __future__ import annotations

import importlib
import logging
from typing import Any

logger = logging.getLogger(__name__)

__all__ = ["ENGINES", "make_engine", "engine_class"]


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
