"""``trainbridge export-ssp --fmi 3``: the smooth-rail system as an SSP archive of FMI 3.0 FMUs.

The reference is the project's ``--coupling jacobi`` run at ``fmi = 3`` of the same study and
FMUs (zero-order hold, the ordering of a fixed-step SSP host). The archive is checked in FMPy (its
SSD reader with schema validation, its FMU validation of every component, and a Jacobi loop over
the archive's FMUs through FMPy's ``FMU3Slave`` that sets no start value, so the parameters reach
the FMUs only through the copies' ``start_values.json``) and in ecos (its library, FMI 3.0 through
fmi4c). Both must match the jacobi run to 1e-9 of peak (measured: ecos 2e-12).
"""

import contextlib
import io
import zipfile

import numpy as np
import pytest

from fmus.native import compiler_available
from fmus.native_bridge import bridge_build_tools_missing
from orchestrator.cli.main import main
from orchestrator.config.study import load_study

from .conftest import SHORT
from .ssp_host import ecos_series, fmpy_jacobi, jacobi_reference

_MISSING = compiler_available() or bridge_build_tools_missing()
pytestmark = pytest.mark.skipif(bool(_MISSING), reason=f"no native build tools: {_MISSING}")

PROBES = {"bridge.span1.mid.z": ("bridge", "span[1].mid.z"),
          "car1.body.az": ("car1", "body.az"),
          "bridge.span1.mid.az": ("bridge", "span[1].mid.az")}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """``(ssp, jacobi result, n_steps, h)``: the one-car short study exported with ``--fmi 3``
    from FMUs built by ``trainbridge build --native --fmi 3`` (native cars and bridge: the
    study's ``auto`` choice for both)."""
    tmp = tmp_path_factory.mktemp("ssp3")
    fmus = tmp / "fmus"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["build", "--native", "--fmi", "3", "--out", str(fmus)]) == 0
    cfg = tmp / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n')
    ssp = tmp / "train_bridge.ssp"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["export-ssp", "--config", str(cfg), "--fmu-dir", str(fmus), "--fmi", "3",
                     "--out", str(ssp)]) == 0
    # the archive packs the FMUs the study runs: the reference runs the same
    study = load_study(overrides={**SHORT, "engine.fmi": 3})
    ref, n_steps, h = jacobi_reference(study, fmus)
    assert (ref.meta["fmi"], ref.meta["vehicle_fmu"], ref.meta["bridge_fmu"]) == (3, "native",
                                                                                "native")
    return ssp, ref, n_steps, h


def _error(values, ref, channel):
    mine = ref.channels[channel]
    assert len(values) == len(mine)
    return np.abs(np.asarray(values) - mine).max() / np.abs(mine).max()


def test_fmpy_reads_the_archive_and_validates_every_fmu(exported, tmp_path):
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd
    from fmpy.validation import validate_fmu

    ssd = read_ssd(str(exported[0]), validate=True)  # against the SSP 1.0 schema
    names = {c.name: c.source for c in ssd.system.elements}
    assert names == {"car1": "resources/car1.fmu", "bridge": "resources/bridge.fmu"}
    assert len(ssd.system.connections) == 4 * 15
    with zipfile.ZipFile(exported[0]) as z:
        z.extractall(tmp_path)
    for name, source in names.items():
        md = read_model_description(str(tmp_path / source))
        assert md.fmiVersion == "3.0", name
        assert validate_fmu(str(tmp_path / source)) == [], name
    car = read_model_description(str(tmp_path / "resources" / "car1.fmu"))
    assert car.coSimulation.modelIdentifier == "VehicleNative"
    bridge = read_model_description(str(tmp_path / "resources" / "bridge.fmu"))
    assert bridge.coSimulation.modelIdentifier == "BridgeNative"


def test_fmpy_jacobi_over_the_archive_equals_the_jacobi_run(exported, tmp_path):
    """FMPy's FMU3Slave on the archive's two FMUs, no start value set by the host, values moved
    along the SSD's connections after each step (zero-order hold; ``ssp_host.fmpy_jacobi``)."""
    ssp, ref, n_steps, h = exported
    series = fmpy_jacobi(ssp, tmp_path, n_steps, h, PROBES)
    for channel in PROBES:
        err = _error(series[channel], ref, channel)
        assert err < 1e-9, f"{channel}: FMPy over the archive vs jacobi differ by {err:.3g}"


def test_ecos_runs_the_fmi3_export_like_jacobi(exported):
    """ecos (C API, full precision, no parameter set named) runs the FMI 3.0 system."""
    ssp, ref, n_steps, h = exported
    for channel, values in ecos_series(ssp, n_steps, h, PROBES).items():
        err = _error(values, ref, channel)
        assert err < 1e-9, f"{channel}: ecos vs jacobi differ by {err:.3g} of peak"


def test_fmi3_archive_types_and_start_values(exported):
    """SSP 1.0 types (Real, Integer) for FMI 3.0's Float64 and Int32; the copies' model
    descriptions start the parameters at the study's values."""
    with zipfile.ZipFile(exported[0]) as z:
        ssd = z.read("SystemStructure.ssd").decode()
        with zipfile.ZipFile(z.open("resources/bridge.fmu")) as bridge:
            md = bridge.read("modelDescription.xml").decode()
            assert "resources/start_values.json" in bridge.namelist()
    assert '<ssv:Parameter name="n_spans"><ssv:Integer value="3"/></ssv:Parameter>' in ssd
    assert "Float64" not in ssd and "Int32" not in ssd
    assert '<Int32 name="n_spans" valueReference="0"' in md and 'start="3"' in md
