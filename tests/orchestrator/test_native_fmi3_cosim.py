"""The co-simulation at ``[engine] fmi = 3`` with the native (C) vehicle and bridge FMUs.

The reference is the same co-simulation at ``fmi = 2`` with the FMI 2.0 native FMUs, themselves
checked against the pythonfmu FMUs to 1e-9 of peak over the default crossing
(``test_native_cosim.py``): the FMI 3.0 builds share the model and its FMI 2.0 plumbing, and the
master drives them through its FMI 3.0 slave (``Slave3``), so the two runs must agree to 1e-9 of
each channel's peak on the whole default crossing.
"""

import contextlib
import io

import h5py
import numpy as np
import pytest

from fmus.native import compiler_available
from fmus.native_bridge import bridge_build_tools_missing
from orchestrator.cli.main import main
from orchestrator.config.study import load_study
from orchestrator.coupling.interface import irregularity_sample
from orchestrator.engines.cosim import CosimEngine
from orchestrator.errors import StudyError
from orchestrator.fmi.vehicle_fmus import bridge_choice, vehicle_plan

from .conftest import SHORT

_MISSING = compiler_available() or bridge_build_tools_missing()
pytestmark = pytest.mark.skipif(bool(_MISSING), reason=f"no native build tools: {_MISSING}")

ALL_CHANNELS = ["bridge.*", "car*.*"]
NAMES = ["Vehicle.fmu", "VehicleNative.fmu", "Bridge.fmu", "BridgeNative.fmu"]


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    """``{2: dir, 3: dir}`` built by ``trainbridge build --native [--fmi 3]``."""
    out = {}
    for fmi in (2, 3):
        out[fmi] = tmp_path_factory.mktemp(f"fmus_native{fmi}")
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            assert main(["build", "--native", "--fmi", str(fmi), "--out", str(out[fmi])]) == 0
        for name in NAMES:
            assert f"wrote {out[fmi] / name}" in printed.getvalue()
    return out


def _run(overrides, fmu_dir, coupling=None):
    study = load_study(overrides=overrides)
    engine = CosimEngine(study, fmu_dir=fmu_dir, coupling=coupling)
    try:
        return engine.run(irregularity_sample(study))
    finally:
        engine.close()


def _worst(result, reference):
    assert set(result.channels) == set(reference.channels)
    return max(np.abs(result.channels[c] - reference.channels[c]).max()
               / max(reference.peak(c), 1e-300) for c in reference.channels)


def test_native_fmus_are_chosen_at_fmi_3(dirs):
    """auto picks the FMI 3.0 native FMUs beside the pythonfmu3 ones; native is accepted."""
    study = load_study(overrides={"engine.fmi": 3, "engine.vehicle_fmu": "native",
                                  "engine.bridge_fmu": "native"})
    plan = vehicle_plan(study, dirs[3] / "Vehicle.fmu")
    assert set(plan.kinds) == {"native"}
    assert all(p == dirs[3] / "VehicleNative.fmu" for p in plan.paths)
    assert bridge_choice(study, dirs[3] / "Bridge.fmu") == (dirs[3] / "BridgeNative.fmu",
                                                            "native")


def test_native_at_fmi_3_without_a_native_build_names_the_setting(tmp_path):
    study = load_study(overrides={"engine.fmi": 3, "engine.vehicle_fmu": "native"})
    with pytest.raises(StudyError) as info:
        vehicle_plan(study, tmp_path / "Vehicle.fmu")
    assert info.value.setting == "engine.vehicle_fmu"


def test_default_crossing_fmi3_native_equals_fmi2_native(dirs):
    """The default study (8 cars, 3 spans, vertical irregularity, seed 1, 32 modes), every
    channel: FMI 3.0 native vehicle and bridge against FMI 2.0 native, 1e-9 of peak."""
    two = _run({"output.channels": ALL_CHANNELS}, dirs[2])
    three = _run({"engine.fmi": 3, "output.channels": ALL_CHANNELS}, dirs[3])
    assert (two.meta["fmi"], three.meta["fmi"]) == (2, 3)
    for r in (two, three):
        assert (r.meta["vehicle_fmu"], r.meta["bridge_fmu"]) == ("native", "native")
    assert len(three.channels) > 300
    assert max(two.peak(c) for c in two.channels if c.endswith(".Fz")) > 1e5
    assert _worst(three, two) < 1e-9


def test_iterative_coupling_rolls_the_fmi3_native_fmus_back(dirs):
    """The iterative coupling restores every FMU's state each step (fmi3GetFMUState /
    fmi3SetFMUState on the native FMUs): one car, 1e-9 of peak against FMI 2.0."""
    overrides = {**SHORT, "output.channels": ALL_CHANNELS}
    two = _run(overrides, dirs[2], "iterative")
    three = _run({**overrides, "engine.fmi": 3}, dirs[3], "iterative")
    assert three.meta["bridge_fmu"] == "native" and three.meta["vehicle_fmu"] == "native"
    assert _worst(three, two) < 1e-9


def test_result_file_records_fmi_3_native(dirs, tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n'
                   '[track]\nirregularity = "none"\n[engine]\nfmi = 3\nvehicle_fmu = "native"\n'
                   'bridge_fmu = "native"\n')
    out = tmp_path / "r.h5"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", "--config", str(cfg), "--fmu-dir", str(dirs[3]),
                     "--out", str(out)]) == 0
    with h5py.File(out, "r") as f:
        assert int(f.attrs["fmi"]) == 3
        assert (f.attrs["vehicle_fmu"], f.attrs["bridge_fmu"]) == ("native", "native")
