"""Exact moments (PEM) and the random-function PDEM on the default study: every number of
``docs/validation.md``'s section "Against the exact moments".

Run (monolithic engine; each study file is reused if present, so a rerun continues)::

    python benchmarks/pem_study.py --results results/pem --figures docs/figures/pem \\
        --json docs/figures/pem_numbers.json [--workers 2]

Steps (each a library call that the CLI also offers):

1. PEM quadrature convergence: ``trainbridge pem --wavenumbers N`` for N = 25 … 300 and the
   three spacings of ``[track] wavenumber_spacing``; the reference is log-linear with N = 300;
2. the target study: random-function PDEM with ``2N + 1`` Θ points
   (``[track] representation = "random-function"``, ``trainbridge pdem``), SHF + GP (the paper's
   PDEM) and SHF Monte Carlo with as many points, each against PEM (``trainbridge compare``);
3. the distribution of the maximum over the passage (50/90/99 % quantiles) of the
   random-function PDEM against a Gaussian Monte Carlo of the same representation with 5000
   samples, with its 95 % bootstrap interval. The samples are those ``trainbridge mcs`` draws on
   the random-function study, computed by superposition of the PEM responses (the model is
   linear: :func:`gaussian_mcs`; the first samples are also run through the engine and agree to
   round-off), 5000 engine runs being out of reach on the shared machine;
4. the GPDEE densities of the random-function PDEM against histograms of that Monte Carlo (L1
   distance) at the instants of the Figs. 4–6 slices;
5. the convergence figure: deviation from PEM against the number of points for MC, SHF + GP,
   SHF + Sobol and the random-function points.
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

from pdem.extremes import weighted_quantiles  # noqa: E402

logger = logging.getLogger("pem_study")

CHANNELS = ("bridge.span1.mid.az", "bridge.span1.mid.z", "car1.body.az", "car1.body.z")
TARGET = ("bridge.span1.mid.az", "bridge.span1.mid.z", "car1.body.az")
QUANTILES = (0.5, 0.9, 0.99)


def _std(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        return {c: f[f"channels/{c}/std"][()] for c in CHANNELS if f"channels/{c}/std" in f}


#: PEM runs of the quadrature study: spacing → wavenumber counts (the reference: the last).
PEM_RUNS = {"log-linear": (50, 100, 150, 300), "log": (50, 100, 150),
            "omega": (25, 50, 100, 150, 200)}
REFERENCE = "pem_log-linear300.h5"


def _complete(path: Path) -> bool:
    """A finished stochastic result file (every sample done, statistics written)."""
    if not path.exists():
        return False
    try:
        with h5py.File(path, "r") as f:
            return bool(f["done"][()].all()) and all(
                f"channels/{c}/std" in f for c in CHANNELS)
    except OSError:
        return False


def pem_convergence(study, res: Path) -> dict:
    """Max std deviation from the reference PEM run (:data:`REFERENCE`), per spacing and N,
    as a fraction of the reference's peak; and each run's wall time (if computed here)."""
    from orchestrator.analysis.pem import run_pem

    out: dict = {"runs": {}}
    for spacing, ns in PEM_RUNS.items():
        st = study.with_overrides({"track.wavenumber_spacing": spacing})
        for n in ns:
            path = res / f"pem_{spacing}{n}.h5"
            if not path.exists():
                r = run_pem(st, out=path, n_wavenumbers=n, channels=CHANNELS, progress=False)
                out["runs"][f"{spacing}{n}"] = r.wall_time
    ref = _std(res / REFERENCE)
    table: dict = {}
    for spacing, ns in PEM_RUNS.items():
        table[spacing] = {}
        for n in ns:
            s = _std(res / f"pem_{spacing}{n}.h5")
            table[spacing][n] = {c: float(np.max(np.abs(s[c] - ref[c])) / ref[c].max())
                                 for c in CHANNELS}
    out["deviation_from_reference"] = table
    out["reference"] = REFERENCE
    return out


def _superposed_maxima(model, mean, basis, x, y, chunk: int = 1000) -> np.ndarray:
    """``max_t |y|`` of the samples with coefficients ``x, y`` superposed on the PEM responses
    (the model is linear), formed ``chunk`` samples at a time."""
    return np.concatenate([np.abs(model.superpose(mean, basis, x[s:s + chunk],
                                                  y[s:s + chunk])).max(axis=1)
                           for s in range(0, x.shape[0], chunk)])


def maxima_quantiles(pdem_path: Path, mcs: dict, n_boot: int = 1000) -> dict:
    """Quantiles of ``max_t |X|``: PDEM (its weighted maxima and its extreme-value CDF) against
    the MCS, with the MCS's 95 % bootstrap interval."""
    rng = np.random.default_rng(1)
    out: dict = {}
    with h5py.File(pdem_path, "r") as fp:
        prob = fp["probabilities"][()]
        for c in CHANNELS:
            wp = fp[f"channels/{c}/extreme/maxima"][()]
            wm = mcs["maxima"][c]
            grid, cdf = fp[f"channels/{c}/extreme/grid"][()], fp[f"channels/{c}/extreme/cdf"][()]
            q_mc = np.quantile(wm, QUANTILES)
            boot = np.array([np.quantile(wm[rng.integers(0, wm.size, wm.size)], QUANTILES)
                             for _ in range(n_boot)])
            lo, hi = np.quantile(boot, 0.025, axis=0), np.quantile(boot, 0.975, axis=0)
            q_pts = weighted_quantiles(wp, prob, QUANTILES)
            closure = fp.get(f"channels/{c}/extreme/closure_maxima")
            if closure is not None:
                q_cl = np.quantile(closure[()], QUANTILES)
                out.setdefault("closure", {})[c] = {
                    "paths": int(closure.shape[0]), "quantiles": q_cl.tolist(),
                    "dev": (q_cl / q_mc - 1).tolist()}
            keep = np.concatenate([[True], np.diff(cdf) > 0])
            q_ev = np.interp(QUANTILES, cdf[keep], grid[keep])
            out[c] = {"quantiles": list(QUANTILES), "mcs": q_mc.tolist(),
                      "mcs_ci95": [lo.tolist(), hi.tolist()],
                      "pdem_samples": q_pts.tolist(), "pdem_extreme_value": q_ev.tolist(),
                      "dev_samples": (q_pts / q_mc - 1).tolist(),
                      "dev_extreme_value": (q_ev / q_mc - 1).tolist(),
                      "ci_halfwidth": ((hi - lo) / 2 / q_mc).tolist()}
    return out


def density_l1(pdem_path: Path, mcs: dict, n_slices: int = 4) -> dict:
    """L1 distance ``∫ |p_GPDEE − p_hist| dx`` at the Figs. 4–6 slice instants, and the same for
    two halves of the MCS (its own noise)."""
    from orchestrator.io.export import slice_positions

    out: dict = {}
    with h5py.File(pdem_path, "r") as fp:
        import tomllib

        study = tomllib.loads(str(fp.attrs["study"]))
        length = study["bridge"]["n_spans"] * study["bridge"]["span_length"]
        front = fp["front_position"][()]
        for c in CHANNELS:
            g = fp[f"channels/{c}"]
            if "pdf" not in g:
                continue
            pdf, grid, pos = g["pdf"][()], g["pdf_grid"][()], g["pdf_front_position"][()]
            rows = []
            for j, target in enumerate(slice_positions(front, n_slices, bridge_length=length)):
                k = int(np.argmin(np.abs(pos - target)))
                x = mcs["slices"][c][:, j][:, None]  # the MCS at the same instant
                step = 0
                if abs(front[mcs["slice_steps"][j]] - pos[k]) > 1e-9:
                    raise RuntimeError("the MCS slice instants differ from the density's")
                dx = grid[1] - grid[0]
                edges = np.concatenate([grid - dx / 2, [grid[-1] + dx / 2]])
                hist = np.histogram(x[:, step], bins=edges)[0] / (x.shape[0] * dx)
                half = x.shape[0] // 2
                h1 = np.histogram(x[:half, step], bins=edges)[0] / (half * dx)
                h2 = np.histogram(x[half:, step], bins=edges)[0] / ((x.shape[0] - half) * dx)
                rows.append({"front_position": float(pos[k]),
                             "l1_gpdee_vs_mcs": float(np.sum(np.abs(pdf[k] - hist)) * dx),
                             "l1_mcs_halves": float(np.sum(np.abs(h1 - h2)) * dx)})
            out[c] = rows
    return out


def gaussian_mcs(rf, res: Path, n_samples: int, seed: int = 0, n_check: int = 8) -> dict:
    """Gaussian Monte Carlo of the fixed-frequency representation, by superposition.

    The model is linear in the irregularity (checked by every PEM run), so a sample with
    coefficients ``X, Y`` is ``y₀ + Σ_k X_k y^c_k + Y_k y^s_k`` with the PEM responses ``y^c, y^s``:
    one PEM run and a matrix product instead of ``n_samples`` engine runs. The points are those
    ``trainbridge mcs`` draws for this study (``pdem.points.mc_points`` with ``seed``); the first
    ``n_check`` samples are also run through the engine and must agree (``check``: the largest
    difference, relative to the channel's peak).

    Returns
    -------
    dict
        ``mean``, ``std`` (channel → (n_steps,)), ``maxima`` (channel → (n_samples,)),
        ``slices`` (channel → (n_samples, n_slices)) at ``slice_steps`` (the Figs. 4–6 slice
        instants on the pdf decimation grid), ``seconds``, ``check``.
    """
    from orchestrator.io.export import slice_positions
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.engines.monolithic import MonolithicEngine
    from orchestrator.analysis.pem import pem_moments
    from pdem.points import mc_points

    t0 = time.perf_counter()
    model = irregularity_model(rf)
    basis: dict = {}
    mean, _, _ = pem_moments(rf, CHANNELS, progress=None, basis=basis)
    points, _ = mc_points(n_samples, model.n_dim, rng=seed)
    engine = MonolithicEngine(rf.with_overrides({"output.channels": list(CHANNELS)}),
                              batch_size=n_check)
    front = engine.grid.front_positions
    pdf_steps = np.arange(0, front.size, 10)
    targets = slice_positions(front, 4, bridge_length=rf.bridge.length)
    slice_steps = [int(pdf_steps[np.argmin(np.abs(front[pdf_steps] - x))]) for x in targets]
    out: dict = {"mean": {}, "std": {}, "maxima": {}, "slices": {}, "slice_steps": slice_steps,
                 "check": {}}
    direct = engine.run_batch([model.sample(p) for p in points[:n_check]],
                              channels=list(CHANNELS))
    for c in CHANNELS:
        s1 = np.zeros(front.size)
        s2 = np.zeros(front.size)
        maxima = np.empty(n_samples)
        slices = np.empty((n_samples, len(slice_steps)))
        for start in range(0, n_samples, 500):
            coeffs = [model.coefficients(p) for p in points[start:start + 500]]
            x = np.stack([k[0] for k in coeffs])
            y = np.stack([k[1] for k in coeffs])
            samples = model.superpose(mean[c], basis[c], x, y)
            if start == 0:
                out["check"][c] = float(np.max(np.abs(samples[:n_check] - direct[c]))
                                        / np.max(np.abs(direct[c])))
            s1 += samples.sum(axis=0)
            s2 += (samples ** 2).sum(axis=0)
            maxima[start:start + samples.shape[0]] = np.abs(samples).max(axis=1)
            slices[start:start + samples.shape[0]] = samples[:, slice_steps]
        m = s1 / n_samples
        out["mean"][c] = m
        out["std"][c] = np.sqrt(np.maximum(s2 / n_samples - m * m, 0.0))
        out["maxima"][c] = maxima
        out["slices"][c] = slices
    out["seconds"] = time.perf_counter() - t0
    return out


def _deviation(mean, std, pem: Path) -> dict:
    with h5py.File(pem, "r") as f:
        out = {}
        for c in CHANNELS:
            em, es = f[f"channels/{c}/mean"][()], f[f"channels/{c}/std"][()]
            out[c] = {"mean": float(np.max(np.abs(mean[c] - em)) / np.max(np.abs(em))),
                      "std": float(np.max(np.abs(std[c] - es)) / np.max(es))}
    return out


def point_convergence(shf, rf, res: Path, pem: Path, m: int, common, settings,
                      compute_missing: bool, sizes=(51, 101, 201, 301)) -> dict:
    """Deviation from PEM against the number of points: SHF with MC, GP and Sobol points (engine
    runs, reused from ``res``), and the random-function points with ``N = (n − 1)/2``
    wavenumbers (the M = n points superposed on that N's PEM responses; n = m: the engine run
    of the target study)."""
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.analysis.pem import pem_moments
    from orchestrator.analysis.compare import compare_results
    from orchestrator.analysis.stochastic import run_mcs, run_pdem

    conv: dict = {"mc": {}, "shf-gp": {}, "shf-sobol": {}, "random-function": {}}
    for n in sizes:
        for name in ("mc", "shf-gp", "shf-sobol"):
            path = res / (f"{name}_{n}.h5" if n == m else f"conv_{name}_{n}.h5")
            if not _complete(path):
                if not compute_missing:
                    continue
                if name == "mc":
                    run_mcs(shf, out=path, n_samples=n, seed=1, settings=settings, **common)
                else:
                    run_pdem(shf, out=path, n_points=n, settings=settings, seed=1,
                             point_set_name=name[4:], **common)
            cmp = compare_results(path, pem)["channels"]
            conv[name][n] = {c: {"mean": cmp[c]["mean_deviation"],
                                 "std": cmp[c]["std_deviation"]} for c in CHANNELS}
        n_rf = (n - 1) // 2
        if n == m:
            cmp = compare_results(res / f"random-function_{m}.h5", pem)["channels"]
            conv["random-function"][n] = {c: {"mean": cmp[c]["mean_deviation"],
                                              "std": cmp[c]["std_deviation"]} for c in CHANNELS}
            continue
        st = rf.with_overrides({"track.wavenumbers": n_rf})
        model = irregularity_model(st)
        basis: dict = {}
        mean, _, _ = pem_moments(st, CHANNELS, basis=basis)
        pts, prob = model.theta_points()
        coeffs = [model.coefficients(p) for p in pts]
        x, y = np.stack([k[0] for k in coeffs]), np.stack([k[1] for k in coeffs])
        mo, so = {}, {}
        for c in CHANNELS:
            samples = model.superpose(mean[c], basis[c], x, y)
            mo[c] = prob @ samples
            so[c] = np.sqrt(prob @ (samples - mo[c]) ** 2)
        conv["random-function"][n] = _deviation(mo, so, pem)
    return conv


def permutation_spread(rf, n_seeds: int = 20, n_mcs: int = 5000, seed: int = 0) -> dict:
    """Errors of the 301-point maxima quantiles over permutation seeds, and of MC-301 draws.

    The Θ points of ``RandomFunctionModel(..., permutation_seed=PERMUTATION_SEED + s)``,
    s = 0..n_seeds−1, and ``n_seeds`` random subsets of 301 of the Gaussian MCS samples, all
    superposed on one PEM basis (the model is linear), against the full MCS's quantiles
    (``np.quantile``, linear interpolation, for both sides).

    Returns
    -------
    dict
        ``seeds`` and ``mc301``: run → channel → relative quantile errors (3,).
    """
    from orchestrator.coupling.interface import irregularity_model
    from orchestrator.analysis.pem import pem_moments
    from pdem.points import mc_points
    from track.random_function import PERMUTATION_SEED, RandomFunctionModel

    model = irregularity_model(rf)
    basis: dict = {}
    mean, _, _ = pem_moments(rf, CHANNELS, basis=basis)
    pts, _ = mc_points(n_mcs, model.n_dim, rng=seed)
    cf = [model.coefficients(p) for p in pts]
    x, y = np.stack([k[0] for k in cf]), np.stack([k[1] for k in cf])

    def quantiles(mdl, c, xs, ys):
        return np.quantile(_superposed_maxima(mdl, mean[c], basis[c], xs, ys), QUANTILES)

    ref = {c: quantiles(model, c, x, y) for c in CHANNELS}
    out: dict = {"seeds": {}, "mc301": {}}
    for s in range(n_seeds):
        m2 = RandomFunctionModel(model.base, model.n_wavenumbers, model.spacing,
                                 permutation_seed=PERMUTATION_SEED + s)
        xs, ys = m2.theta_coefficients(m2.exact_points)
        out["seeds"][s] = {c: (quantiles(m2, c, xs, ys) / ref[c] - 1).tolist() for c in CHANNELS}
    rng = np.random.default_rng(5)
    for r in range(n_seeds):
        idx = rng.choice(n_mcs, model.exact_points, replace=False)
        out["mc301"][r] = {c: (quantiles(model, c, x[idx], y[idx]) / ref[c] - 1).tolist()
                           for c in CHANNELS}
    return out


def dense_theta(rf, n_seeds: int = 6, counts=(301, 1201, 4801, 19201), n_mcs: int = 20000,
                seed: int = 0) -> dict:
    """Quantiles of the maximum of the Θ points' own samples as the Θ grid is refined.

    The responses are trigonometric polynomials of degree N_total in Θ, so on a grid of any M the
    samples follow exactly by superposing the PEM responses (the model is linear): this is the
    distribution of the maximum the one-variable representation itself has, without any
    sampling error of its points once M is large. Against a Gaussian MCS of ``n_mcs`` samples by
    the same superposition. Returns seed → M → channel → relative quantile errors (3,).
    """
    from orchestrator.analysis.pem import pem_moments
    from orchestrator.coupling.interface import irregularity_model
    from pdem.points import mc_points
    from track.random_function import PERMUTATION_SEED, RandomFunctionModel

    model = irregularity_model(rf)
    basis: dict = {}
    mean, _, _ = pem_moments(rf, TARGET, basis=basis)

    pts, _ = mc_points(n_mcs, model.n_dim, rng=seed)
    cf = [model.coefficients(p) for p in pts]
    x, y = np.stack([k[0] for k in cf]), np.stack([k[1] for k in cf])
    ref = {c: np.quantile(_superposed_maxima(model, mean[c], basis[c], x, y), QUANTILES)
           for c in TARGET}
    out: dict = {"n_mcs": n_mcs, "runs": {}}
    for s in range(n_seeds):
        m2 = RandomFunctionModel(model.base, model.n_wavenumbers, model.spacing,
                                 permutation_seed=PERMUTATION_SEED + s)
        out["runs"][s] = {}
        for m in counts:
            xs, ys = m2.theta_coefficients(m)
            q = {c: np.quantile(_superposed_maxima(m2, mean[c], basis[c], xs, ys), QUANTILES)
                 for c in TARGET}
            out["runs"][s][m] = {c: (q[c] / ref[c] - 1).tolist() for c in TARGET}
        logger.info("dense Θ, seed %d: %s", s, out["runs"][s][counts[-1]])
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", default="results/pem")
    parser.add_argument("--figures", default="docs/figures/pem")
    parser.add_argument("--json", default="docs/figures/pem_numbers.json")
    parser.add_argument("--workers", type=int, default=max(1, len(os.sched_getaffinity(0))))
    parser.add_argument("--mcs-samples", type=int, default=5000)
    parser.add_argument("--skip-convergence", action="store_true",
                        help="skip step 5 (the point-count convergence figure)")
    parser.add_argument("--seed-spread", action="store_true",
                        help="also the maxima quantiles over 20 permutation seeds and MC-301")
    parser.add_argument("--compute-missing", action="store_true",
                        help="step 5: run the SHF studies not yet in --results (else skip them)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")

    from orchestrator.analysis.compare import compare_results
    from orchestrator.analysis.stochastic import StochasticSettings, run_mcs, run_pdem
    from orchestrator.config.study import load_study

    res, figs = Path(args.results), Path(args.figures)
    res.mkdir(parents=True, exist_ok=True)
    figs.mkdir(parents=True, exist_ok=True)
    out: dict = {"command": " ".join(["python", "benchmarks/pem_study.py",
                                      *(argv if argv is not None else sys.argv[1:])])}
    shf = load_study(overrides={"track.representation": "shf"})
    rf = load_study(overrides={"track.representation": "random-function"})
    n_wave = rf.track.wavenumbers
    common = dict(engine="monolithic", workers=args.workers, progress=False)
    moments_only = StochasticSettings(channels=CHANNELS, densities=())
    full = StochasticSettings(channels=CHANNELS)

    t = time.perf_counter()
    m = 2 * n_wave + 1
    runs = {
        "random-function": lambda p: run_pdem(rf, out=p, settings=full, **common),
        "shf-gp": lambda p: run_pdem(shf, out=p, n_points=m, point_set_name="gp",
                                     settings=moments_only, **common),
        "mc": lambda p: run_mcs(shf, out=p, n_samples=m, seed=1, settings=moments_only,
                                **common),
    }
    for name, fn in runs.items():
        if not _complete(res / f"{name}_{m}.h5"):
            fn(res / f"{name}_{m}.h5")
    logger.info("target studies done in %.0f s", time.perf_counter() - t)
    mcs = gaussian_mcs(rf, res, args.mcs_samples)
    logger.info("MCS done in %.0f s", time.perf_counter() - t)
    out["pem_convergence"] = pem_convergence(shf, res)
    pem = res / REFERENCE
    logger.info("PEM convergence done in %.0f s", time.perf_counter() - t)

    target: dict = {}
    for name in runs:
        path = res / f"{name}_{m}.h5"
        with h5py.File(path, "r") as f:
            wall = float(f.attrs["wall_time"])
        target[name] = {"points": m, "wall_time": wall,
                        "vs_pem": compare_results(path, pem)["channels"]}
    out["target_vs_pem"] = target
    same_n = res / f"pem_{rf.track.wavenumber_spacing}{n_wave}.h5"
    if same_n.exists():
        out["pem_same_n"] = compare_results(res / f"random-function_{m}.h5", same_n)["channels"]
    with h5py.File(pem, "r") as f:
        out["mcs_gauss_vs_pem"] = {
            c: {"mean_deviation": float(np.max(np.abs(mcs["mean"][c] - f[f"channels/{c}/mean"][()]))
                                        / np.max(np.abs(f[f"channels/{c}/mean"][()]))),
                "std_deviation": float(np.max(np.abs(mcs["std"][c] - f[f"channels/{c}/std"][()]))
                                       / np.max(f[f"channels/{c}/std"][()]))}
            for c in CHANNELS}
    out["mcs_gauss"] = {"n_samples": args.mcs_samples, "seconds": mcs["seconds"],
                        "superposition_check": mcs["check"]}
    out["maxima_quantiles"] = maxima_quantiles(res / f"random-function_{m}.h5", mcs)
    out["density_l1"] = density_l1(res / f"random-function_{m}.h5", mcs)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")

    if args.seed_spread:
        out["permutation_spread"] = permutation_spread(rf)
        out["dense_theta"] = dense_theta(rf)
    if not args.skip_convergence:
        out["convergence_vs_pem"] = point_convergence(shf, rf, res, pem, m, common,
                                                      moments_only, args.compute_missing)
        _plot_convergence(out["convergence_vs_pem"], figs / "convergence_vs_pem.png")

    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
    print(f"wrote {args.json}")
    return 0


def _plot_convergence(conv: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), sharey=True)
    for ax, ch in zip(axes, TARGET):
        for name, rows in conv.items():
            ns = sorted(rows, key=int)
            if not ns:
                continue
            ax.loglog([int(n) for n in ns], [max(100 * rows[n][ch]["std"], 1e-6) for n in ns],
                      "o-", label=f"{name} (std)")
        ax.set_title(ch)
        ax.set_xlabel("number of representative points")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("max deviation of the std from PEM [% of its peak]")
    axes[2].legend(fontsize=8)
    fig.suptitle("Deviation from the exact (PEM) standard deviation against the number of points")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
