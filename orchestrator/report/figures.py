"""Figures of PDEM and MCS result files (PNG, report quality), against the train-front position.

For each stochastic channel of a result file (layout: :mod:`orchestrator.analysis.stochastic`):

* ``<channel>_density.png`` — like the paper's Figs. 4–6: (a) the density ``p(x, t)`` as a 3D
  surface over (train-front position, response), (b) its contours, (c) the mean and (d) the
  standard deviation (PDEM, with the MCS curves overlaid when an MCS file is given);
* ``<channel>_pdf_slices.png`` — like Fig. 8: the density at chosen instants, with the weighted
  kernel density of the samples and, when an MCS file is given, its histogram at the same
  instant for comparison;
* ``<channel>_extreme.png`` — the density of the extreme value ``max_t |X|`` over the passage,
  the EN 1990 limits marked and their exceedance probabilities written on the figure.

An MCS file alone gives (c), (d) and the extreme-value figure.
"""

from __future__ import annotations

import logging
import tomllib
from pathlib import Path

import numpy as np

from ..coupling.indices import peak_over_passage
from ..io.export import slice_positions

logger = logging.getLogger(__name__)

__all__ = ["plot_stochastic"]

_LABELS = {"az": "vertical acceleration", "z": "vertical deflection", "ay": "lateral acceleration",
           "y": "lateral displacement", "roll": "roll", "Fz": "wheel load",
           "Fy": "lateral wheelset force", "Mx": "wheelset roll moment",
           "Q_over_P": "derailment quotient Q/P", "unloading": "wheel unloading ΔP/P",
           "lateral_force": "wheelset lateral force ΣY", "sperling_z": "Sperling W_z (vertical)",
           "sperling_y": "Sperling W_z (lateral)", "comfort": "EN 12299 comfort index N"}

#: SI unit → (factor, unit shown): the units a bridge engineer reads (mm, kN).
_DISPLAY = {"m": (1e3, "mm"), "N": (1e-3, "kN"), "N*m": (1e-3, "kN*m"), "1": (1.0, "–")}


def _unit(unit: str) -> str:
    return unit.replace("^2", "²").replace("*", "·")


def display_unit(unit: str) -> tuple[float, str]:
    """Factor and label of the unit a channel is plotted in: metres as mm, newtons as kN."""
    factor, shown = _DISPLAY.get(unit, (1.0, unit))
    return factor, _unit(shown)


def _density_unit(unit: str) -> str:
    return "1" if unit == "–" else f"1/{unit}" if " " not in unit and "/" not in unit \
        else f"1/({unit})"


def _support(grid: np.ndarray, pdf: np.ndarray, fraction: float = 1e-3,
             pad: float = 0.15) -> tuple[float, float]:
    """Range of ``grid`` where ``pdf`` (any row) exceeds ``fraction`` of its peak, padded."""
    rows = np.atleast_2d(pdf)
    keep = np.flatnonzero((rows > fraction * rows.max(axis=1, keepdims=True)).any(axis=0))
    if keep.size == 0:
        return float(grid[0]), float(grid[-1])
    lo, hi = float(grid[keep[0]]), float(grid[keep[-1]])
    span = (hi - lo) or (float(grid[-1] - grid[0]) or 1.0)
    return max(float(grid[0]), lo - pad * span), min(float(grid[-1]), hi + pad * span)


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
        try:
            bridge = tomllib.loads(str(f.attrs.get("study", ""))).get("bridge", {})
            out["bridge_length"] = float(bridge["n_spans"]) * float(bridge["span_length"])
        except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError):
            out["bridge_length"] = None
        for name, g in f["channels"].items():
            ch = {"unit": str(g.attrs.get("unit", "")),
                  "description": str(g.attrs.get("description", ""))}
            for key in ("mean", "std", "pdf", "pdf_grid", "pdf_time", "pdf_front_position",
                        "hist", "hist_edges", "hist_time"):
                if key in g:
                    ch[key] = g[key][()]
            if "extreme" in g:
                e = g["extreme"]
                ch["extreme"] = {k: e[k][()] for k in e}
                ch["extreme"]["labels"] = [s for s in str(e["limits"].attrs.get("labels", ""))
                                           .split(";") if s]
            # the slices read only the columns they show (_columns), never the whole histories
            ch["samples"] = f"channels/{name}/samples" if "pdf" in g and "samples" in g \
                else None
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


def plot_stochastic(path: str | Path, out_dir: str | Path, mcs: str | Path | None = None,
                    slices: np.ndarray | None = None) -> list[Path]:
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

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from pdem.gpdee import weighted_kde

    data = _read(path)
    ref = _read(mcs) if mcs is not None else None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    front = data["front"]
    for name, ch in data["channels"].items():
        if "mean" not in ch:
            logger.warning("%s: channel %s has no statistics yet; skipped", path, name)
            continue
        scale, unit = display_unit(ch["unit"])
        dunit = _density_unit(unit)
        qty = _LABELS.get(name.rsplit(".", 1)[-1], "response")
        ylab = f"{qty} [{unit}]"
        other = ref["channels"].get(name) if ref is not None else None
        tag = name.replace(".", "_")
        label_a = data["method"].upper()

        # --- Figs. 4–6: surface, contours, mean, std ----------------------------------------
        has_pdf = "pdf" in ch
        fig = plt.figure(figsize=(12, 9) if has_pdf else (12, 4.5), constrained_layout=True)
        rows = 2 if has_pdf else 1
        if has_pdf:
            xpos = ch["pdf_front_position"]
            grid = scale * ch["pdf_grid"]
            pdf = ch["pdf"] / scale
            # the initial delta (1/Δx at t = 0) would flatten everything else: cap the scale
            cap = float(np.percentile(pdf[pdf > 0], 99.5)) if np.any(pdf > 0) else 1.0
            ax = fig.add_subplot(rows, 2, 1, projection="3d")
            lo, hi = _support(grid, pdf[1:] if pdf.shape[0] > 1 else pdf)
            inside = (grid >= lo) & (grid <= hi)
            X, Y = np.meshgrid(xpos, grid[inside], indexing="ij")
            ax.plot_surface(X, Y, np.minimum(pdf[:, inside], cap), cmap="viridis", vmin=0.0,
                            vmax=cap, linewidth=0, antialiased=True, rcount=150, ccount=100)
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_major_locator(MaxNLocator(4))
            ax.tick_params(labelsize=7, pad=1)
            ax.set_xlabel("train-front position [m]", fontsize=8, labelpad=4)
            ax.set_ylabel(ylab, fontsize=8, labelpad=6)
            ax.set_zlabel(f"PDF [{dunit}]", fontsize=8, labelpad=6)
            ax.set_title(f"(a) probability density (capped at {cap:.3g} {dunit})")
            ax = fig.add_subplot(rows, 2, 2)
            levels = np.linspace(0.0, cap, 16)
            cs = ax.contourf(xpos, grid, pdf.T, levels=levels, cmap="viridis", extend="max")
            cbar = fig.colorbar(cs, ax=ax, label=f"PDF [{dunit}]")
            cbar.set_ticks([v for v in MaxNLocator(5).tick_values(0.0, cap) if v <= cap])
            # thin and semi-transparent: the density it runs through stays visible
            ax.plot(front, scale * ch["mean"], color="white", ls=(0, (4, 3)), lw=0.7,
                    alpha=0.7, label="mean")
            ax.set_ylim(lo, hi)
            ax.set_xlabel("train-front position [m]")
            ax.set_ylabel(ylab)
            ax.set_title("(b) contours of the density")
            ax.legend(loc="lower right", fontsize=8, framealpha=0.6)
        for k, (key, title) in enumerate((("mean", "(c) mean"), ("std", "(d) standard deviation"))):
            ax = fig.add_subplot(rows, 2, (2 if has_pdf else 0) + k + 1)
            ax.plot(front, scale * ch[key], "b-", lw=1.0, label=label_a)
            if other is not None and key in other:
                ax.plot(ref["front"], scale * other[key], "r--", lw=1.0, label="MCS")
            ax.set_xlabel("train-front position [m]")
            ax.set_ylabel(f"{key} of {qty} [{unit}]")
            ax.set_title(title)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="best", framealpha=0.8)
        fig.suptitle(_title(name, ch["description"]))
        p = out / f"{tag}_density.png"
        fig.savefig(p, dpi=150)
        plt.close(fig)
        written.append(p)

        # --- Fig. 8: densities at chosen instants ------------------------------------------
        if has_pdf and ch.get("samples") is not None:
            pos = slice_positions(front, bridge_length=data["bridge_length"]) \
                if slices is None else np.asarray(slices, dtype=float)
            fig, axes = plt.subplots(1, len(pos), figsize=(3.2 * len(pos), 3.6),
                                     constrained_layout=True, squeeze=False)
            ks = [int(np.argmin(np.abs(xpos - xp))) for xp in pos]
            steps = [int(np.argmin(np.abs(front - xpos[k]))) for k in ks]
            columns = _columns(data["path"], ch["samples"], steps)
            for j, (ax, k) in enumerate(zip(axes[0], ks)):
                ax.plot(grid, pdf[k], "b-", lw=1.2, label="PDEM (GPDEE)")
                kde = weighted_kde(scale * columns[:, j], data["probabilities"], grid)
                ax.plot(grid, kde, "k:", lw=1.0, label="weighted KDE of samples")
                shown = [pdf[k], kde]
                if other is not None and "hist" in other:  # the MCS histogram, same instant
                    h = int(np.argmin(np.abs(other["hist_time"] - ch["pdf_time"][k])))
                    ax.stairs(other["hist"][h] / scale, scale * other["hist_edges"], color="r",
                              lw=0.8, label="MCS histogram")
                ax.set_xlim(*_support(grid, np.vstack(shown)))
                ax.xaxis.set_major_locator(MaxNLocator(4))
                ax.set_title(f"front at {xpos[k]:.1f} m (t = {ch['pdf_time'][k]:.2f} s)",
                             fontsize=9)
                ax.set_xlabel(ylab)
                ax.grid(alpha=0.3)
            axes[0][0].set_ylabel(f"PDF [{dunit}]")
            fig.legend(*axes[0][0].get_legend_handles_labels(), loc="outside lower center",
                       ncol=2, fontsize=8)
            fig.suptitle(f"{name}: densities at chosen instants")
            p = out / f"{tag}_pdf_slices.png"
            fig.savefig(p, dpi=150)
            plt.close(fig)
            written.append(p)

        # --- extreme value ------------------------------------------------------------------
        ev = ch.get("extreme")
        if ev is not None:
            fig, ax = plt.subplots(figsize=(7, 4.8), constrained_layout=True)
            ax.plot(scale * ev["grid"], ev["pdf"] / scale, "b-", lw=1.2,
                    label=f"{label_a} extreme-value PDF")
            lines = []
            for (lab, lim, pe, ps) in zip(ev["labels"], ev["limits"], ev["exceedance"],
                                          ev["exceedance_samples"]):
                ax.axvline(scale * lim, color="r", ls="--", lw=0.9)
                ax.text(scale * lim, 0.97, f"{scale * lim:g} ", color="r", va="top",
                        ha="right", fontsize=8, transform=ax.get_xaxis_transform())
                shown = f"{scale * lim:g}" + ("" if unit == "–" else f" {unit}")
                lines.append(f"P(max > {shown}) = {pe:.3g}  [{lab}]")
            if lines:  # under the axes: never on the data
                fig.text(0.01, 0.0, "\n".join(lines), ha="left", va="bottom", fontsize=7.5)
                fig.get_layout_engine().set(rect=(0, 0.035 * (len(lines) + 1), 1,
                                                  1 - 0.035 * (len(lines) + 1)))
            one_sided = peak_over_passage(name, np.array([[-1.0]]))[0] < 0
            what = qty if one_sided else f"|{qty}|"
            ax.set_xlabel(f"max over the passage of {what} [{unit}]")
            ax.set_ylabel(f"PDF [{dunit}]")
            ax.set_title(f"{name}: extreme value over the passage")
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=8)
            p = out / f"{tag}_extreme.png"
            fig.savefig(p, dpi=150)
            plt.close(fig)
            written.append(p)
    logger.info("wrote %d figures to %s", len(written), out)
    return written
