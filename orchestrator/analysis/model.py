"""The train–bridge system as a model for the generic driver :func:`pdem.study.run_samples`.

:class:`TrainBridgeFactory` (picklable: the study, the engine name, the channels and the
irregularity model of a :class:`~orchestrator.analysis.plan.StochasticPlan`) builds, once per
worker, one engine; the model maps a representative point ``θ`` to
``irregularity_model.sample(θ)`` → ``engine.run(...)`` → the stochastic channels. With an engine
that integrates samples together (``Engine.supports_batch``) the model also offers
``run_batch``.

With ``[random.parameters]`` (``study.random``) a point's last coordinates are the parameters'
(:mod:`.parameters`): the model sets the engine's parameters to that point's
(:meth:`~orchestrator.engines.base.Engine.set_parameters`) whenever they change from the
previous sample's, and runs the irregularity of the first coordinates (a smooth rail when the
study has none).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config.study import Study
from ..coupling import indices
from ..coupling.interface import irregularity_model
from ..engines.registry import engine_class, make_engine

__all__ = ["TrainBridgeModel", "BatchedTrainBridgeModel", "TrainBridgeFactory"]


class TrainBridgeModel:
    """A representative point → the stochastic channels' histories (one engine run).

    Parameters
    ----------
    study : Study
        Its ``output.channels`` must include ``indices.engine_channels(channels)``.
    engine : str
        A name of :data:`orchestrator.engines.registry.ENGINES`.
    channels : sequence of str
        Recorded channels and derived indices (:mod:`orchestrator.coupling.indices`, computed
        from the recorded histories after each run).
    fmu_dir : str, optional
    model : optional
        The study's irregularity model (a plan's); default: built from ``study``.
    """

    def __init__(self, study: Study, engine: str, channels: Sequence[str],
                 fmu_dir: str | None = None, model: Any = None):
        self.study = study
        self.channels = list(channels)
        self.engine_channels = indices.engine_channels(self.channels)
        self.derived = [c for c in self.channels if indices.is_index(c)]
        self.index_context = indices.IndexContext.from_study(study) if self.derived else None
        self.irregularity_model = irregularity_model(study) if model is None else model
        options = {"fmu_dir": fmu_dir} if engine_class(engine).runs_fmus else {}
        self.engine = make_engine(study, engine, **options)
        self.random = study.random
        self.n_irr = 0 if self.irregularity_model is None else self.irregularity_model.n_dim
        self._values: np.ndarray | None = None  # the parameter values the engine holds

    def _irregularity(self, point: np.ndarray):
        """The point's irregularity sample (None on a smooth rail), after setting the engine's
        parameters to the point's."""
        point = np.asarray(point)
        if self.random is not None:
            values = self.random.values(point[None, self.n_irr:])[0]
            if self._values is None or not np.array_equal(values, self._values):
                sample = self.random.apply(self.study, values)
                self.engine.set_parameters(sample)
                if self.derived:  # the static wheel loads follow the masses
                    self.index_context = indices.IndexContext.from_study(sample)
                self._values = values
        if self.irregularity_model is None:
            return None
        return self.irregularity_model.sample(point[:self.n_irr])

    def __call__(self, point: np.ndarray) -> dict[str, np.ndarray]:
        """Histories of one sample: dict name → ndarray (n_steps,)."""
        result = self.engine.run(self._irregularity(point))
        return self._select(result.channels)

    def _select(self, recorded: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The stochastic channels from the recorded ones, the derived indices computed."""
        out = {c: recorded[c] for c in self.channels if c in recorded}
        if self.derived:
            out.update(indices.compute_indices(self.derived, recorded, self.index_context))
        return out

    def close(self) -> None:
        self.engine.close()


class BatchedTrainBridgeModel(TrainBridgeModel):
    """:class:`TrainBridgeModel` for an engine that integrates samples together
    (``Engine.supports_batch``)."""

    def run_batch(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """Histories of many samples: dict name → ndarray (n, n_steps).

        With random parameters, the consecutive samples that share parameters (a product
        design's) are integrated together, one batch per parameter point.
        """
        points = np.asarray(points)
        if self.random is None:
            samples = [self.irregularity_model.sample(p) for p in points]
            return self._select(self.engine.run_batch(samples, channels=self.engine_channels))
        coords = points[:, self.n_irr:]
        starts = [0] + [i for i in range(1, len(points))
                        if not np.array_equal(coords[i], coords[i - 1])] + [len(points)]
        parts = []
        for a, b in zip(starts[:-1], starts[1:]):
            samples = [self._irregularity(p) for p in points[a:b]]
            parts.append(self._select(self.engine.run_batch(samples,
                                                            channels=self.engine_channels)))
        return {c: np.concatenate([part[c] for part in parts]) for c in parts[0]}


@dataclass(frozen=True)
class TrainBridgeFactory:
    """Picklable factory of :class:`TrainBridgeModel` (one per worker process).

    ``model``: the irregularity model to sample (a plan's, sent to the workers with the
    factory); default: each worker builds the study's.
    """

    study: Study
    engine: str
    channels: tuple[str, ...]
    fmu_dir: str | None = None
    model: Any = None

    @classmethod
    def from_plan(cls, plan) -> "TrainBridgeFactory":
        """The factory of a :class:`~orchestrator.analysis.plan.StochasticPlan` (its
        stochastic channels and its basis channels)."""
        return cls(plan.study, plan.engine, plan.channels + plan.basis_channels,
                   plan.settings.fmu_dir, plan.irregularity_model)

    def __call__(self) -> TrainBridgeModel:
        cls = BatchedTrainBridgeModel if engine_class(self.engine).supports_batch \
            else TrainBridgeModel
        return cls(self.study, self.engine, self.channels, self.fmu_dir, self.model)
