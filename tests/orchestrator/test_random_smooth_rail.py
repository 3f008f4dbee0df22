"""One random parameter on a smooth rail: PDEM's density of the maximum deflection against the
parameter's density carried through the response function.

On a smooth rail the response is a deterministic function of the one random parameter: the
maximum mid-span deflection is ``W = g(EI_y)``, decreasing in the stiffness. Its density is the
parameter's density carried through ``g``: ``F_W(g(θ)) = 1 − F_θ(θ)``. The reference computes
``g`` by hand on 400 deterministic runs of the monolithic engine at the quantiles
``θ_i = F⁻¹((i + ½)/400)`` of ``scipy.stats.truncnorm`` (each a study changed by
``with_overrides``, a fresh engine each), so that ``F_W(W_i) = 1 − (i + ½)/400``, and
differentiates that CDF on PDEM's grid; the mean and std of ``W`` are the midpoint-rule
integrals ``(1/400) Σ W_i`` and ``(1/400) Σ (W_i − m)²``.

PDEM runs the same study with ``[random.parameters]`` on 100 midpoint-rule parameter points
and solves the GPDEE of the equivalent extreme-value process on 801 nodes. Tolerances: the
target L1 ≤ 0.05 and mean and std to 0.5 %. The study is short to keep this CI-sized: one
trailer over one 32 m span at 250 km/h, 2 ms steps, no free-vibration tail (the maximum
deflection comes under the moving car).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from orchestrator.analysis.stochastic import StochasticSettings, run_pdem
from orchestrator.config.study import load_study
from orchestrator.engines.monolithic import MonolithicEngine

SHORT = """
[train]
cars = ["trailer"]
speed_kmh = 250.0
[bridge]
n_spans = 1
n_elements = 10
[track]
irregularity = "none"
[run]
dt = 0.002
run_in = 0.0
tail = 0.0
"""
K_TRUNCATE = 3.0
COV = 0.05
CHANNEL = "bridge.span1.mid.z"


def test_density_of_the_maximum_deflection(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text(SHORT + '[random.parameters]\n"bridge.EI_y" = { distribution = "normal", '
                    f'cov = {COV}, truncate = {K_TRUNCATE} }}\n')
    study = load_study(path)
    settings = StochasticSettings(channels=(CHANNEL,), densities=(), n_grid=801)
    run_pdem(study, out=tmp_path / "pdem.h5", n_points=100, engine="monolithic",
             settings=settings, progress=False)

    # the reference: 400 deterministic runs at the parameter's quantiles
    plain = load_study(None, {"train.cars": ["trailer"], "train.speed_kmh": 250.0,
                              "bridge.n_spans": 1, "bridge.n_elements": 10,
                              "track.irregularity": "none", "run.dt": 0.002,
                              "run.run_in": 0.0, "run.tail": 0.0,
                              "output.channels": [CHANNEL]})
    ei = plain.bridge.EI_y
    n = 400
    u = (np.arange(n) + 0.5) / n
    theta = stats.truncnorm(-K_TRUNCATE, K_TRUNCATE, loc=ei, scale=COV * ei).ppf(u)
    w = np.array([np.abs(MonolithicEngine(plain.with_overrides({"bridge.EI_y": float(v)}))
                         .run(None).channels[CHANNEL]).max() for v in theta])
    assert np.all(np.diff(w) < 0)  # g is monotone: the carried density is the formula above

    import h5py

    with h5py.File(tmp_path / "pdem.h5") as f:
        e = f[f"channels/{CHANNEL}/extreme"]
        grid, pdf = e["grid"][()], e["pdf"][()]
        mean, std = float(e.attrs["mean"]), float(e.attrs["std"])
        values = f["parameters/values"][:, 0]
    assert np.allclose(np.sort(values), stats.truncnorm(-K_TRUNCATE, K_TRUNCATE, loc=ei,
                                                        scale=COV * ei).ppf((np.arange(100) + 0.5) / 100),
                       rtol=1e-12)  # the midpoint rule's 100 points
    cdf = np.interp(grid, w[::-1], 1.0 - u[::-1], left=0.0, right=1.0)
    reference = np.gradient(cdf, grid)
    l1 = float(np.trapezoid(np.abs(pdf - reference), grid))
    print(f"L1 {l1:.4f}, mean {mean / w.mean() - 1:+.2e}, std {std / w.std() - 1:+.2e}")
    assert l1 <= 0.05, l1
    assert abs(mean / w.mean() - 1) <= 0.005, (mean, w.mean())
    assert abs(std / w.std() - 1) <= 0.005, (std, w.std())
