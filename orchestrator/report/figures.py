"""Figures of PDEM and MCS result files (PNG, report quality), against the train-front position.

For each stochastic channel of a result file (layout: :mod:`orchestrator.analysis.stochastic`):

* ``<channel>_density.png`` — like the paper's Figs. 4–6, zoomed to where the probability is:
  (a) the *standardised* density ``σ(t) p(μ(t) + u σ(t), t)`` as a 3D surface over
  (train-front position, ``u``), which shows the shape of the distribution at every instant on
  one scale (a Gaussian response is the same ridge of height 0.40 everywhere); (b) contours of
  the density of the deviation from the mean ``x − μ(t)`` in the channel's unit, with its 1 % and
  99 % quantiles, on the range of its 0.1–99.9 % quantiles; (c) the mean with the 1–99 % band
  and (d) the standard deviation (PDEM, with the MCS curves overlaid when an MCS file is given).
  Instants where the response is (almost) deterministic, a standard deviation below 1 % of its
  peak (the train not yet on the span) or below one grid cell, have no standardised density
  and are left blank.
  The density is the GPDEE's where the file holds one; for a channel without (the running-safety
  and comfort indices by default) it is an MCS file's histogram of every sample, or the
  probability-weighted Gaussian kernel density of a PDEM file's samples, and panel (a) says
  which. A channel with no
  density at all gets ``<channel>_moments.png`` with (c) and (d) only;
* ``<channel>_pdf_slices.png`` — like Fig. 8: the density at chosen instants, with the weighted
  kernel density of the samples and, when an MCS file is given, its histogram at the same
  instant; every panel has the same width, on one shared axis when the distributions overlap;
* ``<channel>_extreme.png`` — the distribution of the extreme value ``max_t |X|`` over the
  passage on the range of its 0.1–99.9 % quantiles, with its estimator named, the maxima it rests
  on marked under the axis, the limits drawn where they fall in range and named where they do
  not, and each exceedance probability with its binomial standard error, or marked as not
  resolved when fewer than :data:`RESOLVED_COUNT` of the points (or closure paths) lie beyond.

An MCS file alone gives (c), (d), the density from its histogram and the extreme-value figure.
Axis labels name the channel's quantity (:func:`quantity_label`: a car body is displaced, a deck
deflects) in the units an engineer reads (:func:`display_unit`: mm, kN).
"""

from __future__ import annotations

import logging
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..coupling.indices import is_index, peak_over_passage
from ..io.export import slice_positions

if TYPE_CHECKING:
    from pdem.study import WorkerPool

logger = logging.getLogger(__name__)

__all__ = ["plot_stochastic", "display_unit", "quantity_label", "density_quantiles",
           "RESOLVED_COUNT", "DETERMINISTIC_STD"]

#: An exceedance probability is resolved when at least this many points (or Gaussian-closure
#: paths) lie beyond the limit: the binomial standard error is then at most 1/√10 ≈ 32 % of it.
RESOLVED_COUNT = 10

#: Instants whose standard deviation is below this fraction of its peak (or below one grid
#: cell) have no standardised density (the response is deterministic there: the train is not on
#: the span yet).
DETERMINISTIC_STD = 0.01

#: Quantity of a channel by its last name part; displacements depend on the body (below).
_QUANTITY = {"az": "vertical acceleration", "ay": "lateral acceleration",
             "aroll": "roll acceleration", "ayaw": "yaw acceleration",
             "apitch": "pitch acceleration", "roll": "roll angle", "yaw": "yaw angle",
             "pitch": "pitch angle", "Fz": "vertical wheel load", "Fy": "lateral wheelset force",
             "Mx": "wheelset roll moment", "Q_over_P": "derailment quotient Q/P",
             "unloading": "wheel unloading ratio ΔP/P",
             "lateral_force": "wheelset lateral force ΣY",
             "sperling_z": "Sperling ride index W_z (vertical)",
             "sperling_y": "Sperling ride index W_z (lateral)",
             "comfort": "EN 12299 comfort index N"}

#: SI unit → (factor, unit shown): the units a bridge engineer reads (mm, kN).
_DISPLAY = {"m": (1e3, "mm"), "N": (1e-3, "kN"), "N*m": (1e-3, "kN*m"), "1": (1.0, "–")}


def quantity_label(name: str, description: str = "") -> str:
    """What a channel measures, for axis labels: ``bridge.span1.mid.z`` → "vertical deflection",
    ``car1.body.z`` → "vertical displacement" (a deck deflects, a car body is displaced)."""
    parts = name.split(".")
    last = parts[-1]
    if last in ("z", "y"):
        direction = "vertical" if last == "z" else "lateral"
        return f"{direction} {'deflection' if parts[0].startswith('bridge') else 'displacement'}"
    if last in _QUANTITY:
        return _QUANTITY[last]
    text = description.split("[")[0].strip()
    return text.rsplit(": ", 1)[-1] if text else "response"


def _unit(unit: str) -> str:
    return unit.replace("^2", "²").replace("*", "·")


def display_unit(unit: str) -> tuple[float, str]:
    """Factor and label of the unit a channel is plotted in: metres as mm, newtons as kN."""
    factor, shown = _DISPLAY.get(unit, (1.0, unit))
    return factor, _unit(shown)


def _density_unit(unit: str) -> str:
    return "1" if unit == "–" else f"1/{unit}" if " " not in unit and "/" not in unit \
        else f"1/({unit})"


def _with_unit(text: str, unit: str) -> str:
    return text if unit == "–" else f"{text} [{unit}]"


def density_quantiles(grid: np.ndarray, pdf: np.ndarray, q) -> np.ndarray:
    """Quantiles of densities on a uniform grid, each row normalised to its own mass.

    Parameters
    ----------
    grid : ndarray, shape (n_grid,)
        Cell centres.
    pdf : ndarray, shape (n_rows, n_grid) or (n_grid,)
    q : array_like, shape (m,)

    Returns
    -------
    ndarray, shape (n_rows, m) (or (m,) for one row)
    """
    rows = np.atleast_2d(np.clip(pdf, 0.0, None))
    dx = float(grid[1] - grid[0])
    edges = np.concatenate([grid - 0.5 * dx, [grid[-1] + 0.5 * dx]])
    cdf = np.concatenate([np.zeros((rows.shape[0], 1)), np.cumsum(rows, axis=1)], axis=1)
    total = cdf[:, -1:]
    cdf = np.divide(cdf, total, out=np.zeros_like(cdf), where=total > 0)
    out = np.array([[np.interp(p, c, edges) for p in np.atleast_1d(q)] for c in cdf])
    return out if np.ndim(pdf) > 1 else out[0]


def _title(name: str, description: str) -> str:
    return f"{name} — {description.split('[')[0].strip()}" if description else name


def _read(path: str | Path) -> dict:
    import h5py

    out: dict = {"path": Path(path), "channels": {}}
    with h5py.File(path, "r") as f:
        out["method"] = str(f.attrs.get("method", "pdem"))
        out["time"] = f["time"][()]
        out["front"] = f["front_position"][()]
        out["probabilities"] = f["probabilities"][()] if "probabilities" in f else None
        # a product design's parameter points: the closure is then a mixture over them
        out["parameter_points"] = int(f.attrs["parameter_points"]) \
            if f.attrs.get("design") == "product" and "parameter_points" in f.attrs else None
        try:
            bridge = tomllib.loads(str(f.attrs.get("study", ""))).get("bridge", {})
            out["bridge_length"] = float(bridge["n_spans"]) * float(bridge["span_length"])
        except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError):
            out["bridge_length"] = None
        for name, g in f["channels"].items():
            ch = {"unit": str(g.attrs.get("unit", "")),
                  "description": str(g.attrs.get("description", ""))}
            for key in ("mean", "std", "pdf", "pdf_grid", "pdf_time", "pdf_front_position",
                        "hist", "hist_edges", "hist_time", "hist_front_position"):
                if key in g:
                    ch[key] = g[key][()]
            if "extreme" in g:
                e = g["extreme"]
                ch["extreme"] = {k: e[k][()] for k in e}
                ch["extreme"]["labels"] = [s for s in str(e["limits"].attrs.get("labels", ""))
                                           .split(";") if s]
                ch["extreme"]["estimator"] = str(e.attrs.get("estimator", "samples"))
            if "variance_split" in g:  # random parameters: Var = E[Var | θ] + Var[E | θ]
                ch["variance_split"] = {k: g["variance_split"][k][()]
                                        for k in ("total", "irregularity", "parameters")}
            # the figures read only the columns they show (_columns), never the whole histories
            ch["samples"] = f"channels/{name}/samples" if "samples" in g else None
            ch["n_kept"] = int(g["samples"].shape[0]) if "samples" in g else 0
            out["channels"][name] = ch
    return out


def _columns(path: Path, dataset: str, steps: list[int]) -> np.ndarray:
    """Columns ``steps`` of a stored ``(n_samples, n_steps)`` dataset, shape
    (n_samples, len(steps)), read chunk by chunk (memory: the columns, not the file)."""
    import h5py

    with h5py.File(path, "r") as f:
        ds = f[dataset]
        out = np.empty((ds.shape[0], len(steps)))
        rows = max(1, ds.chunks[0] if ds.chunks else 1) * 64
        for r in range(0, ds.shape[0], rows):
            block = ds[r:r + rows]
            out[r:r + block.shape[0]] = block[:, steps]
    return out


def _density_source(data: dict, ch: dict) -> dict | None:
    """The density a channel's figures show: the GPDEE's, else an MCS file's histogram (of
    every sample), else the weighted kernel density of the stored samples (a PDEM file keeps
    them all); ``None`` if none.

    Returns
    -------
    dict or None
        ``grid`` (n_grid,) and ``pdf`` (n_times, n_grid) [SI], ``time``, ``front`` (n_times,),
        ``label`` (where the density comes from).
    """
    if "pdf" in ch:
        return {"grid": ch["pdf_grid"], "pdf": ch["pdf"], "time": ch["pdf_time"],
                "front": ch["pdf_front_position"], "label": "GPDEE"}
    if "hist" in ch:  # an MCS: the histogram of every sample, not only of the kept ones
        edges = ch["hist_edges"]
        return {"grid": 0.5 * (edges[:-1] + edges[1:]), "pdf": ch["hist"],
                "time": ch["hist_time"], "front": ch["hist_front_position"],
                "label": "MCS histogram"}
    probabilities = data["probabilities"]
    n_kept = ch["n_kept"]
    if ch["samples"] is not None and probabilities is not None \
            and n_kept == probabilities.size and n_kept >= 2:
        from pdem.gpdee import weighted_kde

        steps = np.unique(np.linspace(0, data["time"].size - 1, 200).astype(int))
        x = _columns(data["path"], ch["samples"], steps.tolist())
        lo, hi = float(x.min()), float(x.max())
        pad = 0.1 * ((hi - lo) or 1.0)
        grid = np.linspace(lo - pad, hi + pad, 201)
        pdf = np.array([weighted_kde(x[:, j], probabilities, grid) for j in range(steps.size)])
        return {"grid": grid, "pdf": pdf, "time": data["time"][steps],
                "front": data["front"][steps],
                "label": f"weighted KDE of the {n_kept} samples"}
    return None


def _draw_density_panels(fig, ch: dict, density: dict, scale: float, unit: str, qty: str,
                         front: np.ndarray, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Panels (a) standardised surface and (b) centred contours; returns the 1 % and 99 %
    quantile curves at the density instants [display unit] for panel (c)."""
    from matplotlib.ticker import MaxNLocator

    dunit = _density_unit(unit)
    grid = scale * density["grid"]
    pdf = density["pdf"] / scale
    xpos, tk = density["front"], density["time"]
    mean = scale * np.interp(tk, time, ch["mean"])
    std = scale * np.interp(tk, time, ch["std"])
    # no shape to standardise where the response is deterministic or narrower than a cell
    cell = float(grid[1] - grid[0])
    random = (std > DETERMINISTIC_STD * max(float(std.max()), 1e-300)) & (std > cell)
    q = density_quantiles(grid, pdf, (0.001, 0.01, 0.99, 0.999))

    # (a) standardised density: σ p(μ + u σ), the shape of the distribution at every instant
    ax = fig.add_subplot(2, 2, 1, projection="3d")
    u_lo = float(np.min((q[random, 0] - mean[random]) / std[random])) if random.any() else -4.0
    u_hi = float(np.max((q[random, 3] - mean[random]) / std[random])) if random.any() else 4.0
    u_lo, u_hi = max(u_lo, -6.0) - 0.3, min(u_hi, 6.0) + 0.3
    u = np.linspace(u_lo, u_hi, 121)
    if random.any():
        xs = xpos[random]
        surface = np.array([s * np.interp(m + u * s, grid, p, left=0.0, right=0.0)
                            for p, m, s in zip(pdf[random], mean[random], std[random])])
        X, Y = np.meshgrid(xs, u, indexing="ij")
        ax.plot_surface(X, Y, surface, cmap="viridis", vmin=0.0, vmax=float(surface.max()),
                        linewidth=0, antialiased=True, rcount=min(100, xs.size),
                        ccount=min(60, u.size))
        ax.set_xlim(float(xpos[0]), float(xpos[-1]))
        # an explicit z-range from the data, never a degenerate one (a flat range makes the
        # 3D projection matrix unbounded)
        ax.set_zlim(0.0, 1.05 * max(float(surface.max()), 1e-3))
    ax.set_ylim(u_lo, u_hi)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize=7, pad=1)
    ax.set_xlabel("train-front position [m]", fontsize=8, labelpad=4)
    ax.set_ylabel("u = (x − mean) / std", fontsize=8, labelpad=6)
    ax.set_zlabel("std × PDF [1]", fontsize=8, labelpad=6)
    ax.set_title(f"(a) standardised density ({density['label']})", fontsize=10)

    # (b) the density of the deviation from the mean, in the channel's unit
    ax = fig.add_subplot(2, 2, 2)
    dev = np.linspace(float(np.min(q[random, 0] - mean[random])) if random.any() else -1.0,
                      float(np.max(q[random, 3] - mean[random])) if random.any() else 1.0, 161)
    span = float(dev[-1] - dev[0]) or 1.0
    dev = np.linspace(dev[0] - 0.1 * span, dev[-1] + 0.1 * span, dev.size)
    centred = np.array([np.interp(m + dev, grid, p, left=0.0, right=0.0)
                        for p, m in zip(pdf, mean)])
    centred[~random] = np.nan
    finite = centred[random]
    cap = float(np.percentile(finite.max(axis=1), 99)) if finite.size else 1.0
    cap = cap if cap > 0 else 1.0
    levels = np.linspace(0.0, cap, 16)
    cs = ax.contourf(xpos, dev, np.ma.masked_invalid(centred).T, levels=levels, cmap="viridis",
                     extend="max")
    cbar = fig.colorbar(cs, ax=ax, label=f"PDF [{dunit}]")
    cbar.set_ticks([v for v in MaxNLocator(5).tick_values(0.0, cap) if v <= cap])
    for j, style in ((1, (0, (4, 3))), (2, (0, (4, 3)))):
        curve = np.where(random, q[:, j] - mean, np.nan)
        ax.plot(xpos, curve, color="white", ls=style, lw=0.8, alpha=0.8,
                label="1 % and 99 % quantiles" if j == 1 else None)
    ax.set_xlim(float(xpos[0]), float(xpos[-1]))
    ax.set_ylim(float(dev[0]), float(dev[-1]))
    ax.set_xlabel("train-front position [m]")
    ax.set_ylabel(_with_unit(f"{qty} − mean", unit))
    ax.set_title("(b) density of the deviation from the mean", fontsize=10)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.6)
    return np.where(random, q[:, 1], np.nan), np.where(random, q[:, 2], np.nan)


def _density_figure(plt, data: dict, name: str, ch: dict, ref: dict | None):
    """The density figure of one channel and its file stem (``_density`` or ``_moments``)."""
    scale, unit = display_unit(ch["unit"])
    qty = quantity_label(name, ch["description"])
    front = data["front"]
    other = ref["channels"].get(name) if ref is not None else None
    density = _density_source(data, ch)
    fig = plt.figure(figsize=(12, 9) if density else (12, 4.5), constrained_layout=True)
    rows = 2 if density else 1
    band = None
    if density is not None:
        band = (density["front"], *_draw_density_panels(fig, ch, density, scale, unit, qty,
                                                          front, data["time"]))
    label_a = data["method"].upper()
    for k, (key, title) in enumerate((("mean", "(c) mean"), ("std", "(d) standard deviation"))):
        ax = fig.add_subplot(rows, 2, (2 if density else 0) + k + 1)
        ax.plot(front, scale * ch[key], "b-", lw=1.0, label=label_a)
        if key == "mean" and band is not None:
            ax.fill_between(band[0], band[1], band[2], color="b", alpha=0.15, lw=0,
                            label="1–99 % band")
            title += " and the 1–99 % band"
        if other is not None and key in other:
            ax.plot(ref["front"], scale * other[key], "r--", lw=1.0, label="MCS")
        ax.set_xlabel("train-front position [m]")
        ax.set_ylabel(_with_unit(f"{key} of {qty}", unit))
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best", framealpha=0.8)
    fig.suptitle(_title(name, ch["description"]))
    return fig, "density" if density is not None else "moments"


def _common_ranges(bands: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """One x-range per panel: the union of the bands when they overlap enough (the union no
    wider than twice the widest band), else the widest band's width centred on each."""
    lo, hi = min(b[0] for b in bands), max(b[1] for b in bands)
    width = max(b[1] - b[0] for b in bands) or 1.0
    if hi - lo <= 2.0 * width:
        return [(lo, hi)] * len(bands)
    return [(0.5 * (a + b) - 0.5 * width, 0.5 * (a + b) + 0.5 * width) for a, b in bands]


def _slices_figure(plt, data: dict, name: str, ch: dict, ref: dict | None,
                   slices: np.ndarray | None):
    from matplotlib.ticker import MaxNLocator

    from pdem.gpdee import weighted_kde

    scale, unit = display_unit(ch["unit"])
    qty = quantity_label(name, ch["description"])
    front = data["front"]
    other = ref["channels"].get(name) if ref is not None else None
    xpos = ch["pdf_front_position"]
    grid = scale * ch["pdf_grid"]
    pdf = ch["pdf"] / scale
    pos = slice_positions(front, bridge_length=data["bridge_length"]) \
        if slices is None else np.asarray(slices, dtype=float)
    ks = [int(np.argmin(np.abs(xpos - xp))) for xp in pos]
    steps = [int(np.argmin(np.abs(front - xpos[k]))) for k in ks]
    columns = scale * _columns(data["path"], ch["samples"], steps)
    bands = []
    for j, k in enumerate(ks):
        q = density_quantiles(grid, pdf[k], (0.001, 0.999))
        lo = min(float(q[0]), float(columns[:, j].min()))
        hi = max(float(q[1]), float(columns[:, j].max()))
        pad = 0.1 * ((hi - lo) or abs(hi) or 1.0)
        bands.append((lo - pad, hi + pad))
    ranges = _common_ranges(bands)
    fig, axes = plt.subplots(1, len(pos), figsize=(3.2 * len(pos), 3.6),
                             constrained_layout=True, squeeze=False)
    for j, (ax, k) in enumerate(zip(axes[0], ks)):
        x = np.linspace(*ranges[j], 301)
        ax.plot(x, np.interp(x, grid, pdf[k], left=0.0, right=0.0), "b-", lw=1.2,
                label="PDEM (GPDEE)")
        ax.plot(x, weighted_kde(columns[:, j], data["probabilities"], x), "k:", lw=1.0,
                label="weighted KDE of samples")
        if other is not None and "hist" in other:  # the MCS histogram, same instant
            h = int(np.argmin(np.abs(other["hist_time"] - ch["pdf_time"][k])))
            ax.stairs(other["hist"][h] / scale, scale * other["hist_edges"], color="r",
                      lw=0.8, label="MCS histogram")
        ax.set_xlim(*ranges[j])
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.set_title(f"front at {xpos[k]:.1f} m (t = {ch['pdf_time'][k]:.2f} s)", fontsize=9)
        ax.set_xlabel(_with_unit(qty, unit))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"PDF [{_density_unit(unit)}]")
    fig.legend(*axes[0][0].get_legend_handles_labels(), loc="outside lower center", ncol=3,
               fontsize=8)
    shared = len({r for r in ranges}) == 1
    fig.suptitle(f"{name}: densities of the {qty} at chosen instants"
                 + ("" if shared else " (every panel the same width)"))
    return fig


def _exceedance_text(p: float, beyond: int, n: int, n_eff: float, what: str) -> str:
    """``P = … ± …`` with the count it rests on, or "not resolved" (:data:`RESOLVED_COUNT`)."""
    if beyond < RESOLVED_COUNT:
        return (f"not resolved: {beyond} of {n} {what} beyond (needs {RESOLVED_COUNT}; "
                f"P < {RESOLVED_COUNT / n_eff:.2g})")
    err = float(np.sqrt(max(p * (1.0 - p), 0.0) / n_eff))
    return f"{p:.3g} ± {err:.2g} ({beyond} of {n} {what} beyond)"


def _extreme_figure(plt, data: dict, name: str, ch: dict):
    scale, unit = display_unit(ch["unit"])
    qty = quantity_label(name, ch["description"])
    ev = ch["extreme"]
    closure = ev.get("estimator") == "gaussian-closure" and "closure_maxima" in ev
    if closure:
        values = np.asarray(ev["closure_maxima"], dtype=float)
        weights = np.full(values.size, 1.0 / values.size)
        what = "Gaussian paths"
        k = data.get("parameter_points")
        estimator = (f"Gaussian closure: {values.size} Gaussian paths with the mean and "
                     f"covariance of the {ev['maxima'].size} points" if k is None else
                     f"Gaussian closure: {values.size} Gaussian paths, a mixture of one "
                     f"Gaussian process per parameter point ({k}; an isolated bump is one)"
                     + (", the index evaluated on the paths of its inputs" if is_index(name)
                        else ""))
    else:
        values = np.asarray(ev["maxima"], dtype=float)
        weights = np.asarray(data["probabilities"], dtype=float)
        what = "points" if data["method"] == "pdem" else "samples"
        estimator = (f"equivalent extreme-value density of the {values.size} {what}' own "
                     "maxima (an isolated bump is one point)" if data["method"] == "pdem"
                     else f"{values.size} Monte Carlo samples' maxima")
        if ev.get("estimator") == "control-variate" and "companion_extra_maxima" in ev:
            estimator = (f"control variate: the {values.size} {what}' maxima corrected by the "
                         f"linear companion on them and on {ev['companion_extra_maxima'].size} "
                         "more points")
    n_eff = 1.0 / float(weights @ weights)
    grid, pdf = scale * ev["grid"], ev["pdf"] / scale
    q = density_quantiles(grid, pdf, (0.001, 0.999))
    lo = min(float(q[0]), float(values.min()) * scale)
    hi = max(float(q[1]), float(values.max()) * scale)
    pad = 0.12 * ((hi - lo) or abs(hi) or 1.0)
    lo, hi = lo - pad, hi + pad
    width = hi - lo
    # a limit just beyond the distribution is drawn (the range grows to it, at most doubling)
    for lim in scale * np.asarray(ev["limits"], dtype=float):
        if hi < lim <= lo + 2.0 * width:
            hi = lim + 0.05 * width
        elif hi - 2.0 * width <= lim < lo:
            lo = lim - 0.05 * width
    fig, ax = plt.subplots(figsize=(7.5, 5.0), constrained_layout=True)
    if closure:
        edges = np.linspace(lo, hi, 61)
        dens, _ = np.histogram(scale * values, bins=edges, density=True)
        ax.stairs(dens, edges, color="b", lw=1.2, label="histogram of the closure's maxima")
    else:
        x = np.linspace(lo, hi, 401)
        ax.plot(x, np.interp(x, grid, pdf, left=0.0, right=0.0), "b-", lw=1.2,
                label="extreme-value PDF")
    # the maxima the estimate rests on, under the axis (at most 400 shown)
    shown = scale * values[np.linspace(0, values.size - 1, min(values.size, 400)).astype(int)]
    ax.plot(shown, np.zeros_like(shown), "|", color="k", ms=8, alpha=0.4,
            transform=ax.get_xaxis_transform(), clip_on=False,
            label=f"maxima of the {what}" + (" (400 shown)" if values.size > 400 else ""))
    lines = [f"estimator: {estimator}"]
    for lab, lim, pe in zip(ev["labels"], ev["limits"], ev["exceedance"]):
        limit = scale * float(lim)
        limit_text = f"{limit:g}" + ("" if unit == "–" else f" {unit}")
        if lo <= limit <= hi:
            ax.axvline(limit, color="r", ls="--", lw=0.9)
            ax.text(limit, 0.97, f"{limit:g} ", color="r", va="top", ha="right", fontsize=8,
                    transform=ax.get_xaxis_transform())
            where = ""
        else:
            where = " — off the plotted range " + ("→" if limit > hi else "←")
        beyond = int(np.count_nonzero(values > float(lim)))
        p = float(weights @ (values > float(lim))) if closure else float(pe)
        lines.append(f"P(max > {limit_text}) = "
                     f"{_exceedance_text(p, beyond, values.size, n_eff, what)}  [{lab}]{where}")
    fig.text(0.01, 0.0, "\n".join(lines), ha="left", va="bottom", fontsize=7.5)
    fig.get_layout_engine().set(rect=(0, 0.035 * (len(lines) + 1), 1,
                                      1 - 0.035 * (len(lines) + 1)))
    one_sided = peak_over_passage(name, np.array([[-1.0]]))[0] < 0
    shown_qty = qty if one_sided else f"|{qty}|"
    ax.set_xlim(lo, hi)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel(_with_unit(f"max over the passage of {shown_qty}", unit))
    ax.set_ylabel(f"PDF [{_density_unit(unit)}]")
    ax.set_title(f"{name}: extreme value over the passage", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    return fig


def plot_stochastic(path: str | Path, out_dir: str | Path, mcs: str | Path | None = None,
                    slices: np.ndarray | None = None,
                    pool: WorkerPool | None = None) -> list[Path]:
    """Write the stochastic figures of a result file.

    Parameters
    ----------
    path : str or Path
        A PDEM (or MCS) result file.
    out_dir : str or Path
        Directory for the PNG files (created).
    mcs : str or Path, optional
        An MCS file of the same study, overlaid on the mean and std panels.
    slices : ndarray, shape (n_slices,), optional
        Train-front positions [m] of the Fig. 8-like densities (default
        :func:`orchestrator.io.export.slice_positions`).
    pool : pdem.study.WorkerPool, optional
        Live workers to draw the channels' figures on, a share of the channels each (the
        file is closed: every worker reads it); default: in this process.

    Returns
    -------
    list of Path
        The files written, channel by channel in the file's order.
    """
    import h5py

    with h5py.File(path, "r") as f:
        names = list(f["channels"])
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    if pool is None or pool.workers < 2 or len(names) < 2:
        parts = [_plot_channels(path, out_dir, names, mcs, slices, split=True)]
    else:
        futures = [pool.submit(_plot_channels, path, out_dir, names[i::pool.workers], mcs,
                               slices, i == 0) for i in range(pool.workers)]
        parts = [fut.result() for fut in futures]
    figures = {key: paths for part in parts for key, paths in part.items()}
    return [p for key in (*names, None) for p in figures.get(key, [])]


def _plot_channels(path: str | Path, out_dir: str | Path, names: list[str],
                   mcs: str | Path | None, slices: np.ndarray | None,
                   split: bool) -> dict[str | None, list[Path]]:
    """The figures of the channels ``names`` of a result file, by channel (and, with
    ``split``, under ``None`` the variance split of the whole file): :func:`plot_stochastic`'s
    work, one pool task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = _read(path)
    ref = _read(mcs) if mcs is not None else None
    out = Path(out_dir)
    figures: dict[str | None, list[Path]] = {}
    for name in names:
        ch = data["channels"][name]
        if "mean" not in ch:
            logger.warning("%s: channel %s has no statistics yet; skipped", path, name)
            continue
        tag = name.replace(".", "_")
        written = figures.setdefault(name, [])
        fig, kind = _density_figure(plt, data, name, ch, ref)
        written.append(_save(plt, fig, out / f"{tag}_{kind}.png"))
        if "pdf" in ch and ch.get("samples") is not None \
                and ch["n_kept"] == data["probabilities"].size:
            fig = _slices_figure(plt, data, name, ch, ref, slices)
            written.append(_save(plt, fig, out / f"{tag}_pdf_slices.png"))
        if ch.get("extreme") is not None:
            fig = _extreme_figure(plt, data, name, ch)
            written.append(_save(plt, fig, out / f"{tag}_extreme.png"))
    split_names = [n for n, ch in data["channels"].items() if "variance_split" in ch]
    if split and split_names:
        fig = _variance_split_figure(plt, data, _split_panels(split_names))
        figures[None] = [_save(plt, fig, out / "variance_split.png")]
    return figures


#: Relative size below which the total variance is taken as zero (the deck before the train
#: arrives, a smooth run-in): the shares are not drawn there.
SPLIT_FLOOR = 1e-6


def _split_panels(names: list[str]) -> list[str]:
    """The deck and car-body accelerations among ``names`` (else the first two channels)."""
    deck = [n for n in names if n.startswith("bridge.") and n.endswith(".mid.az")]
    body = [n for n in names if n.startswith("car") and n.endswith(".body.az")]
    return (deck[:1] + body[:1]) or names[:2]


def _variance_split_figure(plt, data: dict, names: list[str]):
    """Stacked shares of the variance along the passage: the parameters' ``Var[E | θ]`` and
    the irregularity's ``E[Var | θ]``, over the total, one panel per channel, with the total
    std on a second axis."""
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 3.2 * len(names)), sharex=True,
                             squeeze=False)
    x = data["front"]
    for ax, name in zip(axes[:, 0], names):
        ch = data["channels"][name]
        v = ch["variance_split"]
        total = v["total"]
        shown = total > SPLIT_FLOOR * max(float(total.max()), np.finfo(float).tiny)
        safe = np.where(shown, total, 1.0)
        par = np.where(shown, v["parameters"] / safe, np.nan)
        irr = np.where(shown, v["irregularity"] / safe, np.nan)
        ax.fill_between(x, 0.0, par, color="tab:orange", alpha=0.8, lw=0,
                        label="parameters: Var[E | θ] / Var")
        ax.fill_between(x, par, par + irr, color="tab:blue", alpha=0.6, lw=0,
                        label="irregularity: E[Var | θ] / Var")
        ax.set_ylim(0.0, 1.0)
        ax.set_ylabel("share of the variance")
        ax.set_title(_title(name, ch["description"]), fontsize=9)
        scale, unit = display_unit(ch["unit"])
        twin = ax.twinx()
        twin.plot(x, np.sqrt(total) * scale, color="k", lw=0.8, label="std (right axis)")
        twin.set_ylabel(_with_unit("std", unit))
        twin.set_ylim(bottom=0.0)
        handles = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
        ax.legend(handles=handles, loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("train front position [m]")
    fig.tight_layout()
    return fig


def _save(plt, fig, path: Path) -> Path:
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path
