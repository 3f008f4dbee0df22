"""Small exceedance probabilities of a PDEM study's channel, with a 95 % interval.

``trainbridge exceedance PDEM.h5 --channel NAME [--level A ...]`` (:func:`small_exceedance`):
``P(max_t |X(t)| > A)`` over the passage for levels far in the tail (1e-5 and below), from the
result file alone, no engine run. It applies where the file's Θ points give the response's
exact Gaussian paths: the random-function points of a model linear in a Gaussian irregularity.
Then the first excursion is a union of half-spaces in the paths' coefficients whose design
points are closed-form, and importance sampling (Au & Beck, Prob. Eng. Mech. 2001;
:func:`pdem.tails.first_excursion_probability`) resolves probabilities of any size with a few
thousand path evaluations and a coefficient of variation near ``1/√n``. ``method = "paths"``
is the plain Monte Carlo of the same paths (:func:`pdem.tails.exceedance_by_paths`), the
reference it is checked against.

Refused (:class:`~orchestrator.errors.StudyError`, exit 2), with the reason: a file that is not
a PDEM study of the random-function points, an engine not declared linear in the irregularity
for its study (Hertz contact, a measured profile), and a derived index (nonlinear in the paths:
its failure domain is no union of half-spaces).

Why not a library. UQpy's ``SubsetSimulation`` and OpenTURNS' subset and importance-sampling
algorithms treat the failure domain as a black box in the input space; neither knows the
closed-form design points of a linear Gaussian first excursion, which give the estimator its
bounded terms. The estimator is some twenty lines of NumPy on the basis the closure already
holds, tested against closed forms and a direct Monte Carlo (``tests/pdem/test_tails.py``).
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from pdem.tails import GaussianBasis, exceedance_by_paths, first_excursion_probability

from ..config.study import load_study
from ..coupling import indices
from ..engines.registry import engine_class
from ..errors import StudyError
from .limits import channel_limits

__all__ = ["EXCEEDANCE_METHODS", "small_exceedance"]

#: Values of ``method``: importance sampling of the first excursion, or plain paths.
EXCEEDANCE_METHODS = ("importance", "paths")


def _stored_study(text: str):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "study.toml"
        path.write_text(text, encoding="utf-8")
        return load_study(path)


def small_exceedance(path: str | Path, channel: str, levels: Sequence[float] | None = None,
                     method: str = "importance", n_samples: int = 2000,
                     seed: int = 0) -> dict:
    """``P(max_t |X(t)| > level)`` of a channel of a PDEM result file, with its 95 % interval.

    Parameters
    ----------
    path : str or Path
        A PDEM result file of the random-function (``theta``) points.
    channel : str
        A recorded channel of the file (not a derived index).
    levels : sequence of float, optional
        Thresholds in the channel's unit; default the channel's limits
        (:func:`~orchestrator.analysis.limits.channel_limits`).
    method : {"importance", "paths"}
    n_samples : int
        Path evaluations.
    seed : int

    Returns
    -------
    dict
        ``channel``, ``unit``, ``method``, ``n_runs`` (the file's engine runs) and
        ``estimates``: one dict per level (``level``, ``probability``, ``low``, ``high``,
        ``n_samples``, ``cov``, ``method``).

    Raises
    ------
    StudyError
        ``method``, ``samples``, ``channel`` or ``level`` when the estimate does not apply.
    """
    import h5py

    if method not in EXCEEDANCE_METHODS:
        raise StudyError("method", f"must be one of {', '.join(EXCEEDANCE_METHODS)}, got "
                                   f"{method!r}")
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 2:
        raise StudyError("samples", f"must be an integer >= 2, got {n_samples!r}")
    if indices.is_index(channel):
        raise StudyError("channel", f"{channel} is a derived index, nonlinear in the "
                                    "irregularity: its exceedance is no union of half-spaces "
                                    "and has no closed-form design points; its tail is in the "
                                    "file's extreme group (Gaussian paths of its inputs)")
    with h5py.File(path, "r") as f:
        if str(f.attrs.get("method", "")) != "pdem" or str(f.attrs.get("point_set", "")) \
                != "theta":
            raise StudyError("method", f"{path} is not a PDEM study of the random-function "
                                       "points (Θ): only they give the exact Gaussian paths "
                                       "the importance sampling runs on")
        if f"channels/{channel}/samples" not in f:
            raise StudyError("channel", f"{channel} is not a channel of {path} (channels: "
                                        f"{', '.join(f['channels'])})")
        study = _stored_study(str(f.attrs["study"]))
        engine = str(f.attrs["engine"])
        samples = f[f"channels/{channel}/samples"][()]
        probabilities = f["probabilities"][()]
        unit = str(f[f"channels/{channel}"].attrs.get("unit", ""))
    if not engine_class(engine).linear_for(study) or study.track.profile:
        raise StudyError("method", f"the {engine} engine is not linear in the irregularity for "
                                   "this study (e.g. Hertz contact, where a wheel may lift, or "
                                   "a measured track profile): the paths are not Gaussian and "
                                   "the first excursion has no closed-form design points")
    if samples.shape[0] != probabilities.size or np.isnan(samples).any():
        raise StudyError("channel", f"{path} does not hold every point's history of {channel}")
    if levels is None:
        levels = [v for _, v in channel_limits(channel, study)]
        if not levels:
            raise StudyError("level", f"{channel} has no limit: give the levels")
    basis = GaussianBasis({channel: samples}, probabilities, dtype=np.float32)
    peak = float(np.max(np.abs(basis.mean[channel])))
    estimates = []
    for level in levels:
        if not level > peak:
            raise StudyError("level", f"must exceed the mean response's largest |m(t)| = "
                                      f"{peak:.4g} {unit} (beyond it the event is certain), "
                                      f"got {level!r}")
        est = first_excursion_probability(basis, channel, float(level), int(n_samples), seed) \
            if method == "importance" else \
            exceedance_by_paths(basis, channel, float(level), int(n_samples), seed)
        estimates.append({"level": float(level), **asdict(est)})
    return {"file": str(path), "channel": channel, "unit": unit, "method": method,
            "n_runs": int(probabilities.size), "estimates": estimates}
