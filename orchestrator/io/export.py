"""Export a result file to CSV or MATLAB, and summarise it (``trainbridge export``, ``info``).

What is exported, for each selected channel (``fnmatch`` patterns over the file's channels):

* the time histories of every sample, with ``time`` [s] and ``front_position`` [m] — of a
  single run always, of a PDEM or MCS study only when asked (``samples=True``, ``--samples``):
  as CSV they are about :data:`CSV_BYTES_PER_VALUE` bytes a value, 35 MB a channel of the
  paper's case, and the statistics below are what a report needs;
* the moments ``mean`` and ``std`` (PDEM and MCS files);
* the GPDEE density at chosen train-front positions (PDEM files with a density), read at the
  stored instant nearest to each position;
* the extreme-value table: each limit with ``P(W > limit)`` from the extreme-value density and
  from the samples, and the extreme value's density and distribution.

Units: SI everywhere, as in the result file (a CSV holds the values the HDF5 file holds, to the
last digit; the figures' mm and kN are a display choice). Every numeric CSV column names its unit
in its header, ``name [unit]``: ``time [s]``, ``car1.body.az_mean [m/s^2]``, a density
``[1/m]``, a dimensionless quantity ``[1]``; in ``extremes.csv``, where each row is another
channel, ``[unit]`` refers to the row's ``unit`` column.

CSV (:func:`export_csv`) writes one directory: ``<channel>_samples.csv`` (columns ``time``,
``front_position``, ``sample_0`` …), ``moments.csv`` (``time``, ``front_position``,
``<channel>_mean``, ``<channel>_std`` …), ``<channel>_pdf.csv`` (``<channel>`` grid, then one
column per position), ``<channel>_extreme.csv`` (``grid``, ``pdf``, ``cdf``) and
``extremes.csv`` (one row per channel and limit). MAT (:func:`export_mat`, ``scipy.io.savemat``)
writes one file with the variables ``time``, ``front_position``, ``study`` (TOML text),
``units`` (a struct: the unit of ``time`` and ``front_position``) and a struct ``channels`` with
one field per channel (dots replaced by underscores; its ``name`` field holds the original name,
``unit`` the channel's unit and ``units`` a struct with the unit of each of its fields, the
``extreme`` struct's included).
"""

from __future__ import annotations

import csv
import logging
from collections.abc import Sequence
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np

from ..errors import StudyError

logger = logging.getLogger(__name__)

__all__ = ["read_export", "export_csv", "export_mat", "result_info", "mat_name", "slice_positions",
           "samples_by_default", "samples_size", "inverse_unit", "CSV_BYTES_PER_VALUE"]

#: Bytes per value of a sample history as CSV (Python's shortest round-trip repr of a float32
#: history widened to float64, with its comma): measured 19.5 on the paper's case, 35 MB for
#: one channel of 301 samples × 5977 steps.
CSV_BYTES_PER_VALUE = 19.5


def inverse_unit(unit: str) -> str:
    """The unit of a density of a quantity in ``unit``: ``m`` → ``1/m``, ``m/s^2`` →
    ``1/(m/s^2)``, ``1`` → ``1``."""
    if unit in ("1", ""):
        return "1"
    return f"1/{unit}" if all(c not in unit for c in "/* ") else f"1/({unit})"


def _h(label: str, unit: str) -> str:
    return f"{label} [{unit or '1'}]"


def samples_by_default(path: str | Path) -> bool:
    """Whether an export writes the sample histories unless told: yes for a single run (its
    history is the result), no for PDEM, MCS and PEM files."""
    import h5py

    with h5py.File(path, "r") as f:
        return str(f.attrs.get("method", "run")) == "run"


def samples_size(path: str | Path, channels: Sequence[str] | None = None) -> tuple[int, float]:
    """Number of stored history values of the selected channels and their estimated CSV size
    [bytes] (:data:`CSV_BYTES_PER_VALUE`)."""
    import h5py

    with h5py.File(path, "r") as f:
        names = _select(list(f["channels"]), channels, path)
        n = sum(int(np.prod(f[f"channels/{c}/samples"].shape)) for c in names
                if "samples" in f[f"channels/{c}"])
    return n, n * CSV_BYTES_PER_VALUE


def _select(available: list[str], channels: Sequence[str] | None, path) -> list[str]:
    if channels is None:
        return available
    names: list[str] = []
    for pattern in channels:
        hits = [n for n in available if fnmatchcase(n, pattern)]
        if not hits:
            raise StudyError("channels", f"{pattern!r} matches no channel of {path} "
                                         f"(it has {', '.join(available[:4])}, ...)")
        names += [n for n in hits if n not in names]
    return names


def mat_name(channel: str) -> str:
    """A MATLAB field name for a channel: ``"car1.body.az"`` → ``"car1_body_az"``."""
    return channel.replace(".", "_")


def slice_positions(front: np.ndarray, n: int = 4,
                    bridge_length: float | None = None) -> np.ndarray:
    """Train-front positions for the density slices, shape (n,).

    With ``bridge_length``: ``L/n, 2L/n, ..., L`` (the front on the bridge, clipped to the run);
    without: evenly inside the run.
    """
    lo, hi = float(front[0]), float(front[-1])
    if bridge_length:
        return np.clip(bridge_length * np.arange(1, n + 1) / n, lo, hi)
    return lo + (hi - lo) * (np.arange(1, n + 1) / (n + 1))


def read_export(path: str | Path, channels: Sequence[str] | None = None,
                positions: Sequence[float] | None = None, samples: bool = True) -> dict:
    """Everything :func:`export_csv` and :func:`export_mat` write, read from a result file.

    Parameters
    ----------
    path : str or Path
        A result file of any command (run, pdem, mcs).
    channels : sequence of str, optional
        Channel names or ``fnmatch`` patterns (default: every channel).
    positions : sequence of float, optional
        Train-front positions [m] of the exported densities (default: the figures'
        :func:`slice_positions`).
    samples : bool
        Read the sample histories (else ``samples`` is absent).

    Returns
    -------
    dict
        ``time``, ``front_position``, ``study``, ``method`` and ``channels``: name → dict with
        ``unit``, ``description``, ``samples`` ``(n_samples, n_steps)`` and, when present,
        ``mean``, ``std``, ``pdf_grid``, ``pdf_positions`` (the stored instants' front
        positions), ``pdf`` ``(n_grid, n_positions)``, ``extreme`` (``grid``, ``pdf``, ``cdf``,
        ``limits``, ``labels``, ``exceedance``, ``exceedance_samples``, ``mean``, ``std``).

    Raises
    ------
    ValueError
        A pattern matches no channel of the file.
    """
    import h5py

    with h5py.File(path, "r") as f:
        names = _select(list(f["channels"]), channels, path)
        front = f["front_position"][()]
        out = {"time": f["time"][()], "front_position": front,
               "study": str(f.attrs.get("study", "")),
               "method": str(f.attrs.get("method", "run")), "channels": {}}
        bridge_length = None
        try:
            import tomllib

            bridge = tomllib.loads(out["study"]).get("bridge", {})
            bridge_length = float(bridge["n_spans"]) * float(bridge["span_length"])
        except (KeyError, TypeError, ValueError):
            pass
        wanted = None if positions is None else np.asarray(positions, dtype=float)
        for name in names:
            g = f[f"channels/{name}"]
            ch: dict = {"unit": str(g.attrs.get("unit", "")),
                        "description": str(g.attrs.get("description", ""))}
            if samples and "samples" in g:
                ch["samples"] = g["samples"][()]
            for key in ("mean", "std"):
                if key in g:
                    ch[key] = g[key][()]
            if "pdf" in g:
                xs = g["pdf_front_position"][()]
                pos = slice_positions(front, bridge_length=bridge_length) if wanted is None \
                    else wanted
                rows = [int(np.argmin(np.abs(xs - x))) for x in pos]
                ch["pdf_grid"] = g["pdf_grid"][()]
                ch["pdf_positions"] = xs[rows]
                ch["pdf"] = g["pdf"][()][rows].T
            if "extreme" in g:
                e = g["extreme"]
                ch["extreme"] = {k: e[k][()] for k in ("grid", "pdf", "cdf", "limits",
                                                       "exceedance", "exceedance_samples")
                                 if k in e}
                ch["extreme"]["labels"] = [s for s in str(e["limits"].attrs.get("labels", ""))
                                           .split(";") if s]
                ch["extreme"]["mean"] = float(e.attrs.get("mean", np.nan))
                ch["extreme"]["std"] = float(e.attrs.get("std", np.nan))
            out["channels"][name] = ch
    return out


def _write_csv(path: Path, header: Sequence[str], columns: Sequence[np.ndarray]) -> Path:
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns])
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(data.tolist())
    return path


def export_csv(path: str | Path, out_dir: str | Path, channels: Sequence[str] | None = None,
               positions: Sequence[float] | None = None,
               samples: bool | None = None) -> list[Path]:
    """Write a result file as CSV files into ``out_dir`` (layout and units: module docstring).

    Values are written with Python's shortest round-trip representation (no loss), in SI units
    named in every header. ``samples``: write the histories (default
    :func:`samples_by_default`: a single run's, not a study's).

    Returns
    -------
    list of Path
        The files written.
    """
    if samples is None:
        samples = samples_by_default(path)
    data = read_export(path, channels, positions, samples=samples)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t, x = data["time"], data["front_position"]
    written = []
    axes = [_h("time", "s"), _h("front_position", "m")]
    moments_header, moments_cols = list(axes), [t, x]
    table = []
    for name, ch in data["channels"].items():
        unit = ch["unit"] or "1"
        if "samples" in ch:
            s = ch["samples"]
            written.append(_write_csv(out / f"{name}_samples.csv",
                                      axes + [_h(f"sample_{q}", unit) for q in range(s.shape[0])],
                                      [t, x, *s]))
        if "mean" in ch:
            moments_header += [_h(f"{name}_mean", unit), _h(f"{name}_std", unit)]
            moments_cols += [ch["mean"], ch["std"]]
        if "pdf" in ch:
            header = [_h(name, unit)] + [_h(f"pdf_front_{p:.3f}m", inverse_unit(unit))
                                         for p in ch["pdf_positions"]]
            written.append(_write_csv(out / f"{name}_pdf.csv", header,
                                      [ch["pdf_grid"], *ch["pdf"].T]))
        ev = ch.get("extreme")
        if ev is not None:
            written.append(_write_csv(out / f"{name}_extreme.csv",
                                      [_h("grid", unit), _h("pdf", inverse_unit(unit)),
                                       _h("cdf", "1")], [ev["grid"], ev["pdf"], ev["cdf"]]))
            for j, limit in enumerate(ev["limits"]):
                table.append([name, ch["unit"], ev["labels"][j] if j < len(ev["labels"]) else "",
                              repr(float(limit)), repr(float(ev["exceedance"][j])),
                              repr(float(ev["exceedance_samples"][j])), repr(ev["mean"]),
                              repr(ev["std"])])
    if len(moments_cols) > 2:
        written.append(_write_csv(out / "moments.csv", moments_header, moments_cols))
    if table:
        p = out / "extremes.csv"
        with p.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["channel", "unit", "limit_label", "limit [unit]", "exceedance [1]",
                             "exceedance_samples [1]", "extreme_mean [unit]",
                             "extreme_std [unit]"])
            writer.writerows(table)
        written.append(p)
    logger.debug("wrote %d CSV files to %s", len(written), out)
    return written


def _field_units(entry: dict, unit: str) -> dict:
    """The unit of each numeric field of a channel's (or its extreme value's) struct."""
    per = {"samples": unit, "mean": unit, "std": unit, "pdf_grid": unit, "grid": unit,
           "limits": unit, "pdf_positions": "m", "pdf": inverse_unit(unit), "cdf": "1",
           "exceedance": "1", "exceedance_samples": "1"}
    return {k: per[k] for k in entry if k in per}


def export_mat(path: str | Path, out_file: str | Path, channels: Sequence[str] | None = None,
               positions: Sequence[float] | None = None, samples: bool | None = None) -> Path:
    """Write a result file as one MATLAB ``.mat`` file (``scipy.io.savemat``, format 5), with
    the unit of every field (module docstring). ``samples`` as in :func:`export_csv`.

    Returns
    -------
    Path
    """
    from scipy.io import savemat

    if samples is None:
        samples = samples_by_default(path)
    data = read_export(path, channels, positions, samples=samples)
    structs = {}
    for name, ch in data["channels"].items():
        unit = ch["unit"] or "1"
        entry = {k: v for k, v in ch.items() if k != "extreme"}
        entry["name"] = name
        entry["units"] = _field_units(entry, unit)
        if "extreme" in ch:
            ev = dict(ch["extreme"])
            ev["labels"] = np.array(ev["labels"], dtype=object)
            ev["units"] = {**_field_units(ev, unit), "mean": unit, "std": unit}
            entry["extreme"] = ev
        structs[mat_name(name)] = entry
    target = Path(out_file)
    target.parent.mkdir(parents=True, exist_ok=True)
    savemat(target, {"time": data["time"], "front_position": data["front_position"],
                     "study": data["study"], "method": data["method"],
                     "units": {"time": "s", "front_position": "m"}, "channels": structs},
            do_compression=True, oned_as="column")
    logger.debug("wrote %s", target)
    return target


def result_info(path: str | Path) -> dict:
    """A summary of a result file: study, method, channels with their datasets, wall times.

    Returns
    -------
    dict
        ``path``, ``size_bytes``, ``version``, ``method`` (``run`` for a single run),
        ``engine``, ``coupling``, ``point_set``, ``n_samples``, ``done``, ``n_steps``,
        ``duration_s``, ``study`` (speed, cars, spans, irregularity, PSD), ``wall_time``,
        ``samples_wall_time``, ``statistics_wall_time`` [s] (NaN if absent) and ``channels``:
        name → {``unit``, ``datasets``: {name: shape}}.
    """
    import tomllib

    import h5py

    p = Path(path)
    with h5py.File(p, "r") as f:
        a = f.attrs
        try:
            study = tomllib.loads(str(a.get("study", "")))
        except tomllib.TOMLDecodeError:
            study = {}
        train, track, bridge = (study.get(k, {}) for k in ("train", "track", "bridge"))
        t = f["time"][()]
        channels = {}
        for name, g in f["channels"].items():
            sets = {}
            g.visititems(lambda key, obj: sets.__setitem__(key, tuple(obj.shape))
                         if isinstance(obj, h5py.Dataset) else None)
            channels[name] = {"unit": str(g.attrs.get("unit", "")), "datasets": sets}
        done = f["done"][()] if "done" in f else np.ones(1, dtype=bool)
        return {
            "path": str(p), "size_bytes": p.stat().st_size,
            "version": str(a.get("version", "")), "method": str(a.get("method", "run")),
            "engine": str(a.get("engine", "")), "coupling": str(a.get("coupling", "")),
            "point_set": str(a.get("point_set", "")),
            "n_samples": int(done.size), "done": int(done.sum()),
            "n_steps": int(t.size), "duration_s": float(t[-1] - t[0]) if t.size else 0.0,
            "study": {"speed_kmh": train.get("speed_kmh"), "cars": train.get("cars"),
                      "n_spans": bridge.get("n_spans"), "span_length": bridge.get("span_length"),
                      "irregularity": track.get("irregularity"), "psd": track.get("psd")},
            **{key: float(a.get(key, np.nan))
               for key in ("wall_time", "samples_wall_time", "statistics_wall_time")},
            "channels": channels,
        }
