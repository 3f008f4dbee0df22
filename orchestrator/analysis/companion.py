"""The linear companion of a Hertz-contact study: the same train on linearised contact springs.

Under ``[contact] model = "hertz"`` every channel is nonlinear in the irregularity, but most of
the response is that of the same equations with the wheels on the linear springs ``k_H`` of the
static equilibrium (the Hertz remainder ``N(δ)`` dropped, ``MonolithicEngine(...,
linearised_contact=True)``): same matrices, same step, same contact mode. That companion is
linear in the irregularity, so with the random-function representation any sample of it is the
smooth-rail response plus a linear combination of its responses to the ``2 N_total`` unit
excitations (:meth:`track.random_function.RandomFunctionModel.superpose`): ``2 N_total + 2``
engine runs (the smooth rail, one superposition probe, the excitations) give it on any number of
points with no further run. :mod:`pdem.control_variate` uses it as the control variate of the
Hertz study's maxima (its value on each Hertz sample's own point, and its distribution from many
more points).

Each channel's companion value is computed by the same code as the Hertz study's
(:func:`orchestrator.coupling.indices.compute_indices` with the study's context, then
:func:`~orchestrator.coupling.indices.peak_over_passage`), so a linear wheel load that goes
negative gives ``ΔP/P = 1`` and counts as a lifted wheel in ``contact_loss``, as a Hertz one would.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

import numpy as np
from scipy.special import ndtri

from track.random_function import pseudo_excitation_moments

from ..coupling import indices
from ..engines.monolithic import MonolithicEngine

logger = logging.getLogger(__name__)

__all__ = ["LinearCompanion"]


class LinearCompanion:
    """The linearised-contact model of a Hertz study as a basis, and its maxima at any point.

    Parameters
    ----------
    study : Study
        A Hertz-contact study with the random-function representation and no ``track.profile``
        (the plan's, whose ``output.channels`` hold the engine channels of ``channels``).
    model : RandomFunctionModel
        The study's irregularity model.
    channels : sequence of str
        Recorded channels and derived indices, as the study's result file names them.
    batch_size : int
        Excitations integrated together.

    Attributes
    ----------
    n_runs : int
        Engine runs of the companion (``2 N_total + 2``).
    seconds : float
        Their wall time.
    """

    def __init__(self, study, model, channels: Sequence[str], batch_size: int = 50):
        self.model = model
        self.channels = list(channels)
        self.engine_channels = indices.engine_channels(self.channels)
        self.derived = [c for c in self.channels if indices.is_index(c)]
        self.context = indices.IndexContext.from_study(study)
        t0 = time.perf_counter()
        engine = MonolithicEngine(study, batch_size=batch_size, linearised_contact=True)
        basis: dict[str, np.ndarray] = {}
        mean, _ = pseudo_excitation_moments(
            lambda irrs: engine.run_batch(irrs, channels=self.engine_channels), model,
            batch_size=batch_size, basis=basis)
        self.mean = {c: mean[c] for c in self.engine_channels}
        # float32 halves the cost of the products; the control only has to be the same function
        # on the paired and the extra points, which it is
        self.basis = {c: basis[c].astype(np.float32) for c in self.engine_channels}
        self.n_runs = 2 * model.n_total + 2
        self.seconds = time.perf_counter() - t0
        logger.info("linear companion: %d runs in %.1f s", self.n_runs, self.seconds)

    def coefficients(self, points: np.ndarray) -> np.ndarray:
        """The representation's coefficients of ``points`` (n, n_dim) as superposition weights
        (n, 2 N_total), in :meth:`RandomFunctionModel.superpose`'s order."""
        n = points.shape[0]
        z = ndtri(np.asarray(points, dtype=float)).reshape(
            n, len(self.model.fields), 2, self.model.n_wavenumbers)
        return np.stack([z[:, :, 0], z[:, :, 1]], axis=-1).reshape(n, -1)

    def maxima_of_coefficients(self, coefficients: np.ndarray, chunk: int = 500
                               ) -> dict[str, np.ndarray]:
        """Each channel's ``peak_over_passage`` of the companion at the given coefficients."""
        out = {c: np.empty(coefficients.shape[0]) for c in self.channels}
        for lo in range(0, coefficients.shape[0], chunk):
            c = coefficients[lo:lo + chunk].astype(np.float32)
            paths = {name: self.mean[name] + (c @ self.basis[name]).astype(float)
                     for name in self.engine_channels}
            if self.derived:
                paths.update(indices.compute_indices(self.derived, paths, self.context))
            for name in self.channels:
                out[name][lo:lo + chunk] = indices.peak_over_passage(name, paths[name])
        return out

    def maxima(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """The companion's maxima at the study's own points (n, n_dim) in (0, 1)."""
        return self.maxima_of_coefficients(self.coefficients(points))

    def exact_maxima(self, n_paths: int, seed: int = 0) -> dict[str, np.ndarray]:
        """The companion's maxima on ``n_paths`` independent points of the irregularity
        (standard normal coefficients from ``numpy.random.default_rng(seed)``)."""
        rng = np.random.default_rng(seed)
        z = rng.standard_normal((int(n_paths), self.model.n_dim))
        return self.maxima_of_coefficients(z)
