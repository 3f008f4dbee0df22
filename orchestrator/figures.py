"""Figures of PDEM and MCS result files (PNG, report quality), against the train-front position.

For each stochastic channel of a result file (layout: :mod:`orchestrator.stochastic`):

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

logger = logging.getLogger(__name__)

__all__ = ["plot_stochastic", "slice_positions"]

_LABELS = {"az": "vertical acceleration", "z": "vertical deflection", "ay": "lateral acceleration",
           "y": "lateral displacement", "roll": "roll", "Fz": "wheel load"}


def _unit(unit: str) -> str:
    return unit.replace("^2", "²").replace("*", "·")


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
        :func:`slice_positions`).

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
        unit = _unit(ch["unit"])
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
            grid = ch["pdf_grid"]
            pdf = ch["pdf"]
            # the initial delta (1/Δx at t = 0) would flatten everything else: cap the scale
            cap = float(np.percentile(pdf[pdf > 0], 99.5)) if np.any(pdf > 0) else 1.0
            ax = fig.add_subplot(rows, 2, 1, projection="3d")
            X, Y = np.meshgrid(xpos, grid, indexing="ij")
            ax.plot_surface(X, Y, np.minimum(pdf, cap), cmap="viridis", vmin=0.0, vmax=cap,
                            linewidth=0, antialiased=True, rcount=150, ccount=100)
            ax.set_xlabel("train-front position [m]")
            ax.set_ylabel(ylab)
            ax.set_zlabel(f"PDF [1/({unit})]")
            ax.set_title(f"(a) probability density (capped at {cap:.3g})")
            ax = fig.add_subplot(rows, 2, 2)
            levels = np.linspace(0.0, cap, 16)
            cs = ax.contourf(xpos, grid, pdf.T, levels=levels, cmap="viridis", extend="max")
            fig.colorbar(cs, ax=ax, label=f"PDF [1/({unit})]")
            ax.plot(front, ch["mean"], "w-", lw=0.8, label="mean")
            ax.set_xlabel("train-front position [m]")
            ax.set_ylabel(ylab)
            ax.set_title("(b) contours of the density")
            ax.legend(loc="upper right", fontsize=8)
        for k, (key, title) in enumerate((("mean", "(c) mean"), ("std", "(d) standard deviation"))):
            ax = fig.add_subplot(rows, 2, (2 if has_pdf else 0) + k + 1)
            ax.plot(front, ch[key], "b-", lw=1.0, label=label_a)
            if other is not None and key in other:
                ax.plot(ref["front"], other[key], "r--", lw=1.0, label="MCS")
            ax.set_xlabel("train-front position [m]")
            ax.set_ylabel(f"{key} of {qty} [{unit}]")
            ax.set_title(title)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(_title(name, ch["description"]))
        p = out / f"{tag}_density.png"
        fig.savefig(p, dpi=150)
        plt.close(fig)
        written.append(p)

        # --- Fig. 8: densities at chosen instants ------------------------------------------
        if has_pdf and ch.get("samples") is not None:
            pos = slice_positions(front, bridge_length=data["bridge_length"]) \
                if slices is None else np.asarray(slices, dtype=float)
            fig, axes = plt.subplots(1, len(pos), figsize=(3.2 * len(pos), 3.4),
                                     constrained_layout=True, squeeze=False)
            ks = [int(np.argmin(np.abs(xpos - xp))) for xp in pos]
            steps = [int(np.argmin(np.abs(front - xpos[k]))) for k in ks]
            columns = _columns(data["path"], ch["samples"], steps)
            for j, (ax, k) in enumerate(zip(axes[0], ks)):
                ax.plot(grid, pdf[k], "b-", lw=1.2, label="PDEM (GPDEE)")
                kde = weighted_kde(columns[:, j], data["probabilities"], grid)
                ax.plot(grid, kde, "k:", lw=1.0, label="weighted KDE of samples")
                if other is not None and "hist" in other:  # the MCS histogram, same instant
                    h = int(np.argmin(np.abs(other["hist_time"] - ch["pdf_time"][k])))
                    ax.stairs(other["hist"][h], other["hist_edges"], color="r", lw=0.8,
                              label="MCS histogram")
                    ax.set_xlim(grid[0], grid[-1])
                ax.set_title(f"front at {xpos[k]:.1f} m (t = {ch['pdf_time'][k]:.2f} s)",
                             fontsize=9)
                ax.set_xlabel(ylab)
                ax.grid(alpha=0.3)
            axes[0][0].set_ylabel(f"PDF [1/({unit})]")
            axes[0][0].legend(fontsize=7)
            fig.suptitle(f"{name}: densities at chosen instants")
            p = out / f"{tag}_pdf_slices.png"
            fig.savefig(p, dpi=150)
            plt.close(fig)
            written.append(p)

        # --- extreme value ------------------------------------------------------------------
        ev = ch.get("extreme")
        if ev is not None:
            fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
            ax.plot(ev["grid"], ev["pdf"], "b-", lw=1.2, label=f"{label_a} extreme-value PDF")
            lines = []
            for (lab, lim, pe, ps) in zip(ev["labels"], ev["limits"], ev["exceedance"],
                                          ev["exceedance_samples"]):
                ax.axvline(lim, color="r", ls="--", lw=0.9)
                ax.text(lim, ax.get_ylim()[1] * 0.95, f" {lim:g}", color="r", va="top",
                        fontsize=8)
                lines.append(f"P(max > {lim:g} {unit}) = {pe:.3g}  [{lab}]")
            if lines:
                ax.text(0.98, 0.75, "\n".join(lines), transform=ax.transAxes, ha="right",
                        va="top", fontsize=7.5,
                        bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "0.7"})
            ax.set_xlabel(f"max over the passage of |{qty}| [{unit}]")
            ax.set_ylabel(f"PDF [1/({unit})]")
            ax.set_title(f"{name}: extreme value over the passage")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper left", fontsize=8)
            p = out / f"{tag}_extreme.png"
            fig.savefig(p, dpi=150)
            plt.close(fig)
            written.append(p)
    logger.info("wrote %d figures to %s", len(written), out)
    return written
