"""Acceptance: the co-simulation agrees with the monolithic reference on the 8-car default case.

Same study, same engine seam (``Engine(study).run(irregularity) -> RunResult``): the paper's
8-car ICE-3 train at 240 km/h over three 32 m spans, 1 ms steps, Gauss–Seidel coupling with the
deck motion predicted to the step end (the default). The two engines share the kernels and
differ only in the coupling, so what is left is the coupling's splitting error.

Measured (largest difference in % of the monolithic peak over the passage):

| case | span-1 mid z | span-1 mid az | car 1 body az | car 8 body az |
|---|---|---|---|---|
| smooth rail | 0.0007 | 0.127 | 0.090 | 0.113 |
| vertical profile, seed 5 | 0.0009 | 0.104 | 0.018 | 0.020 |
| all three fields, seed 5 | 0.0007 | 0.120 | 0.019 | 0.017 |

and with all three fields (vertical profile, alignment, cross-level) on the lateral side: span-1
mid-span y 0.046, ay 0.085, roll 0.007; car 1 body ay 0.004, aroll 0.002, ayaw 0.004; wheelset
1 Fy 0.022, Mx 0.017. Tolerance 0.3 % of peak (margin 2.4 on the largest, 0.127 %) and 0.003 %
for the vertical deflection (margin 3.3).
"""

import numpy as np

from orchestrator.engines.registry import make_engine
from orchestrator.coupling.interface import irregularity_sample
from orchestrator.engines.monolithic import MonolithicEngine
from orchestrator.config.study import load_study

from .conftest import DEFAULT_SMOOTH

TOLERANCE = {  # % of the monolithic peak
    "bridge.span1.mid.z": 0.003,
    "bridge.span1.mid.az": 0.3,
    "bridge.span3.mid.az": 0.3,
    "car1.body.az": 0.3,
    "car8.body.az": 0.3,
}


def _check(cosim, mono):
    np.testing.assert_array_equal(cosim.time, mono.time)
    for name, tol in TOLERANCE.items():
        ref = mono.channels[name]
        err = 100 * np.abs(cosim.channels[name] - ref).max() / np.abs(ref).max()
        assert err < tol, f"{name}: {err:.3g} % of peak (tolerance {tol} %)"


def test_cosim_matches_monolithic_smooth_rail(default_smooth_runs):
    _check(default_smooth_runs["gauss-seidel"], default_smooth_runs["monolithic"])


LATERAL = ("bridge.span1.mid.y", "bridge.span1.mid.ay", "bridge.span1.mid.roll", "car1.body.ay",
           "car1.body.aroll", "car1.body.ayaw", "car1.wheelset1.Fy", "car1.wheelset1.Mx")


def test_cosim_matches_monolithic_all_irregularity_fields(fmu_dir):
    """Vertical profile, alignment and cross-level together: the lateral and roll coupling too."""
    study = load_study(overrides={**DEFAULT_SMOOTH, "track.irregularity": "all"})
    irr = irregularity_sample(study, seed=5)
    cosim = make_engine(study, "cosim", fmu_dir=fmu_dir)
    try:
        a = cosim.run(irr)
    finally:
        cosim.close()
    b = MonolithicEngine(study).run(irr)
    # the fields really excite the car beyond the smooth-rail response (which has no sway)
    assert np.abs(b.channels["car1.body.az"]).max() > 0.05
    assert np.abs(b.channels["car1.body.ay"]).max() > 0.05
    _check(a, b)
    for name in LATERAL:
        ref = b.channels[name]
        err = 100 * np.abs(a.channels[name] - ref).max() / np.abs(ref).max()
        assert err < 0.3, f"{name}: {err:.3g} % of peak (tolerance 0.3 %)"


def test_iterative_coupling_converges_to_the_monolithic_solve(default_smooth_runs):
    # The iterative scheme solves the coupled step to its tolerance (1e-8 on the interface
    # loads): measured 4e-8 % of peak or less (car 1 body az; the deck 1.3e-8 %, the deflection
    # 1.2e-10 %). Tolerance 1e-6 % of peak (margin 25).
    mono = default_smooth_runs["monolithic"]
    for name in TOLERANCE:
        ref = mono.channels[name]
        err = 100 * np.abs(default_smooth_runs["iterative"].channels[name] - ref).max() / np.abs(ref).max()
        assert err < 1e-6, f"{name}: {err:.3g} % of peak"
