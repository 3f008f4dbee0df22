"""Time-history figures of a run (PNG, report quality).

:func:`plot_run` draws, for a :class:`~orchestrator.engines.registry.RunResult` or a result file: bridge
mid-span deflection and acceleration, car-body acceleration and wheel loads, each against time and
against the train-front position (with the bridge's extent and its piers marked).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["plot_run", "FIGURES"]

#: Figure name → (title, channel-name patterns). Absent channels are skipped.
FIGURES: dict[str, tuple[str, tuple[str, ...]]] = {
    "bridge_deflection": ("Bridge mid-span vertical deflection", ("bridge.span{s}.mid.z",)),
    "bridge_acceleration": ("Bridge mid-span vertical acceleration", ("bridge.span{s}.mid.az",)),
    "bridge_lateral": ("Bridge mid-span lateral acceleration", ("bridge.span{s}.mid.ay",)),
    "carbody_acceleration": ("Car-body acceleration, car 1", ("car1.body.az", "car1.body.ay")),
    "wheel_loads": ("Wheel loads, car 1", ("car1.wheelset{k}.Fz",)),
}

_QUANTITY = {"m": "displacement", "m/s^2": "acceleration", "N": "force", "rad": "angle",
             "N*m": "moment", "rad/s^2": "angular acceleration"}


def _expand(pattern: str, n_spans: int) -> list[str]:
    if "{s}" in pattern:
        return [pattern.format(s=s) for s in range(1, n_spans + 1)]
    if "{k}" in pattern:
        return [pattern.format(k=k) for k in range(1, 5)]
    return [pattern]


def _unit_label(unit: str) -> str:
    return unit.replace("^2", "²").replace("*", "·")


#: SI unit → (factor, unit shown): displacements in mm, forces in kN.
_DISPLAY = {"m": (1e3, "mm"), "N": (1e-3, "kN"), "N*m": (1e-3, "kN*m")}


def plot_run(result, out_dir: str | Path, *, bridge_length: float, n_spans: int,
             sample: int = 0, prefix: str = "") -> list[Path]:
    """Write the time-history figures of one run.

    Parameters
    ----------
    result : RunResult or dict
        A run, or :func:`orchestrator.io.results.read_result` output.
    out_dir : str or Path
        Directory for the PNG files (created).
    bridge_length : float
        Total bridge length [m] (marked on position plots).
    n_spans : int
        Number of spans (piers marked at the span joints).
    sample : int
        Sample to draw from a result file with several samples.
    prefix : str
        Prepended to every file name.

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if isinstance(result, dict):
        time = result["time"]
        front = result["front_position"]
        channels = {k: np.asarray(v)[sample] for k, v in result["channels"].items()}
        units = result["units"]
    else:
        time, front, channels, units = (result.time, result.front_position, result.channels,
                                        result.units)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    span = bridge_length / n_spans
    for key, (title, patterns) in FIGURES.items():
        names = [n for p in patterns for n in _expand(p, n_spans) if n in channels]
        if not names:
            continue
        fig, axes = plt.subplots(2, 1, figsize=(8.0, 7.0), layout="constrained")
        by_unit: dict[str, list[str]] = {}
        for n in names:
            by_unit.setdefault(units[n], []).append(n)
        unit = next(iter(by_unit))
        shown = by_unit[unit]
        factor, shown_unit = _DISPLAY.get(unit, (1.0, unit))
        styles = ("-", "--", "-.", ":")
        for ax, (abscissa, xlabel) in zip(axes, ((time, "time t [s]"),
                                                 (front, "train-front position x [m]"))):
            for j, n in enumerate(shown):
                ax.plot(abscissa, factor * channels[n], lw=0.9, ls=styles[j % len(styles)],
                        label=n)
            ax.set_xlabel(xlabel)
            ax.set_ylabel(f"{_QUANTITY.get(unit, 'value')} [{_unit_label(shown_unit)}]")
            ax.grid(True, lw=0.3, alpha=0.6)
            ax.set_xlim(abscissa[0], abscissa[-1])
        pos_ax = axes[1]
        pos_ax.axvspan(0.0, bridge_length, color="0.85", alpha=0.5, lw=0,
                       label="train front on the bridge")
        for j in range(n_spans + 1):
            pos_ax.axvline(j * span, color="0.45", lw=0.6, ls="--")
        axes[0].set_title(title)
        # one legend, under the axes: never on the data
        fig.legend(*pos_ax.get_legend_handles_labels(), loc="outside lower center", fontsize=7,
                   ncol=min(5, len(shown) + 1))
        path = out / f"{prefix}{key}.png"
        fig.savefig(path, dpi=150)
        plt.close(fig)
        written.append(path)
    logger.debug("wrote %d figures to %s", len(written), out)
    return written
