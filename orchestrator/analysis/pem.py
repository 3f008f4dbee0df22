"""Exact time-dependent mean and standard deviation of a study by pseudo-excitation (PEM).

The train–bridge equations are linear in the irregularity (``docs/design.md``; the monolithic
engine PEM runs on, :data:`PEM_ENGINE`, declares it, ``Engine.linear_in_irregularity``, and every PEM run checks it
by superposition), so for the modulated field ``Φ(x) r(x)`` with one-sided PSD ``G``::

    E[y(t)] = y₀(t)  (the smooth-rail run),   Var y(t) = Σ_f Σ_k G_f(Ω_k) ΔΩ |ỹ_f,k(t)|²,

with ``ỹ_f,k`` the response to the pseudo-irregularity ``Φ(x) e^{iΩ_k x}`` in field ``f`` seen by
every wheelset at its own position (the lags between wheels come with the positions). The
quadrature is midpoints uniform in ln Ω (default) or in Ω on the band (``[track]
wavenumber_spacing``, :func:`track.random_function.midpoint_wavenumbers`);
independent fields add their variances. All ``2 N n_fields + 2`` columns (cosine and sine of each
wavenumber, the smooth rail and one superposition probe) are integrated together by the
monolithic engine (:func:`track.random_function.pseudo_excitation_moments`).

File (``docs/results.md``): the layout of ``pdem`` / ``mcs`` files, with root attribute
``method = "pem"``, ``n_wavenumbers``, ``quadrature`` (``"midpoint-log"`` or
``"midpoint-omega"``); one "sample", the smooth-rail run (no ``points`` or ``probabilities``: there are none); ``channels/<name>/mean``,
``std`` and ``variance_by_field`` ``(n_fields, n_steps)`` (attribute ``fields``); ``wavenumbers``
and ``wavenumber_weights`` ``(N,)`` [rad/m].
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config.study import Study
from ..coupling.interface import fixed_frequency_model
from ..coupling.layout import time_grid
from ..coupling.observers import channel_catalogue
from ..engines.registry import engine_class, make_engine
from ..errors import StudyError
from ..io.filelock import output_lock, temporary_path
from ..io.results import ResultWriter, check_replaceable
from .plan import DEFAULT_CHANNELS, resolve_channels

logger = logging.getLogger(__name__)

__all__ = ["PEM_ENGINE", "PemOutcome", "pem_refusal", "pem_moments", "run_pem"]

#: The engine PEM runs on (a name of :data:`orchestrator.engines.registry.ENGINES`): it must
#: declare ``linear_in_irregularity`` (the moments are exact only for a linear model) and
#: ``supports_batch`` (every pseudo-excitation column is integrated in one batch).
PEM_ENGINE = "monolithic"


@dataclass
class PemOutcome:
    """What :func:`run_pem` did.

    Attributes
    ----------
    path : Path
    n_wavenumbers : int
        Per field.
    n_columns : int
        Columns integrated (``2 N n_fields + 2``).
    wall_time : float
        [s].
    n_parameter_points : int
        With ``[random.parameters]``: the parameter points of the mixture (0 without).
    """

    path: Path
    n_wavenumbers: int
    n_columns: int
    wall_time: float
    n_parameter_points: int = 0


def check_pem_request(study: Study, out) -> Path:
    """The result file's path, after the checks every PEM run makes before anything runs: an
    HDF5 name (``StudyError('out')``) and a study PEM can give exactly (:func:`pem_refusal`)."""
    path = Path(out)
    if path.suffix not in (".h5", ".hdf5"):
        raise StudyError("out", f"must be an HDF5 file name ending in .h5, got {out}")
    refusal = pem_refusal(study)
    if refusal is not None:
        raise StudyError(*refusal)
    return path


def pem_refusal(study: Study) -> tuple[str, str] | None:
    """Why PEM cannot give this study's moments exactly, or ``None`` if it can.

    PEM needs a random irregularity and a model linear in it. Every model of the project is
    linear today (no wheel–rail separation, linear suspensions and contact); the check reads the
    engine's own declaration, so a future nonlinear engine or option is refused here, before the
    run, and not only by the superposition probe after it.

    Returns
    -------
    (setting, reason) or None
    """
    if not study.track.fields:
        return ("track.irregularity", "is 'none': PEM needs a random irregularity "
                                      "(vertical, alignment, cross-level or all)")
    if study.track.profile:
        return ("track.profile", "adds a deterministic profile; PEM gives the moments of the "
                                 "zero-mean random irregularity only")
    cls = engine_class(PEM_ENGINE)
    if not cls.linear_for(study):
        return ("engine", f"the {cls.name} engine does not declare itself linear in the "
                          "irregularity for this study (e.g. [contact] model = 'hertz': a wheel "
                          "may lift), so pseudo-excitation moments would not be exact")
    if not cls.supports_batch:
        return ("engine", f"the {cls.name} engine does not integrate samples together, which "
                          "the pseudo-excitation columns need")
    return None


def pem_moments(study: Study, channels, n_wavenumbers: int | None = None,
                progress=None, basis: dict | None = None) -> tuple[dict, dict, object]:
    """Mean and per-field variance of channels by PEM on the monolithic engine.

    Parameters
    ----------
    study : Study
    channels : sequence of str
        Channel names (resolved, not patterns).
    n_wavenumbers : int, optional
        N per field; default ``[track] wavenumbers``.
    progress : callable, optional
        ``progress(n_columns_done)``.
    basis : dict, optional
        Filled with the pseudo-excitation responses
        (:func:`track.random_function.pseudo_excitation_moments`).

    Returns
    -------
    mean : dict of str to ndarray, shape (n_steps,)
    variance : dict of str to ndarray, shape (n_fields, n_steps)
    model : track.random_function.RandomFunctionModel
        The quadrature used.

    Raises
    ------
    StudyError
        :func:`pem_refusal`, a bad ``n_wavenumbers``, or a failed superposition check.
    """
    from track.random_function import pseudo_excitation_moments

    refusal = pem_refusal(study)
    if refusal is not None:
        raise StudyError(*refusal)
    if n_wavenumbers is not None and (isinstance(n_wavenumbers, bool)
                                      or int(n_wavenumbers) != n_wavenumbers
                                      or n_wavenumbers < 2):
        raise StudyError("wavenumbers", f"must be an integer >= 2, got {n_wavenumbers!r}")
    model = fixed_frequency_model(study, n_wavenumbers)
    if list(study.output.channels) != list(channels):  # (a sample's parameter values are
        study = study.with_overrides({"output.channels": list(channels)})  # not in its data)
    n_columns = 2 * model.n_total + 2
    # one batch: the per-step cost is one dense bridge solve with all columns as right sides
    engine = make_engine(study, PEM_ENGINE, batch_size=n_columns)
    try:
        mean, variance = pseudo_excitation_moments(
            lambda irr: engine.run_batch(irr, channels=list(channels)), model,
            batch_size=n_columns, progress=progress, basis=basis)
    except ValueError as exc:
        if "not linear" in str(exc):
            raise StudyError("engine", str(exc)) from None
        raise
    return mean, variance, model


def run_pem(study: Study, *, out: str | Path, n_wavenumbers: int | None = None,
            channels=None, progress: bool = True, overwrite: bool = False,
            **mixture) -> PemOutcome:
    """``trainbridge pem``: exact mean and std of the stochastic channels, written to ``out``.

    Parameters
    ----------
    study : Study
    out : str or Path
        Result file (``.h5``), written whole under a temporary name and renamed into place; an
        existing PEM or single-run file is replaced, a PDEM/MCS or foreign file only with
        ``overwrite``.
    n_wavenumbers : int, optional
        N per field; default ``[track] wavenumbers``.
    channels : sequence of str, optional
        Names or patterns; default :data:`orchestrator.analysis.plan.DEFAULT_CHANNELS`.
    progress : bool
        Log the progress.
    overwrite : bool
        Replace a PDEM/MCS or foreign file at ``out``.
    **mixture
        With ``[random.parameters]``: ``parameter_points``, ``parameter_point_set``, ``seed``
        of :func:`orchestrator.analysis.pem_mixture.run_pem_mixture`, which this call becomes.

    Returns
    -------
    PemOutcome
    """
    if study.random is not None:
        from .pem_mixture import run_pem_mixture

        return run_pem_mixture(study, out=out, n_wavenumbers=n_wavenumbers, channels=channels,
                               progress=progress, overwrite=overwrite, **mixture)
    if mixture:
        raise StudyError(next(iter(mixture)), "applies to a study with [random.parameters]")
    path = check_pem_request(study, out)
    names = resolve_channels(study, tuple(channels) if channels else DEFAULT_CHANNELS)
    study = study.with_overrides({"output.channels": names, "engine.name": PEM_ENGINE})
    t0 = time.perf_counter()

    def report(done: int) -> None:
        if progress:
            logger.info("pem: %d columns integrated (%.1f s)", done, time.perf_counter() - t0)

    mean, variance, model = pem_moments(study, names, n_wavenumbers, progress=report)
    wall = time.perf_counter() - t0
    grid = time_grid(study)
    catalogue = channel_catalogue(study.train.n_cars, study.bridge.n_spans)
    meta = {"method": "pem", "point_set": "none", "n_samples": 1, "point_seed": -1,
            "n_wavenumbers": model.n_wavenumbers, "quadrature": f"midpoint-{model.spacing}",
            "samples_wall_time": wall, "statistics_wall_time": 0.0}
    key = json.dumps({"method": "pem", "n_wavenumbers": model.n_wavenumbers,
                      "quadrature": meta["quadrature"]}, sort_keys=True)
    with output_lock(path, "out"):
        check_replaceable(path, overwrite, command="pem", replaceable=("pem",))
        tmp = temporary_path(path)  # written whole, then renamed into place
        writer = ResultWriter(tmp, study_toml=study.stored_toml_text, engine=PEM_ENGINE,
                              coupling=engine_class(PEM_ENGINE).coupling_label(study), time=grid.times,
                              front_position=grid.front_positions,
                              channels={c: (catalogue[c].unit, catalogue[c].description)
                                        for c in names},
                              n_samples=1, attrs=meta, resume=False, precision=64)
        try:
            writer.write_sample(0, mean)
            writer.write_array("wavenumbers", model.omegas)
            writer.write_array("wavenumber_weights", model.weights)
            writer.set_attrs(statistics_settings=key, statistics_complete=False)
            for name in names:
                var = variance[name]
                writer.seal(name)
                writer.swap_statistics(
                    name, {"mean": mean[name], "std": np.sqrt(var.sum(axis=0)),
                           "variance_by_field": var},
                    {"variance_by_field": {"fields": ";".join(model.fields)}}, key)
            writer.set_attrs(statistics_complete=True)
            writer._t_open = time.perf_counter() - wall
        finally:
            writer.close()
        os.replace(tmp, path)
    return PemOutcome(path=path, n_wavenumbers=model.n_wavenumbers,
                      n_columns=2 * model.n_total + 2, wall_time=wall)
