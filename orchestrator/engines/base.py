"""The engine contract: what every way of running one train passage provides.

The base class is the contract, in the manner of SciPy's ``OdeSolver``: callers (the ``run``
command, the stochastic studies, the sweep) use only what :class:`Engine` declares, and never ask
which engine they hold.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, ClassVar

import numpy as np

if TYPE_CHECKING:
    from ..config.study import Study
    from .result import RunResult

__all__ = ["Engine", "Progress"]

#: ``progress(done)``: ``done`` is the number of **sample-steps** finished so far in the current
#: call (one time step of one irregularity sample is one sample-step), non-decreasing, ending at
#: ``n_samples * n_steps``. For :meth:`Engine.run` (one sample) this is the number of time steps.
Progress = Callable[[int], None]


class Engine(ABC):
    """Base class of the engines; a subclass is registered by name in
    :data:`orchestrator.engines.registry.ENGINES`.

    A subclass must define:

    ``name`` : str (class attribute)
        The registered name, recorded in result files (``engine`` attribute).
    ``__init__(self, study, ...)``
        Store the study and build what every run reuses (FMU instances, matrices). Its options
        are keyword arguments it names; there is no ``**kwargs``, so an unknown option raises
        ``TypeError`` (:func:`~orchestrator.engines.registry.make_engine` names the accepted
        ones).
    ``run(self, irregularity=None, progress=None) -> RunResult``
        One passage: ``irregularity`` is one sample of the track (``None``: smooth rail);
        ``progress`` is called in sample-steps (:data:`Progress`), at least at the end.
    ``coupling_label(study) -> str`` (class method)
        What the result files record as ``coupling`` for this engine.
    ``step_seconds(study) -> float`` (class method)
        Measured wall time of one sample-step on one core [s], for the run budget.

    A subclass may override:

    ``supports_batch`` : bool (class attribute, default False)
        True when :meth:`run_batch` integrates several samples faster than one by one; callers
        size their batches by it.
    ``run_batch(self, irregularities, progress=None, channels=None)``
        Default: :meth:`run` per sample, stacked.
    ``runs_fmus`` : bool (class attribute, default False)
        True when the engine executes FMU files (which a result file then records, and for which
        callers pass ``fmu_dir``).
    ``linear_in_irregularity`` : bool (class attribute, default False)
        True when the response is linear in the irregularity with sample-independent
        matrices (what ``trainbridge pem`` needs), for the studies :meth:`linear_for` accepts.
    ``linear_for(cls, study)`` : classmethod
        Whether this engine's equations are linear in the irregularity for ``study`` (default:
        ``linear_in_irregularity``); an engine with nonlinear options says which studies are.
    ``set_parameters(self, study)``
        Take the train and bridge parameter values of ``study`` for the next runs: a study
        that differs from the engine's only in those values (the random parameters of a
        sample, :meth:`~orchestrator.config.random_parameters.RandomParameters.apply`), so
        the layout, the time grid and the channels stay. The default refuses.
    ``close(self)``
        Release what ``__init__`` or a run acquired (FMU instances, temporary folders); the
        default has nothing to release. An engine is a context manager that closes itself.
    """

    name: ClassVar[str]
    supports_batch: ClassVar[bool] = False
    runs_fmus: ClassVar[bool] = False
    linear_in_irregularity: ClassVar[bool] = False

    @classmethod
    def linear_for(cls, study: Study) -> bool:
        """Whether the response to ``study`` is linear in the irregularity (see the class)."""
        return cls.linear_in_irregularity

    @abstractmethod
    def run(self, irregularity=None, progress: Progress | None = None) -> RunResult:
        """One train passage.

        Parameters
        ----------
        irregularity : TrackIrregularity, optional
            One sample of the track; ``None`` for a smooth rail.
        progress : callable, optional
            ``progress(n_steps_done)`` (:data:`Progress`).

        Returns
        -------
        RunResult
        """

    @classmethod
    @abstractmethod
    def coupling_label(cls, study: Study) -> str:
        """The ``coupling`` a result file of this engine records (e.g. ``"gauss-seidel"``)."""

    @classmethod
    @abstractmethod
    def step_seconds(cls, study: Study) -> float:
        """Wall time of one sample-step on one core [s] (for the budget's time estimate)."""

    def run_batch(self, irregularities: Sequence, progress: Progress | None = None,
                  channels: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Many samples: dict channel name → ndarray, shape (n_samples, n_instants).

        Parameters
        ----------
        irregularities : sequence of TrackIrregularity or None
            One per sample (``None``: smooth rail).
        progress : callable, optional
            Sample-steps done over the whole call (:data:`Progress`).
        channels : sequence of str, optional
            Channels to return (default: every channel :meth:`run` records).
        """
        irregularities = list(irregularities)
        out: dict[str, np.ndarray] = {}
        offset = 0
        for i, irregularity in enumerate(irregularities):
            def shifted(done: int, offset: int = offset) -> None:
                progress(offset + done)

            result = self.run(irregularity, progress=None if progress is None else shifted)
            names = list(result.channels) if channels is None else list(channels)
            unknown = [c for c in names if c not in result.channels]
            if unknown:
                raise ValueError(f"unknown channel {unknown[0]!r}")
            for name in names:
                if i == 0:
                    out[name] = np.empty((len(irregularities), result.time.size))
                out[name][i] = result.channels[name]
            offset += result.time.size - 1
        return out

    def set_parameters(self, study: Study) -> None:
        """Run the next samples with the car and bridge parameter values of ``study`` (see the
        class); an engine that cannot take them raises ``NotImplementedError``."""
        raise NotImplementedError(f"the {self.name} engine cannot change its parameters "
                                  "between samples")

    def close(self) -> None:
        """Release the engine's resources (nothing by default); safe to call twice."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
