"""Train layout and time grid, shared by every engine (co-simulation and monolithic).

Geometry (docs/model.md): ``x`` runs along the track in the direction of travel, ``x = 0``
is the first abutment. Car ``i`` (1 = front) has its front end at
``x_front − Σ_{j<i} L_c,j`` (``x_front − (i−1)·L_c`` for equal cars); its body centre is
``L_c/2`` behind its front, its bogie centres at ``±s`` about the body centre and its wheelsets at
``±d`` about their bogie centre. Wheelsets ``k = 1..4`` are numbered from the front of the car, and
contact ``c = 4(i−1) + k`` (1-based) of the bridge carries wheelset ``k`` of car ``i``.

Time is an integer step count: ``t_n = n h``, ``n = 0..n_steps``. The train front starts at
``x = −L0 − run_in`` and the run ends ``tail`` seconds after the last wheelset has left the bridge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fmus.vehicle.params import VehicleParams

if TYPE_CHECKING:
    from ..config.study import Study

__all__ = ["TrainLayout", "TimeGrid", "train_layout", "time_grid"]


@dataclass(frozen=True)
class TrainLayout:
    """Where every car and wheelset of the train sits relative to the train front.

    Parameters
    ----------
    car_front_offsets : ndarray, shape (n_cars,)
        Distance of each car's front end behind the train front [m] (0 for car 1).
    wheelset_offsets : ndarray, shape (n_cars, 4)
        Distance of each wheelset behind the *train* front [m].
    """

    car_front_offsets: np.ndarray
    wheelset_offsets: np.ndarray

    @property
    def n_cars(self) -> int:
        return self.car_front_offsets.shape[0]

    @property
    def n_contacts(self) -> int:
        """Number of wheelsets (= bridge contacts in use), ``4 n_cars``."""
        return self.wheelset_offsets.size

    @property
    def contact_offsets(self) -> np.ndarray:
        """Offsets behind the train front by contact index ``c − 1``, shape (n_contacts,)."""
        return self.wheelset_offsets.reshape(-1)

    @property
    def length_to_last_wheelset(self) -> float:
        """Distance from the train front to its last wheelset [m]."""
        return float(self.wheelset_offsets.max())

    def car_fronts(self, x_front: float) -> np.ndarray:
        """Front-end position of every car for a train front at ``x_front``, shape (n_cars,)."""
        return x_front - self.car_front_offsets

    def contact_positions(self, x_front: np.ndarray) -> np.ndarray:
        """Contact positions for train-front positions.

        Parameters
        ----------
        x_front : ndarray, shape (n,)
            Train-front positions [m].

        Returns
        -------
        ndarray, shape (n, n_contacts)
            ``x`` of contact ``c`` (column ``c − 1``) [m].
        """
        return np.asarray(x_front, dtype=float)[:, None] - self.contact_offsets[None, :]


def train_layout(cars) -> TrainLayout:
    """Layout of a train from its cars' geometry.

    Parameters
    ----------
    cars : sequence of mapping
        Vehicle parameters of each car from the front; uses ``L_c``, ``s``, ``d`` [m].

    Returns
    -------
    TrainLayout
    """
    if len(cars) == 0:
        raise ValueError("cars must hold at least one car")
    lengths = np.array([float(c["L_c"]) for c in cars])
    fronts = np.concatenate(([0.0], np.cumsum(lengths)[:-1]))
    # the car's own definition of its wheelset positions (fmus.vehicle.params), from its front
    wheelsets = np.stack([VehicleParams(**car).wheelset_offsets(fronts[i])
                          for i, car in enumerate(cars)])
    return TrainLayout(car_front_offsets=fronts, wheelset_offsets=wheelsets)


@dataclass(frozen=True)
class TimeGrid:
    """The run's time grid ``t_n = n h`` and train-front positions.

    Parameters
    ----------
    h : float
        Time step [s].
    n_steps : int
        Number of steps; the grid has ``n_steps + 1`` points ``n = 0..n_steps``.
    x_start : float
        Train-front position at ``t = 0`` [m].
    speed : float
        Train speed [m/s].
    """

    h: float
    n_steps: int
    x_start: float
    speed: float

    @property
    def n_instants(self) -> int:
        """Number of recorded instants, ``n_steps + 1`` (the results' time axis)."""
        return self.n_steps + 1

    def t(self, n: int | np.ndarray) -> float | np.ndarray:
        """Time of step index ``n`` [s], computed as ``n h`` (never accumulated)."""
        return n * self.h

    @property
    def times(self) -> np.ndarray:
        """``t_n`` for ``n = 0..n_steps``, shape (n_instants,)."""
        return np.arange(self.n_instants) * self.h

    @property
    def front_positions(self) -> np.ndarray:
        """Train-front position at every ``t_n``, shape (n_instants,) [m]."""
        return self.x_start + self.speed * self.times


def time_grid(study: Study, layout: TrainLayout | None = None) -> TimeGrid:
    """The time grid of a study.

    The front starts at ``−L0 − run_in``; the last step is the first ``t_n`` at or after the
    moment the last wheelset passes ``x = bridge length``, plus ``tail``.

    Parameters
    ----------
    study : Study
    layout : TrainLayout, optional
        Defaults to ``train_layout(study.train.cars)``.

    Returns
    -------
    TimeGrid
    """
    if layout is None:
        layout = train_layout(study.train.cars)
    v = study.train.speed_m_s
    h = study.run.dt
    x_start = -study.track.transition_length - study.run.run_in
    distance = study.bridge.length + layout.length_to_last_wheelset - x_start
    t_end = distance / v + study.run.tail
    n_steps = int(math.ceil(t_end / h - 1e-9))
    return TimeGrid(h=h, n_steps=n_steps, x_start=x_start, speed=v)
