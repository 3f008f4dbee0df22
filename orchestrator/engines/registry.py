"""The engine registry: name → :class:`~orchestrator.engines.base.Engine` subclass.

``"cosim"`` is the co-simulation (:class:`orchestrator.engines.cosim.CosimEngine`);
``"monolithic"`` is the reference solver (:class:`orchestrator.engines.monolithic.MonolithicEngine`),
imported only when asked for. The keys of :data:`ENGINES` are the names the study file and the
command line accept.
"""

from __future__ import annotations

import importlib
import inspect
import logging
from typing import Any

from .base import Engine

logger = logging.getLogger(__name__)

__all__ = ["ENGINES", "make_engine", "engine_class"]


#: Engine name → ``"module:Class"`` (imported lazily, so the monolithic solver loads only on use).
ENGINES: dict[str, str] = {
    "cosim": "orchestrator.engines.cosim:CosimEngine",
    "monolithic": "orchestrator.engines.monolithic:MonolithicEngine",
}


def engine_class(name: str) -> type[Engine]:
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


def make_engine(study: Any, name: str | None = None, **options: Any) -> Engine:
    """Instantiate the engine ``name`` (default ``study.engine.name``) for ``study``.

    Raises
    ------
    ValueError
        An unknown engine, or an option the engine does not take (the accepted ones are named).
    """
    name = name or study.engine.name
    cls = engine_class(name)
    accepted = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "study")]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"engine {name!r} takes no option {unknown[0]!r} (it takes "
                         f"{', '.join(accepted) or 'none'})")
    return cls(study, **options)
