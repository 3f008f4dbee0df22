"""Shared fixtures of the orchestrator tests: short studies (the FMUs are ``tests/conftest.py``'s)."""

import pytest

#: One car, no run-in, a short tail: a train passage of about 2 s (2000 steps of 1 ms).
SHORT = {"train.cars": ["trailer"], "run.run_in": 0.0, "run.tail": 0.1,
         "track.irregularity": "none",
         "output.channels": ["bridge.span*.mid.*", "car1.body.*", "car1.wheelset*.*"]}


#: The default study (the paper's 8-car ICE-3 at 240 km/h over three spans), smooth rail: the
#: case the cross-engine figures of docs/validation.md are measured on (about 6000 steps).
DEFAULT_SMOOTH = {"track.irregularity": "none",
                  "output.channels": ["bridge.span*.mid.*", "car*.body.*", "car1.wheelset*.*"]}


@pytest.fixture(scope="session")
def default_smooth_runs(fmu_dir):
    """The 8-car default case on a smooth rail, once per session: the three coupling algorithms
    of the co-simulation and the monolithic solve (about 30 s on an idle machine, mostly the
    iterative coupling)."""
    from orchestrator.engines.cosim import CosimEngine
    from orchestrator.engines.monolithic import MonolithicEngine
    from orchestrator.config.study import load_study

    study = load_study(overrides=DEFAULT_SMOOTH)
    out = {}
    for name in ("gauss-seidel", "iterative", "jacobi"):
        engine = CosimEngine(study, fmu_dir=fmu_dir, coupling=name)
        try:
            out[name] = engine.run(None)
        finally:
            engine.close()
    out["monolithic"] = MonolithicEngine(study).run(None)
    return out


#: A one-trailer, one-span study of a fraction of a second: the stochastic CLI tests' case, on
#: the paper's SHF representation (the tests of the random-function one derive ``RF`` from it).
TINY = """
[train]
cars = ["trailer"]
speed_kmh = 250.0
[bridge]
n_spans = 1
n_elements = 10
[track]
wavelength_min = 5.0
n_components = 10
representation = "shf"
[run]
dt = 0.002
run_in = 0.0
tail = 0.2
"""


@pytest.fixture(scope="module")
def study_file(tmp_path_factory):
    """``TINY`` written to a study file, once per test module."""
    path = tmp_path_factory.mktemp("study") / "tiny.toml"
    path.write_text(TINY)
    return path


#: The channels of the shared Gaussian-reference files: the responses of ``test_closure.py``
#: and the car-1 indices of ``test_index_tails.py``.
GAUSSIAN_REFERENCE_CHANNELS = (
    "bridge.span1.mid.az", "bridge.span1.mid.z", "car1.body.az", "car1.wheelset1.Q_over_P",
    "car1.wheelset1.unloading", "car1.wheelset3.unloading", "car1.wheelset2.lateral_force",
    "car1.body.sperling_z", "car1.body.sperling_y", "car1.body.comfort")


@pytest.fixture(scope="session")
def gaussian_reference_files(tmp_path_factory):
    """The random-function study ``RF`` (``test_pem.py``) as a PDEM with the closure, a PDEM
    with the points' own maxima and a Gaussian Monte Carlo of 3000 samples (the reference both
    the closure tests and the indices' path tests check against), once per session."""
    from orchestrator.cli.main import main

    from .test_pem import RF

    d = tmp_path_factory.mktemp("gaussian_reference")
    (d / "rf.toml").write_text(RF)
    common = ["--config", str(d / "rf.toml"), "--engine", "monolithic", "--workers", "1",
              "--channels", ",".join(GAUSSIAN_REFERENCE_CHANNELS)]
    assert main(["-q", "pdem", *common, "--out", str(d / "pdem.h5")]) == 0
    assert main(["-q", "pdem", *common, "--extreme", "samples", "--out",
                 str(d / "pdem_samples.h5")]) == 0
    assert main(["-q", "mcs", *common, "--samples", "3000", "--seed", "5", "--batch-size", "500",
                 "--out", str(d / "mcs.h5")]) == 0
    return d
