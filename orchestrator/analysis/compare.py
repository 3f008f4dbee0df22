"""Comparing two result files: the deviations of a PDEM, MCS or PEM file's mean and std curves
from a reference (``trainbridge compare``), and the refusal of comparisons that mean nothing
(different studies, two files of the same method)."""

from __future__ import annotations

import math
import tomllib
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np

from ..io.results import ResultFileError, flatten_study

__all__ = ["compare_results", "comparison_refusal", "COMPARABLE_KEYS"]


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
                                    "track.wavenumber_spacing")


def comparison_refusal(result_path: str | Path, reference_path: str | Path,
                       allow_same_method: bool = False) -> str | None:
    """Why two result files cannot be compared, or ``None``.

    Refused: files of different studies (the first differing settings are named; the keys of
    :data:`COMPARABLE_KEYS` may differ), and, unless ``allow_same_method``, two files of the
    same method (a PDEM file is no reference for another PDEM file).
    """
    import h5py

    with h5py.File(result_path, "r") as fa, h5py.File(reference_path, "r") as fb:
        ma, mb = str(fa.attrs.get("method", "run")), str(fb.attrs.get("method", "run"))
        ta, tb = str(fa.attrs.get("study", "")), str(fb.attrs.get("study", ""))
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
    if ma == mb and not allow_same_method:
        return (f"both files are {ma!r} results: compare a result with a reference of another "
                "method (pem for exact moments, or mcs)")
    return None


def compare_results(pdem_path: str | Path, mcs_path: str | Path,
                    allow_same_method: bool = False) -> dict:
    """Deviations of the mean and std curves of a result from a reference, and their cost ratio.

    For each channel present in both files with ``mean`` and ``std``:
    ``mean_deviation = max_t |mean_a − mean_b| / max_t |mean_b|`` (``b`` = the second file,
    the reference: ``pem``, ``mcs`` or ``pdem``) and the same for ``std``. The files must be of
    one study and, unless ``allow_same_method`` (e.g. one method on two engines), of two
    methods (:func:`comparison_refusal`).

    Returns
    -------
    dict
        ``{"pdem": str, "mcs": str, "result_method": str, "reference_method": str,
        "channels": {name: {"mean_deviation": float, "std_deviation": float}},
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
        wa = float(fa.attrs.get("wall_time", float("nan")))
        wb = float(fb.attrs.get("wall_time", float("nan")))
        methods = (str(fa.attrs.get("method", "run")), str(fb.attrs.get("method", "run")))
    return {"pdem": str(pdem_path), "mcs": str(mcs_path), "result_method": methods[0],
            "reference_method": methods[1], "channels": channels,
            "wall_time_pdem": wa, "wall_time_mcs": wb,
            "wall_time_ratio": wb / wa if wa > 0 else float("nan")}
