"""Comparing two result files: the deviations of a PDEM, MCS or PEM file's mean and std curves
from a reference (``trainbridge compare``), and the refusal of comparisons that mean nothing
(different studies, two files of the same method)."""

from __future__ import annotations

import math
import tomllib
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np

from pdem.extremes import bootstrap_quantiles, weighted_quantiles

from ..io.results import ResultFileError, flatten_study

__all__ = ["compare_results", "comparison_refusal", "maxima_quantiles", "engine_note",
           "exceedance_probabilities",
           "COMPARABLE_KEYS", "MAXIMA_QUANTILES", "MAXIMA_TOLERANCE", "ENGINE_GAP"]

#: The co-simulation's own difference from the monolithic engine in the metric of ``compare``
#: (``max_t |a − b| / max_t |b|``), measured between a PDEM study on each engine of the default
#: study (docs/validation.md, "Cost of the whole study"): the mean curves within 0.13 % (deck
#: acceleration; car-body acceleration 0.09 %), the std curves within 0.01 %. A comparison of
#: files of the two engines cannot resolve method differences below these.
ENGINE_GAP = {"mean": 0.0013, "std": 0.0001}


def engine_note(engines: tuple[str, str]) -> str | None:
    """What a comparison of files of two engines cannot tell apart, or ``None`` (one engine)."""
    a, b = engines
    if not a or not b or a == b:
        return None
    return (f"the result ran on the {a} engine, the reference on the {b} engine: the two "
            f"engines differ by themselves by up to {ENGINE_GAP['mean']:.2%} of the peak in "
            f"the mean curves and {ENGINE_GAP['std']:.2%} in the std curves (measured on the "
            "default study, docs/validation.md); deviations of that size are the engines', "
            "not the method's")


def _relative_deviation(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.max(np.abs(b)))
    dev = float(np.max(np.abs(a - b)))
    return dev / scale if scale > 0 else (0.0 if dev == 0 else math.inf)


#: Study keys that may differ between a result and its reference: how the random field is
#: discretised and sampled, which engine ran it, what was recorded. Any other difference means
#: two different physical studies.
COMPARABLE_KEYS: tuple[str, ...] = ("engine.*", "output.*", "coupling.*", "track.seed",
                                    "track.representation", "track.n_components",
                                    "track.partition", "track.placement", "track.wavenumbers",
                                    "track.wavenumber_spacing", "random.parameter_points",
                                    "random.parameter_point_set")


def comparison_refusal(result_path: str | Path, reference_path: str | Path,
                       allow_same_method: bool = False) -> str | None:
    """Why two result files cannot be compared, or ``None``.

    Refused: files of different studies (the first differing settings are named; the keys of
    :data:`COMPARABLE_KEYS` may differ), and, unless ``allow_same_method``, two files of the
    same method (a PDEM file is no reference for another PDEM file), except a result whose
    extreme values come from another estimator than its samples (an MCS with the control
    variate) against one whose come from its samples (a plain MCS).
    """
    import h5py

    def estimators(f) -> set:
        return {str(g["extreme"].attrs.get("estimator", "samples"))
                for g in f.get("channels", {}).values() if "extreme" in g}

    with h5py.File(result_path, "r") as fa, h5py.File(reference_path, "r") as fb:
        ma, mb = str(fa.attrs.get("method", "run")), str(fb.attrs.get("method", "run"))
        ta, tb = str(fa.attrs.get("study", "")), str(fb.attrs.get("study", ""))
        other_estimator = bool(estimators(fa) - {"samples"}) and estimators(fb) <= {"samples"}
    try:
        da, db = flatten_study(tomllib.loads(ta)), flatten_study(tomllib.loads(tb))
    except tomllib.TOMLDecodeError:
        return "a file's study attribute is not TOML: compare files written by trainbridge"
    keys = sorted(k for k in set(da) | set(db) if da.get(k) != db.get(k)
                  and not any(fnmatchcase(k, p) for p in COMPARABLE_KEYS))
    if keys:
        shown = ", ".join(f"{k} = {da.get(k)!r} in {result_path}, {db.get(k)!r} in "
                          f"{reference_path}" for k in keys[:4])
        return f"the files are of different studies: {shown}"
    if ma == mb and not allow_same_method and not other_estimator:
        return (f"both files are {ma!r} results: compare a result with a reference of another "
                "method (pem for exact moments, or mcs)")
    return None


#: Quantiles of the maximum over the passage that ``compare`` reports.
MAXIMA_QUANTILES = (0.5, 0.9, 0.99)

#: ``compare`` accepts a quantile within this fraction of the reference's, or within the
#: reference's 95 % bootstrap interval where that is wider.
MAXIMA_TOLERANCE = 0.02


def _maxima_estimate(group, probabilities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sample a file's distribution of the maximum rests on, with its weights."""
    if "extreme/closure_maxima" in group:
        values = group["extreme/closure_maxima"][()]
        return values, np.full(values.size, 1.0 / values.size)
    return group["extreme/maxima"][()], probabilities


def maxima_quantiles(result, p_result: np.ndarray, reference,
                     p_reference: np.ndarray) -> dict:
    """Quantiles of the maximum over the passage of a result against a reference.

    Parameters
    ----------
    result, reference : h5py.Group
        ``channels/<name>`` of each file. The estimate of each is its Gaussian-closure maxima
        if it has them, else its samples' maxima with their probabilities; a result that
        stored its own quantiles of these levels (``extreme/quantiles``, the control
        variate's) is compared by them.
    p_result, p_reference : ndarray
        The files' point probabilities.

    Returns
    -------
    dict
        ``quantiles`` (3,), ``result``, ``reference`` [unit], ``deviation`` (relative),
        ``reference_ci95`` (low, high) — the percentile bootstrap of an equally weighted
        reference (an MCS), else ``None`` —, ``tolerance`` (relative: :data:`MAXIMA_TOLERANCE`
        or the interval's half-width, the larger), ``within`` (bool per quantile), and the two
        ``estimators``.
    """
    q = np.array(MAXIMA_QUANTILES)
    va, pa = _maxima_estimate(result, p_result)
    vb, pb = _maxima_estimate(reference, p_reference)
    qa = weighted_quantiles(va, pa, q)
    if "extreme/quantiles" in result and np.allclose(result["extreme/quantile_levels"][()], q):
        qa = result["extreme/quantiles"][()]  # an estimator's own (the control variate's)
    if np.allclose(pb, pb[0], rtol=1e-12, atol=0):
        qb, lo, hi = bootstrap_quantiles(vb, q)
        with np.errstate(divide="ignore", invalid="ignore"):  # a zero quantile: an atom at 0
            half = np.where(qb == 0, 0.0, (hi - lo) / 2 / np.abs(qb))
        ci = [lo.tolist(), hi.tolist()]
    else:
        qb, half, ci = weighted_quantiles(vb, pb, q), np.zeros(q.size), None
    with np.errstate(divide="ignore", invalid="ignore"):  # 0 against 0 (no wheel lifted) agrees
        dev = np.where(qb == 0, np.where(qa == 0, 0.0, np.inf), qa / qb - 1)
    tol = np.maximum(MAXIMA_TOLERANCE, half)
    return {"quantiles": q.tolist(), "result": qa.tolist(), "reference": qb.tolist(),
            "deviation": dev.tolist(), "reference_ci95": ci, "tolerance": tol.tolist(),
            "within": (np.abs(dev) <= tol).tolist(),
            "estimators": [str(g["extreme"].attrs.get("estimator", "samples"))
                           if "extreme/quantiles" in g else
                           "gaussian-closure" if "extreme/closure_maxima" in g else "samples"
                           for g in (result, reference)]}


def _binomial_interval(k: int, n: float) -> tuple[float, float]:
    """Clopper–Pearson 95 % interval of ``k`` exceedances in ``n`` (effective) samples."""
    from scipy.stats import beta

    lo = float(beta.ppf(0.025, k, n - k + 1)) if k > 0 else 0.0
    hi = float(beta.ppf(0.975, k + 1, n - k)) if k < n else 1.0
    return lo, hi


def _exceedance_estimate(group, probabilities: np.ndarray, limit: float) -> dict:
    """``P(max > limit)`` of a file's estimate (:func:`_maxima_estimate`) with its 95 %
    interval: binomial in the number of paths or samples, in the effective sample size
    ``1/Σ P²`` for weighted points."""
    values, weights = _maxima_estimate(group, probabilities)
    p = float(weights @ (values > limit))
    n_eff = 1.0 / float(weights @ weights)
    lo, hi = _binomial_interval(int(round(p * n_eff)), n_eff)
    return {"probability": p, "ci95": [min(lo, p), max(hi, p)],
            "beyond": int(np.count_nonzero(values > limit)), "n": int(values.size)}


def exceedance_probabilities(result, p_result: np.ndarray, reference,
                             p_reference: np.ndarray) -> list[dict]:
    """The exceedance probabilities of a channel's limits, result against reference.

    Parameters are those of :func:`maxima_quantiles` (the limits are the result's
    ``extreme/limits``).

    Returns
    -------
    list of dict
        Per limit: ``label``, ``limit``, ``result`` and ``reference`` (each ``probability``,
        ``ci95``, ``beyond``, ``n``: :func:`_exceedance_estimate`) and ``within``: the
        result's probability lies in the reference's 95 % interval.
    """
    if "extreme/limits" not in result:
        return []
    limits = result["extreme/limits"][()]
    labels = str(result["extreme/limits"].attrs.get("labels", "")).split(";")
    out = []
    for j, limit in enumerate(limits):
        a = _exceedance_estimate(result, p_result, float(limit))
        b = _exceedance_estimate(reference, p_reference, float(limit))
        out.append({"label": labels[j] if j < len(labels) else "", "limit": float(limit),
                    "result": a, "reference": b,
                    "within": bool(b["ci95"][0] <= a["probability"] <= b["ci95"][1])})
    return out


def compare_results(pdem_path: str | Path, mcs_path: str | Path,
                    allow_same_method: bool = False) -> dict:
    """Deviations of the mean and std curves of a result from a reference, and their cost ratio.

    For each channel present in both files with ``mean`` and ``std``:
    ``mean_deviation = max_t |mean_a − mean_b| / max_t |mean_b|`` (``b`` = the second file,
    the reference: ``pem``, ``mcs`` or ``pdem``) and the same for ``std``. The files must be of
    one study and, unless ``allow_same_method`` (e.g. one method on two engines), of two
    methods (:func:`comparison_refusal`).

    Where both files hold the maximum over the passage (PEM files do not), the quantiles
    :data:`MAXIMA_QUANTILES` of it are compared too (:func:`maxima_quantiles`), and the
    exceedance probabilities of the channel's limits against the reference's 95 % interval
    (:func:`exceedance_probabilities`).

    Returns
    -------
    dict
        ``{"pdem": str, "mcs": str, "result_method": str, "reference_method": str,
        "channels": {name: {"mean_deviation": float, "std_deviation": float}},
        "maxima": {name: :func:`maxima_quantiles`},
        "exceedance": {name: :func:`exceedance_probabilities`} (channels with limits),
        "engines": (str, str),
        "engine_note": str or None (:func:`engine_note`),
        "wall_time_pdem": float, "wall_time_mcs": float, "wall_time_ratio": float}``
        (``pdem``/``mcs`` name the result and the reference; ratio = reference / result).

    Raises
    ------
    ResultFileError
        The comparison means nothing (the message says why).
    """
    import h5py

    reason = comparison_refusal(pdem_path, mcs_path, allow_same_method)
    if reason is not None:
        raise ResultFileError(f"cannot compare {pdem_path} with {mcs_path}: {reason}")
    with h5py.File(pdem_path, "r") as fa, h5py.File(mcs_path, "r") as fb:
        ta, tb = fa["time"][()], fb["time"][()]
        if ta.shape != tb.shape or not np.allclose(ta, tb, rtol=0, atol=1e-12):
            raise ResultFileError(f"{pdem_path} and {mcs_path} have different time grids "
                                  f"({ta.size} and {tb.size} steps): compare runs of one study")
        common = [n for n in fa["channels"] if n in fb["channels"]
                  and "mean" in fa[f"channels/{n}"] and "mean" in fb[f"channels/{n}"]]
        if not common:
            raise ResultFileError(f"{pdem_path} and {mcs_path} share no channel with statistics "
                                  "(run `trainbridge pdem` / `mcs` to completion first)")
        channels = {}
        for n in common:
            channels[n] = {
                "mean_deviation": _relative_deviation(fa[f"channels/{n}/mean"][()],
                                                      fb[f"channels/{n}/mean"][()]),
                "std_deviation": _relative_deviation(fa[f"channels/{n}/std"][()],
                                                     fb[f"channels/{n}/std"][()]),
            }
        maxima = {n: maxima_quantiles(fa[f"channels/{n}"], fa["probabilities"][()],
                                      fb[f"channels/{n}"], fb["probabilities"][()])
                  for n in common if "extreme/maxima" in fa[f"channels/{n}"]
                  and "extreme/maxima" in fb[f"channels/{n}"]}
        exceedance = {n: exceedance_probabilities(fa[f"channels/{n}"], fa["probabilities"][()],
                                                  fb[f"channels/{n}"], fb["probabilities"][()])
                      for n in maxima}
        wa = float(fa.attrs.get("wall_time", float("nan")))
        wb = float(fb.attrs.get("wall_time", float("nan")))
        methods = (str(fa.attrs.get("method", "run")), str(fb.attrs.get("method", "run")))
        engines = (str(fa.attrs.get("engine", "")), str(fb.attrs.get("engine", "")))
    return {"pdem": str(pdem_path), "mcs": str(mcs_path), "result_method": methods[0],
            "reference_method": methods[1], "channels": channels, "maxima": maxima,
            "exceedance": {n: rows for n, rows in exceedance.items() if rows},
            "engines": engines, "engine_note": engine_note(engines),
            "wall_time_pdem": wa, "wall_time_mcs": wb,
            "wall_time_ratio": wb / wa if wa > 0 else float("nan")}
