"""The speed × irregularity-case study of the paper's Section 3.3 (``trainbridge sweep``).

For every speed and irregularity case a PDEM study (:func:`orchestrator.analysis.stochastic.run_pdem`)
writes its own result file ``<out_dir>/<case>_<speed>kmh.h5``; a rerun resumes each one (only the
samples not yet done are computed, finished studies are read back). From each file the sweep
takes, per channel, the extreme value over the passage ``W = max_t |X(t)|`` of every sample and
its probability-weighted mean and standard deviation (the paper's Figs. 7, 9 and 10), and the
density of the car-body acceleration when the first car crosses the middle of span 1 (Fig. 8).

The JSON written by ``--json`` holds ``speeds_kmh`` and, per case and channel, ``mean_of_max`` and
``std_of_max`` in speed order, the deterministic smooth-rail maximum ``smooth_max`` (when
computed), and the resonance and cancellation speeds the model predicts for the bridge's first
vertical frequency ``f₁`` (Yang, Yau & Wu, *Vehicle–Bridge Interaction Dynamics*, 2004, ch. 2):

* resonance ``v = f₁ d / i``, ``d`` the car length (the regular spacing of the axle groups),
  ``i = 1, 2, …``;
* cancellation ``v = 2 f₁ L / (2i − 1)``, ``L`` the span: a load crossing the span leaves it at
  rest, whatever the spacing.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config.study import IRREGULARITY_CASES, Study
from ..errors import StudyError
from .stochastic import StochasticSettings, run_pdem

logger = logging.getLogger(__name__)

__all__ = ["SWEEP_CHANNELS", "SWEEP_INDICES", "run_sweep", "index_exceedance", "parse_speeds", "critical_speeds", "SweepOutcome",
           "plot_sweep"]

#: Channels of the sweep: the paper's Fig. 7 (car body), Fig. 9 (deflection), Fig. 10 (deck acc.).
SWEEP_CHANNELS: tuple[str, ...] = ("car1.body.az", "bridge.span1.mid.z", "bridge.span1.mid.az")
_FIG8_CHANNEL = "car1.body.az"

#: Index → the car-1 channels it is taken over (the worst of the four wheelsets for the running-
#: safety indices): the sweep reports ``P(max over them and the passage > limit)`` per speed.
SWEEP_INDICES: dict[str, tuple[str, ...]] = {
    **{q: tuple(f"car1.wheelset{k}.{q}" for k in range(1, 5))
       for q in ("Q_over_P", "unloading", "lateral_force")},
    **{q: (f"car1.body.{q}",) for q in ("sperling_z", "sperling_y", "comfort")},
}


def parse_speeds(text: str) -> list[float]:
    """``"60:420:30"`` (start:stop:step, stop included) or ``"180,240,300"`` → speeds [km/h]."""
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            start, stop, step = parts
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            speeds = [start + k * step for k in range(n)]
        else:
            speeds = [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise StudyError("speeds", f"must be START:STOP:STEP (e.g. 60:420:30) or a comma "
                                     f"list of km/h, got {text!r}") from None
    if not speeds or any(not (0 < v <= 600) for v in speeds):
        raise StudyError("speeds", f"every speed must be in (0, 600] km/h, got {text!r}")
    return speeds


def critical_speeds(study: Study, v_min_kmh: float = 0.0, v_max_kmh: float = 600.0) -> dict:
    """Resonance and cancellation speeds [km/h] of the first vertical mode of a span.

    Returns
    -------
    dict
        ``f1_hz`` (computed from the bridge model), ``car_length_m``, ``span_m``,
        ``resonance_kmh`` {i: v}, ``cancellation_kmh`` {i: v}, for speeds in
        ``[v_min_kmh, v_max_kmh]``.
    """
    from fmus.bridge.kernel import BridgeKernel, BridgeParams

    kernel = BridgeKernel(BridgeParams(**study.bridge.fmu_parameters()), n_contacts=1)
    f1 = float(kernel.modes().of_kind("vertical")[0])
    d = float(study.train.cars[0]["L_c"])
    span = study.bridge.span_length
    resonance, cancellation = {}, {}
    for i in range(1, 50):
        v = f1 * d / i * 3.6
        if v_min_kmh <= v <= v_max_kmh:
            resonance[i] = v
        w = 2 * f1 * span / (2 * i - 1) * 3.6
        if v_min_kmh <= w <= v_max_kmh:
            cancellation[i] = w
    return {"f1_hz": f1, "car_length_m": d, "span_m": span,
            "resonance_kmh": resonance, "cancellation_kmh": cancellation}


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` produced."""

    results: dict
    files: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)
    json_path: Path | None = None
    wall_time: float = 0.0
    computed: int = 0  # samples computed by this call (0 when every study was already done)


def index_exceedance(f, channels: Sequence[str], n_grid: int = 201) -> dict:
    """Exceedance probabilities of one index over several channels, from an open result file.

    The extreme value ``W = max_k max_t X_k`` over the channels (e.g. the four wheelsets of a
    car) is one more functional of the sample; its density is that of its equivalent
    extreme-value process (:func:`pdem.gpdee.extreme_value`), as for a single channel.

    Returns
    -------
    dict
        ``labels``, ``limits`` (the first channel's), ``exceedance`` (list per limit),
        ``mean_of_max`` and ``std_of_max`` (probability-weighted moments of ``W``).
    """
    from pdem.gpdee import extreme_value
    from pdem.study import weighted_moments

    p = f["probabilities"][()]
    maxima = np.max([f[f"channels/{c}/extreme/maxima"][()] for c in channels], axis=0)
    first = f[f"channels/{channels[0]}/extreme/limits"]
    limits = [float(v) for v in first[()]]
    labels = [s for s in str(first.attrs.get("labels", "")).split(";") if s]
    ev = extreme_value(maxima, p, n_grid=n_grid)
    mean, std = weighted_moments(maxima[:, None], p)
    return {"labels": labels, "limits": limits,
            "exceedance": [float(ev.exceedance(v)) for v in limits],
            "mean_of_max": float(mean[0]), "std_of_max": float(std[0])}


def _study_file(out_dir: Path, case: str, speed: float) -> Path:
    return out_dir / f"{case}_{speed:g}kmh.h5"


def _summarise(path: Path, channels: Sequence[str]) -> dict:
    """Mean and std of the maxima per channel, and the Fig. 8 density, from one result file."""
    import h5py

    from pdem.study import weighted_moments

    out: dict = {}
    with h5py.File(path, "r") as f:
        p = f["probabilities"][()]
        for name in channels:
            maxima = f[f"channels/{name}/extreme/maxima"][()]
            mean, std = weighted_moments(maxima[:, None], p)
            out[name] = {"mean_of_max": float(mean[0]), "std_of_max": float(std[0])}
        indices = {q: index_exceedance(f, chans) for q, chans in SWEEP_INDICES.items()
                   if all(f"channels/{c}/extreme" in f for c in chans)}
        if indices:
            out["indices"] = indices
        g = f[f"channels/{_FIG8_CHANNEL}"]
        if "pdf" in g:
            out["fig8"] = {"grid": g["pdf_grid"][()], "front": g["pdf_front_position"][()],
                           "pdf": g["pdf"][()]}
    return out


def run_sweep(study: Study, *, out_dir: str | Path, speeds_kmh: Sequence[float],
              cases: Sequence[str], n_points: int | None = None,
              point_set_name: str | None = None,
              seed: int | None = None, engine: str | None = "monolithic", workers: int = 1,
              scheduler=None, json_path: str | Path | None = None,
              figures: str | Path | None = None, settings=None,
              progress: bool = True) -> SweepOutcome:
    """Run (or resume) the sweep and summarise it.

    Parameters
    ----------
    study : Study
        The base study; each point of the sweep overrides ``train.speed_kmh`` and
        ``track.irregularity``.
    out_dir : str or Path
        Directory of the per-study result files.
    speeds_kmh : sequence of float
    cases : sequence of str
        Irregularity cases (``vertical``, ``cross-level``, ``alignment``, ``all``).
    n_points, point_set_name, seed
        The representative points of every study (:func:`run_pdem`; default: the
        representation's own, the 2 N_total + 1 Θ points of the random-function representation
        or 300 GP points for SHF).
    engine : str, optional
        ``"monolithic"`` by default (the batched fast path: a sweep is thousands of runs; the
        co-simulation agrees with it to 0.2 % of peak, ``tests/orchestrator``); ``None`` takes the
        study's engine.
    workers, scheduler
        Executor of the studies' samples: one pool of ``workers`` processes, or one client of
        the scheduler, for the whole sweep (each worker keeps its model between the samples of
        a study).
    json_path, figures : optional
        Where to write the summary JSON and the figures.
    settings : StochasticSettings, optional
        Default: :data:`SWEEP_CHANNELS` and the car-1 indices of :data:`SWEEP_INDICES`, the
        GPDEE solved for the car-body acceleration only (the Fig. 8 density); the other channels
        need only their maxima.

    Returns
    -------
    SweepOutcome
    """
    speeds = [float(v) for v in speeds_kmh]
    for case in cases:
        if case not in IRREGULARITY_CASES or case == "none":
            raise StudyError("cases", f"each case must be one of "
                                        f"{[c for c in IRREGULARITY_CASES if c != 'none']}, "
                                        f"got {case!r}")
    if not speeds:
        raise StudyError("speeds", "must name at least one speed")
    settings = settings or StochasticSettings(
        channels=SWEEP_CHANNELS + tuple(c for chans in SWEEP_INDICES.values() for c in chans),
        densities=(_FIG8_CHANNEL,))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rf = study.track.representation == "random-function"
    results = {"speeds_kmh": speeds,
               "n_points": ("2 N_total + 1" if rf else 300) if n_points is None else int(n_points),
               "point_set": point_set_name or ("theta" if rf else "gp"),
               "engine": engine or study.engine.name, "cases": {},
               "critical_speeds": critical_speeds(study, min(speeds) * 0.95,
                                                   max(speeds) * 1.05)}
    files: dict = {}
    fig8: dict = {}
    with _sweep_executor(workers, scheduler) as (pool, client):
        computed = _run_studies(study, out, speeds, cases, settings, results, files, fig8,
                                dict(n_points=n_points, point_set_name=point_set_name, seed=seed,
                                     engine=engine, workers=workers, scheduler=client,
                                     settings=settings, progress=progress, pool=pool))
    outcome = SweepOutcome(results=results, files=files, wall_time=time.perf_counter() - t0,
                           computed=computed)
    if json_path is not None:
        jp = Path(json_path)
        jp.parent.mkdir(parents=True, exist_ok=True)
        jp.write_text(json.dumps(results, indent=2) + "\n")
        outcome.json_path = jp
    if figures is not None:
        outcome.figures = plot_sweep(results, fig8, figures, study)
        outcome.figures += plot_index_sweep(results, figures)
    return outcome


_INDEX_TITLES = {
    "Q_over_P": "car 1, worst wheelset: derailment quotient Q/P",
    "unloading": "car 1, worst wheelset: wheel unloading ΔP/P",
    "lateral_force": "car 1, worst wheelset: wheelset lateral force ΣY",
    "sperling_z": "car 1 body: Sperling index W_z, vertical",
    "sperling_y": "car 1 body: Sperling index W_z, lateral",
    "comfort": "car 1 body: EN 12299 comfort index N",
}


def plot_index_sweep(results: dict, out_dir: str | Path) -> list[Path]:
    """One figure per index against speed: (a) the mean and mean + 2 std of its maximum over
    the passage with the limits marked, (b) the probability of exceeding each limit, per
    irregularity case (colour and marker) and limit (line style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    speeds = np.array(results["speeds_kmh"])
    per_case = results.get("indices", {})
    names = list(dict.fromkeys(q for rows in per_case.values() for q in rows))
    markers, styles = "osD^v<>", ("-", "--", ":", "-.")
    written = []
    for q in names:
        scale, unit = (1e-3, " [kN]") if q == "lateral_force" else (1.0, " [–]")
        fig, (am, ax) = plt.subplots(1, 2, figsize=(11, 5.6), constrained_layout=True)
        limits_drawn = False
        for c, (case, rows) in enumerate(per_case.items()):
            if q not in rows:
                continue
            row = rows[q]
            mk = markers[c % len(markers)]
            mean, std = np.array(row["mean_of_max"]), np.array(row["std_of_max"])
            am.plot(speeds, scale * mean, color=f"C{c}", marker=mk, ms=4, lw=1.1,
                    label=f"{case}: mean")
            am.plot(speeds, scale * (mean + 2 * std), color=f"C{c}", marker=mk, ms=3, lw=0.8,
                    ls="--", mfc="none", label=f"{case}: mean + 2 std")
            if not limits_drawn:
                for j, (label, limit) in enumerate(zip(row["labels"], row["limits"])):
                    am.axhline(scale * limit, color="tab:red", ls=styles[j % len(styles)],
                               lw=0.9, label=f"limit {scale * limit:g} ({label})")
                limits_drawn = True
            pe = np.array(row["exceedance"])  # (n_speeds, n_limits)
            for j, (label, limit) in enumerate(zip(row["labels"], row["limits"])):
                ax.plot(speeds, pe[:, j], color=f"C{c}", marker=mk,
                        ls=styles[j % len(styles)], ms=4, lw=1.1,
                        label=f"{case}: > {scale * limit:g}")
        am.set_xlabel("train speed [km/h]")
        am.set_ylabel(f"maximum over the passage{unit}")
        am.set_ylim(bottom=0)
        am.grid(alpha=0.3)
        am.set_title("(a) maximum over the passage", fontsize=10)
        am.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
        ax.set_xlabel("train speed [km/h]")
        ax.set_ylabel("probability of exceedance over the passage")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.set_title("(b) probability of exceeding each limit", fontsize=10)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
        fig.suptitle(f"{_INDEX_TITLES.get(q, q)}: {results['n_points']} "
                     f"{results['point_set']} points per study")
        path = out / f"sweep_{q}_exceedance.png"
        fig.savefig(path, dpi=150)
        plt.close(fig)
        written.append(path)
    return written


@contextlib.contextmanager
def _sweep_executor(workers: int, scheduler):
    """``(pool, client)`` for a whole sweep: a local :class:`~pdem.study.WorkerPool`, a
    dask client (connected once, to a given address), or neither (in-process)."""
    from pdem.study import WorkerPool

    if scheduler is not None:
        import distributed

        if isinstance(scheduler, distributed.Client):
            yield None, scheduler
            return
        with distributed.Client(scheduler) as client:
            yield None, client
        return
    if int(workers) > 1:
        with WorkerPool(int(workers), preload=("orchestrator.analysis.stochastic",)) as pool:
            yield pool, None
        return
    yield None, None


def _run_studies(study: Study, out: Path, speeds, cases, settings, results: dict, files: dict,
                 fig8: dict, options: dict) -> int:
    """Run (or resume) every study of the sweep and summarise it into ``results``; returns
    the samples computed."""
    computed = 0
    for case in cases:
        per_case = {name: {"mean_of_max": [], "std_of_max": []} for name in settings.channels}
        per_index: dict = {}
        for v in speeds:
            st = study.with_overrides({"train.speed_kmh": v, "track.irregularity": case})
            path = _study_file(out, case, v)
            logger.info("sweep: %s at %g km/h -> %s", case, v, path)
            done = run_pdem(st, out=path, **options)
            computed += done.computed
            summary = _summarise(path, settings.channels)
            for name in settings.channels:
                per_case[name]["mean_of_max"].append(summary[name]["mean_of_max"])
                per_case[name]["std_of_max"].append(summary[name]["std_of_max"])
            files[f"{case}@{v:g}"] = str(path)
            if "fig8" in summary:
                fig8[(case, v)] = summary["fig8"]
            for q, row in summary.get("indices", {}).items():
                entry = per_index.setdefault(q, {"labels": row["labels"],
                                                 "limits": row["limits"], "exceedance": [],
                                                 "mean_of_max": [], "std_of_max": []})
                for key in ("exceedance", "mean_of_max", "std_of_max"):
                    entry[key].append(row[key])
        results["cases"][case] = per_case
        if per_index:
            results.setdefault("indices", {})[case] = per_index
    return computed


def _fastest(speeds: dict, n: int = 3):
    """The ``n`` lowest orders (fastest speeds) of a resonance/cancellation table: the slower
    orders crowd the low speeds of a figure unreadably."""
    return sorted(speeds.items(), key=lambda kv: int(kv[0]))[:n]


def plot_sweep(results: dict, fig8: dict, out_dir: str | Path, study: Study) -> list[Path]:
    """Figures like the paper's Figs. 7, 9, 10 (mean and std of the maxima against speed, per
    case, with the predicted resonance and cancellation speeds marked) and Fig. 8 (density of the
    car-body acceleration when car 1 crosses the middle of span 1, per speed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    speeds = np.array(results["speeds_kmh"])
    crit = results["critical_speeds"]
    labels = {"car1.body.az": ("fig7_car_body_acceleration", "car-1 body vertical acceleration",
                               "m/s²"),
              "bridge.span1.mid.z": ("fig9_midspan_deflection", "span-1 mid-span deflection",
                                     "mm"),
              "bridge.span1.mid.az": ("fig10_midspan_acceleration",
                                      "span-1 mid-span vertical acceleration", "m/s²")}
    #: case → (marker, line style, marker size): distinguishable where curves coincide (the
    #: cross-level curve lies under the alignment curve in Fig. 7)
    look = {"vertical": ("o", "-", 6), "cross-level": ("s", "--", 8),
            "alignment": ("^", ":", 5), "all": ("D", "-.", 4)}
    written = []
    for name, (stem, title, unit) in labels.items():
        if not any(name in per for per in results["cases"].values()):
            continue
        scale = 1e3 if unit == "mm" else 1.0
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), sharex=True)
        for c, (case, per) in enumerate(results["cases"].items()):
            if name not in per:
                continue
            mk, ls, ms = look.get(case, ("o", "-", 5))
            style = dict(color=f"C{c}", marker=mk, ls=ls, ms=ms, lw=1.2, mfc="none", mew=1.2,
                         label=case)
            axes[0].plot(speeds, scale * np.array(per[name]["mean_of_max"]), **style)
            axes[1].plot(speeds, scale * np.array(per[name]["std_of_max"]), **style)
        for ax, what in zip(axes, ("mean", "standard deviation")):
            for i, v in _fastest(crit["resonance_kmh"]):
                if speeds.min() <= v <= speeds.max():
                    ax.axvline(v, color="tab:red", ls="--", lw=0.8)
                    ax.text(v, 1.0, f" res. i={i}", color="tab:red", fontsize=7, rotation=90,
                            va="top", transform=ax.get_xaxis_transform())
            for i, v in _fastest(crit["cancellation_kmh"]):
                if speeds.min() <= v <= speeds.max():
                    ax.axvline(v, color="tab:gray", ls=":", lw=0.8)
                    ax.text(v, 0.0, f" canc. i={i}", color="tab:gray", fontsize=7, rotation=90,
                            va="bottom", transform=ax.get_xaxis_transform())
            ax.set_xlabel("train speed [km/h]")
            ax.set_ylabel(f"{what} of max |response| [{unit}]")
            ax.grid(alpha=0.3)
        fig.suptitle(f"{title}: maximum over the passage, {results['n_points']} "
                     f"{results['point_set']} points (f₁ = {crit['f1_hz']:.2f} Hz)")
        fig.tight_layout(rect=(0, 0.08, 1, 1))
        fig.legend(*axes[0].get_legend_handles_labels(), title="irregularity",
                   loc="lower center", ncol=4, fontsize=8, title_fontsize=8)
        path = out / f"{stem}.png"
        fig.savefig(path, dpi=150)
        plt.close(fig)
        written.append(path)

    if fig8:
        # car 1's body centre at mid-span of span 1: front = L/2 + L_c/2
        front = study.bridge.span_length / 2 + float(study.train.cars[0]["L_c"]) / 2
        fig, ax = plt.subplots(figsize=(7, 4.5))
        cmap = plt.get_cmap("viridis")
        cases = [case for case, _ in fig8]
        shown = "vertical" if "vertical" in cases else cases[0]
        chosen = sorted(k for k in fig8 if k[0] == shown)
        for j, key in enumerate(chosen):
            d = fig8[key]
            k = int(np.argmin(np.abs(d["front"] - front)))
            ax.plot(d["grid"], d["pdf"][k], color=cmap(j / max(1, len(chosen) - 1)),
                    label=f"{key[1]:g} km/h")
        ax.set_xlabel("car-1 body vertical acceleration [m/s²]")
        ax.set_ylabel("probability density [1/(m/s²)]")
        ax.set_title(f"Fig. 8: density when car 1 crosses the middle of span 1 ({chosen[0][0]})")
        ax.legend(fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out / "fig8_car_body_density_midspan.png"
        fig.savefig(path, dpi=150)
        plt.close(fig)
        written.append(path)
    return written
