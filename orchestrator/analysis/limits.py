"""The limits a channel's extreme value is checked against.

Bridge-deck vertical acceleration 3.5 m/s² (ballasted track) and 5 m/s² (ballastless),
EN 1990 A2.4.4.2.1; car-body vertical acceleration 1.0 / 1.3 / 2.0 m/s² (very good / good /
acceptable comfort), EN 1990 A2.4.4.3.2, Table A2.9; the running-safety and comfort indices'
limits come from :func:`orchestrator.coupling.indices.index_limits`.
"""

from __future__ import annotations

from fnmatch import fnmatchcase
from typing import TYPE_CHECKING

from ..coupling import indices

if TYPE_CHECKING:
    from ..config.study import Study

__all__ = ["EUROCODE_LIMITS", "channel_limits"]


#: Channel pattern → ((label, limit), ...) in the channel's unit.
EUROCODE_LIMITS: dict[str, tuple[tuple[str, float], ...]] = {
    "bridge.span*.mid.az": (("EN 1990 A2.4.4.2.1 ballasted deck", 3.5),
                            ("EN 1990 A2.4.4.2.1 ballastless deck", 5.0)),
    "car*.body.az": (("EN 1990 Table A2.9 comfort very good", 1.0),
                     ("EN 1990 Table A2.9 comfort good", 1.3),
                     ("EN 1990 Table A2.9 comfort acceptable", 2.0)),
}


def channel_limits(name: str, study: Study | None = None) -> tuple[tuple[str, float], ...]:
    """Limits applying to a channel (empty if none): :data:`EUROCODE_LIMITS`, then the
    indices' (:func:`orchestrator.coupling.indices.index_limits`; the lateral force's needs ``study``)."""
    for pattern, limits in EUROCODE_LIMITS.items():
        if fnmatchcase(name, pattern):
            return limits
    context = indices.IndexContext.from_study(study) if study is not None else None
    return indices.index_limits(name, context)
