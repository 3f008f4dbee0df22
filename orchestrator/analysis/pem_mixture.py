"""The exact conditional route for random parameters on a linear model: a mixture of PEMs.

Given the parameters ``θ``, the train–bridge response is linear in the Gaussian irregularity, so
``X(t) | θ`` is Gaussian and PEM (:mod:`.pem`) gives its mean ``μ(t; θ)`` and variance
``σ²(t; θ)`` exactly. Over the parameters the response is the mixture

    p_X(x, t) = Σ_k P_k N(x; μ(t; θ_k), σ²(t; θ_k)),

over the parameter points ``θ_k`` with their assigned probabilities ``P_k`` (the points of
:func:`orchestrator.analysis.parameters.parameter_points`, the same as a PDEM product design's),
with mean ``Σ P_k μ_k`` and the variance split ``Var = Σ P_k σ_k² + Σ P_k (μ_k − μ)²`` exactly
(:func:`~orchestrator.analysis.parameters.mixture_moments`). The only approximation is the
quadrature over the parameters.

File: the layout of :func:`orchestrator.analysis.pem.run_pem` (``method = "pem"``) with root
attributes ``design = "mixture"``, ``parameter_point_set``, ``parameter_points``; per channel
``mean``, ``std``, ``variance_split/total``, ``variance_split/irregularity``,
``variance_split/parameters`` ``(n_steps,)``
and ``group_mean``, ``group_std`` ``(K, n_steps)`` (the conditional moments at each parameter
point); ``parameters/values`` ``(K, n_settings)`` (attribute ``settings``),
``parameters/coordinates`` ``(K, n_par)``, ``parameters/group_probabilities`` ``(K,)``.
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path

import numpy as np

from ..config.study import Study
from ..coupling.layout import time_grid
from ..coupling.observers import channel_catalogue
from ..engines.registry import engine_class
from ..errors import StudyError
from ..io.filelock import output_lock, temporary_path
from ..io.results import ResultWriter, check_replaceable
from .parameters import mixture_moments, parameter_design
from .parameters import parameter_points as parameter_point_set_of
from .pem import PEM_ENGINE, PemOutcome, check_pem_request, pem_moments
from .plan import DEFAULT_CHANNELS, resolve_channels

logger = logging.getLogger(__name__)

__all__ = ["conditional_moments", "run_pem_mixture"]


def conditional_moments(study: Study, names, u: np.ndarray, n_wavenumbers: int | None = None,
                        progress=None):
    """PEM mean and variance of ``names`` at each parameter point.

    Parameters
    ----------
    study : Study
        With ``random`` and ``output.channels == names``.
    names : sequence of str
    u : ndarray, shape (K, n_par)
        Parameter coordinates.

    Returns
    -------
    means, variances : dict of str to ndarray, shape (K, n_steps)
    model : the quadrature used
    """
    values = study.random.values(u)
    means = {c: [] for c in names}
    variances = {c: [] for c in names}
    model = None
    for k, row in enumerate(values):
        mean, var, model = pem_moments(study.random.apply(study, row), names, n_wavenumbers)
        for c in names:
            means[c].append(mean[c])
            variances[c].append(var[c].sum(axis=0))
        if progress is not None:
            progress(k + 1)
    return ({c: np.array(v) for c, v in means.items()},
            {c: np.array(v) for c, v in variances.items()}, model)


def run_pem_mixture(study: Study, *, out: str | Path, n_wavenumbers: int | None = None,
                    channels=None, progress: bool = True, overwrite: bool = False,
                    parameter_points: int | None = None,
                    parameter_point_set: str | None = None,
                    seed: int | None = None) -> PemOutcome:
    """``trainbridge pem`` on a study with ``[random.parameters]``: the mixture of PEMs.

    Parameters are those of :func:`orchestrator.analysis.pem.run_pem`, and
    ``parameter_points`` ``K`` (default the study's ``[random] parameter_points``, else
    :data:`~orchestrator.analysis.parameters.DEFAULT_PARAMETER_POINTS`),
    ``parameter_point_set`` (default the study's, else ``"grid"`` for one random parameter,
    ``"sobol"`` for more) and its ``seed``: the points of a PDEM product design with the same
    settings.
    """
    path = check_pem_request(study, out)
    random = study.random
    name, k = parameter_design(random, parameter_points, parameter_point_set)
    u, pu = parameter_point_set_of(name, k, random.n_dim, seed)
    names = resolve_channels(study, tuple(channels) if channels else DEFAULT_CHANNELS)
    study = study.with_overrides({"output.channels": names, "engine.name": PEM_ENGINE})
    t0 = time.perf_counter()

    def report(done: int) -> None:
        if progress:
            logger.info("pem: %d of %d parameter points (%.1f s)", done, len(u),
                        time.perf_counter() - t0)

    means, variances, model = conditional_moments(study, names, u, n_wavenumbers, report)
    wall = time.perf_counter() - t0
    grid = time_grid(study)
    catalogue = channel_catalogue(study.train.n_cars, study.bridge.n_spans)
    meta = {"method": "pem", "point_set": "none", "n_samples": 1, "point_seed": -1,
            "n_wavenumbers": model.n_wavenumbers, "quadrature": f"midpoint-{model.spacing}",
            "samples_wall_time": wall, "statistics_wall_time": 0.0, "design": "mixture",
            "parameter_point_set": name, "parameter_points": int(len(u)),
            "parameter_seed": -1 if seed is None else int(seed)}
    key = json.dumps({"method": "pem", "n_wavenumbers": model.n_wavenumbers,
                      "quadrature": meta["quadrature"], "design": "mixture",
                      "parameter_point_set": name, "parameter_points": int(len(u))},
                     sort_keys=True)
    with output_lock(path, "out"):
        check_replaceable(path, overwrite, command="pem", replaceable=("pem",))
        tmp = temporary_path(path)
        writer = ResultWriter(tmp, study_toml=study.stored_toml_text, engine=PEM_ENGINE,
                              coupling=engine_class(PEM_ENGINE).coupling_label(study),
                              time=grid.times, front_position=grid.front_positions,
                              channels={c: (catalogue[c].unit, catalogue[c].description)
                                        for c in names},
                              n_samples=1, attrs=meta, resume=False, precision=64)
        try:
            split = {c: mixture_moments(means[c], variances[c], pu) for c in names}
            writer.write_sample(0, {c: split[c]["mean"] for c in names})
            writer.write_array("wavenumbers", model.omegas)
            writer.write_array("wavenumber_weights", model.weights)
            writer.write_array("parameters/values", random.values(u))
            writer.write_array("parameters/coordinates", u)
            writer.write_array("parameters/group_probabilities", pu)
            writer.set_attrs("parameters/values", settings=";".join(random.settings))
            writer.set_attrs("parameters", design="mixture",
                             entries=";".join(e.path for e in random.entries))
            writer.set_attrs(statistics_settings=key, statistics_complete=False)
            for c in names:
                s = split[c]
                writer.seal(c)
                writer.swap_statistics(
                    c, {"mean": s["mean"], "std": np.sqrt(s["total"]),
                        "variance_split/total": s["total"],
                        "variance_split/irregularity": s["irregularity"],
                        "variance_split/parameters": s["parameters"],
                        "group_mean": means[c], "group_std": np.sqrt(variances[c])},
                    {}, key)
            writer.set_attrs(statistics_complete=True)
            writer._t_open = time.perf_counter() - wall
        finally:
            writer.close()
        os.replace(tmp, path)
    return PemOutcome(path=path, n_wavenumbers=model.n_wavenumbers,
                      n_columns=2 * model.n_total + 2, wall_time=wall,
                      n_parameter_points=int(len(u)))
