"""What every engine returns for one train passage: :class:`RunResult`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["RunResult"]


@dataclass
class RunResult:
    """Response histories of one deterministic run.

    Parameters
    ----------
    time : ndarray, shape (n_instants,)
        ``t_n = n h`` [s].
    front_position : ndarray, shape (n_instants,)
        Train-front position ``x`` at ``t_n`` [m] (``x = 0`` is the first abutment).
    channels : dict of str to ndarray, each shape (n_instants,)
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
