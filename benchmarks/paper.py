"""Reproduce the paper's Section 3 and write every number and figure of ``docs/validation.md``.

Run (about 20–30 minutes on 2 cores with the monolithic engine; each study file resumes, so an
interrupted run continues where it stopped)::

    python benchmarks/paper.py --results results/paper --figures docs/figures \\
        --json docs/figures/paper_numbers.json [--full-sweep] [--cosim]

Steps (each a library call that the CLI also offers):

1. PDEM, 300 GP points, the paper's case (``trainbridge pdem --engine monolithic``);
2. MCS, 5000 samples (``trainbridge mcs --engine monolithic``) and the comparison
   (``trainbridge compare``);
3. the figures of Figs. 4–6 (``trainbridge plot pdem.h5 --mcs mcs.h5``);
4. the paper's scalar claims: the largest coefficient of variation at the peaks of the mean
   deck acceleration (Fig. 4), the min/max ratio of the car-body displacement std (Fig. 5);
5. the reduced sweep (vertical case, 40 GP points, 60–420 km/h) and, with ``--full-sweep``,
   the paper's (four cases, 300 points) — ``trainbridge sweep``;
6. beyond the paper: the sensitivity to the wavelength band (1–80, 2–80, 5–80 m), a
   convergence study in the number of points for the GP set against rank-rearranged GP,
   scrambled Sobol and GF-discrepancy sets (deviation from MCS-5000), and, with ``--cosim``,
   the whole PDEM study on the co-simulation engine for its cost.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import h5py  # noqa: E402
import numpy as np  # noqa: E402

logger = logging.getLogger("paper")

CHANNELS = ("bridge.span1.mid.az", "bridge.span1.mid.z", "car1.body.az", "car1.body.z")


def _peaks(mean: np.ndarray, min_separation: int) -> np.ndarray:
    """Indices of the local maxima of ``|mean|`` at least ``min_separation`` steps apart."""
    a = np.abs(mean)
    idx = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) + 1
    keep: list[int] = []
    for i in idx[np.argsort(-a[idx])]:
        if all(abs(i - j) >= min_separation for j in keep):
            keep.append(int(i))
    return np.array(sorted(keep), dtype=int)


def scalar_claims(pdem_path: Path) -> dict:
    """The paper's Section 3.2 scalar claims, from a PDEM result file.

    * Coefficient of variation of the deck acceleration: "the standard deviation in Fig. 4(d)
      divided by the average value at each peak in Fig. 4(c)"; the paper's largest: 16.92 %.
      Peaks of the mean curve while the train is on the bridge, those above 20 % of the largest.
    * Ratio of the minimum to the maximum of the car-body displacement std (Fig. 5(d)); the
      paper: 0.62, "close to the modulation rate 0.7" (the std on the bridge against the std on
      the embankment).
    """
    with h5py.File(pdem_path, "r") as f:
        h = float(f["time"][1] - f["time"][0])
        front = f["front_position"][()]
        speed = float(front[1] - front[0]) / h
        m_az, s_az = f["channels/bridge.span1.mid.az/mean"][()], \
            f["channels/bridge.span1.mid.az/std"][()]
        s_z = f["channels/car1.body.z/std"][()]
    # peaks half a period of the first bending mode apart at least (6.3 Hz → 80 ms); the major
    # ones (above half the largest |mean|), while the train is on the bridge
    pk = _peaks(m_az, max(1, int(0.04 / h)))
    pk = pk[np.abs(m_az[pk]) > 0.5 * np.abs(m_az).max()]
    cov = s_az[pk] / np.abs(m_az[pk])
    j = int(np.argmax(cov))
    top = int(np.argmax(np.abs(m_az)))
    # car-body displacement std: skip the first 2 s of run-in transient (the car starts at rest)
    settled = front > front[0] + 2.0 * speed
    s = s_z[settled]
    return {
        "deck_acc_cov_max": float(cov[j]),
        "deck_acc_cov_at_front_m": float(front[pk[j]]),
        "deck_acc_cov_peaks": int(pk.size),
        "deck_acc_cov_at_largest_peak": float(s_az[top] / abs(m_az[top])),
        "deck_acc_largest_mean_peak": float(abs(m_az[top])),
        "deck_acc_std_there": float(s_az[top]),
        "car_body_z_std_min_over_max": float(s.min() / s.max()),
        "car_body_z_std_min_at_front_m": float(front[settled][np.argmin(s)]),
        "car_body_z_std_max_at_front_m": float(front[settled][np.argmax(s)]),
        "sqrt_c": float(np.sqrt(0.7)),
    }


def mcs_noise_floor(mcs_path: Path, n_small: int = 300) -> dict:
    """How far the comparison metric ``max_t |a − b| / max_t |b|`` is from zero by sampling alone.

    Two independent halves of the MCS file against each other, and its first ``n_small`` samples
    (plain Monte Carlo with as many samples as the PDEM study has points) against all of it.
    """
    out = {}
    with h5py.File(mcs_path, "r") as f:
        for name in CHANNELS:
            x = f[f"channels/{name}/samples"][()]
            half = x.shape[0] // 2
            a, b, small = x[:half], x[half:], x[:n_small]

            def dev(u, v):
                return float(np.abs(u - v).max() / np.abs(v).max())

            out[name] = {
                "halves_mean": dev(a.mean(0), b.mean(0)), "halves_std": dev(a.std(0), b.std(0)),
                f"mc{n_small}_vs_all_mean": dev(small.mean(0), x.mean(0)),
                f"mc{n_small}_vs_all_std": dev(small.std(0), x.std(0)),
            }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", default="results/paper", help="study files (resumable)")
    parser.add_argument("--figures", default="docs/figures", help="figures written here")
    parser.add_argument("--json", default="docs/figures/paper_numbers.json")
    parser.add_argument("--workers", type=int, default=max(1, len(os.sched_getaffinity(0))))
    parser.add_argument("--full-sweep", action="store_true",
                        help="also the paper's sweep: 4 cases x 13 speeds x 300 points")
    parser.add_argument("--cosim", action="store_true",
                        help="also the PDEM-300 study on the co-simulation engine (cost)")
    parser.add_argument("--replot-sweeps", action="store_true",
                        help="only redraw Figs. 7, 9 and 10 of every sweep from the summaries "
                             "already in --figures (sweep_*.json and --json's "
                             "sweep_vertical_gp40); computes nothing")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.replot_sweeps:
        for path in replot_sweeps(Path(args.figures), Path(args.json)):
            print(f"wrote {path}")
        return 0

    from orchestrator.report.figures import plot_stochastic
    from orchestrator.analysis.compare import compare_results
    from orchestrator.analysis.stochastic import StochasticSettings, run_mcs, run_pdem
    from orchestrator.config.study import load_study
    from orchestrator.analysis.sweep import run_sweep

    res = Path(args.results)
    figs = Path(args.figures)
    res.mkdir(parents=True, exist_ok=True)
    figs.mkdir(parents=True, exist_ok=True)
    out: dict = {"command": " ".join(["python", "benchmarks/paper.py", *(argv or sys.argv[1:])])}
    study = load_study(overrides={"track.representation": "shf"})  # the paper's method
    common = dict(engine="monolithic", workers=args.workers, progress=False)
    moments_only = StochasticSettings(channels=CHANNELS, densities=())

    # 1–3: PDEM-300 against MCS-5000, Figs. 4–6
    t = time.perf_counter()
    pdem = run_pdem(study, out=res / "pdem_gp300.h5", n_points=300, **common)
    # every history kept: mcs_noise_floor splits them into halves (the default keeps 1000)
    mcs = run_mcs(study, out=res / "mcs5000.h5", n_samples=5000, seed=0,
                  settings=StochasticSettings(channels=CHANNELS, keep_samples=5000), **common)
    out["pdem_vs_mcs"] = compare_results(pdem.path, mcs.path)
    out["figures_4_6"] = [str(p) for p in plot_stochastic(pdem.path, figs / "fig4-6",
                                                          mcs=mcs.path)]
    out["claims"] = scalar_claims(pdem.path)
    out["mcs_noise_floor"] = mcs_noise_floor(mcs.path)
    logger.info("PDEM vs MCS done in %.0f s", time.perf_counter() - t)

    # 5: the sweep (reduced; the paper's with --full-sweep)
    sweep = run_sweep(study, out_dir=res / "sweep_vertical_gp40", speeds_kmh=range(60, 421, 30),
                      cases=["vertical"], n_points=40, json_path=res / "sweep_vertical_gp40.json",
                      figures=figs / "sweep_vertical_gp40", **common)
    out["sweep_vertical_gp40"] = sweep.results
    if args.full_sweep:
        full = run_sweep(study, out_dir=res / "sweep_full_gp300", speeds_kmh=range(60, 421, 30),
                         cases=["vertical", "cross-level", "alignment", "all"], n_points=300,
                         json_path=res / "sweep_full_gp300.json",
                         figures=figs / "sweep_full_gp300", **common)
        out["sweep_full_gp300"] = full.results

    # 6a: wavelength band
    band = {}
    for lo in (1.0, 2.0, 5.0):
        st = study.with_overrides({"track.wavelength_min": lo})
        r = run_pdem(st, out=res / f"band_{lo:g}-80m_gp300.h5", n_points=300,
                     settings=moments_only, **common)
        with h5py.File(r.path, "r") as f:
            band[f"{lo:g}-80 m"] = {
                name: {"std_max": float(f[f"channels/{name}/std"][()].max()),
                       "mean_of_max": float(f["probabilities"][()]
                                            @ f[f"channels/{name}/extreme/maxima"][()])}
                for name in CHANNELS}
            band[f"{lo:g}-80 m"]["dt"] = float(f["time"][1] - f["time"][0])
    out["band_sensitivity"] = band

    # 6b: convergence in the number of points, against MCS-5000
    conv: dict = {}
    for name in ("gp", "rank-gp", "sobol", "gf"):
        conv[name] = {}
        for n in (50, 100, 200, 300, 600):
            path = res / f"conv_{name}_{n}.h5"
            seed = None if name in ("gp", "rank-gp") else 1
            r = run_pdem(study, out=path, n_points=n, point_set_name=name, seed=seed,
                         settings=moments_only, **common)
            cmp = compare_results(r.path, mcs.path)["channels"]
            conv[name][n] = {ch: {"mean": cmp[ch]["mean_deviation"],
                                  "std": cmp[ch]["std_deviation"]} for ch in CHANNELS}
    out["convergence_vs_mcs5000"] = conv
    _plot_convergence(conv, figs / "convergence_points.png")

    # 6c: cost of the whole study on the co-simulation engine
    if args.cosim:
        r = run_pdem(study, out=res / "pdem_gp300_cosim.h5", n_points=300, engine="cosim",
                     workers=args.workers, progress=False)
        with h5py.File(r.path, "r") as f, h5py.File(pdem.path, "r") as g:
            out["cost"] = {"cosim_samples_s": float(f.attrs["samples_wall_time"]),
                           "monolithic_samples_s": float(g.attrs["samples_wall_time"])}
        out["cosim_vs_monolithic"] = compare_results(r.path, pdem.path, allow_same_method=True)

    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
    print(f"wrote {args.json}")
    return 0


def replot_sweeps(figs: Path, numbers: Path) -> list[Path]:
    """Figs. 7, 9 and 10 of each sweep whose summary is stored, into ``figs/<sweep name>/``.

    Fig. 8 needs the densities of the study files and is not redrawn.
    """
    from orchestrator.config.study import load_study
    from orchestrator.analysis.sweep import plot_sweep

    summaries = {p.stem: json.loads(p.read_text()) for p in sorted(figs.glob("sweep_*.json"))}
    if numbers.is_file():
        stored = json.loads(numbers.read_text())
        for key in ("sweep_vertical_gp40", "sweep_full_gp300"):
            if key in stored and key not in summaries:
                summaries[key] = stored[key]
    study = load_study(overrides={"track.representation": "shf"})  # the paper's method
    written: list[Path] = []
    for stem, results in summaries.items():
        written += plot_sweep(results, {}, figs / stem, study)
    return written


def _plot_convergence(conv: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, ch in zip(axes, ("bridge.span1.mid.az", "car1.body.az")):
        for name, rows in conv.items():
            ns = sorted(rows)
            ax.loglog(ns, [100 * rows[n][ch]["std"] for n in ns], "o-", label=f"{name} (std)")
            ax.loglog(ns, [100 * rows[n][ch]["mean"] for n in ns], "x--", alpha=0.6,
                      label=f"{name} (mean)")
        ax.set_title(ch)
        ax.set_xlabel("number of representative points")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("max deviation from MCS-5000 [% of its max]")
    axes[1].legend(fontsize=7, ncol=2)
    fig.suptitle("PDEM convergence in the number of points; two MCS-2500 halves differ by 4.7 % "
                 "(deck) and 6.0 % (car body) in the std")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
