"""The co-simulation with native (C) vehicles, mixed trains and user vehicle FMUs.

The reference is the same co-simulation with the pythonfmu vehicles (NumPy kernel): the two
vehicle implementations share no code, so agreement to 1e-9 of peak on the whole default
crossing checks the C model, its FMI layer and the master's handling of either FMU.
"""

import contextlib
import io
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from fmus.native import compiler_available
from fmus.native_bridge import bridge_build_tools_missing
from orchestrator.cli.main import main
from orchestrator.engines.cosim import CosimEngine
from orchestrator.coupling.interface import irregularity_sample
from orchestrator.config.study import load_study
from orchestrator.errors import StudyError
from orchestrator.fmi.vehicle_fmus import REQUIRED_OUTPUTS, interface_problems

from .conftest import SHORT

_MISSING = compiler_available()
pytestmark = pytest.mark.skipif(bool(_MISSING), reason=f"no native build tools: {_MISSING}")

ALL_CHANNELS = ["bridge.*", "car*.*"]


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory):
    """The three FMUs, built by ``trainbridge build --native`` (the README's command)."""
    out = tmp_path_factory.mktemp("fmus_native")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["build", "--native", "--out", str(out)]) == 0
    names = ["Vehicle.fmu", "VehicleNative.fmu", "Bridge.fmu"]
    if not bridge_build_tools_missing():
        names.append("BridgeNative.fmu")
    for name in names:
        assert (out / name).is_file() and f"wrote {out / name}" in printed.getvalue()
    return out


def _run(overrides, fmu_dir):
    study = load_study(overrides=overrides)
    engine = CosimEngine(study, fmu_dir=fmu_dir)
    try:
        return engine.run(irregularity_sample(study))
    finally:
        engine.close()


_BLAS_RUN = """
import json, sys
import numpy as np
from orchestrator.config.study import load_study
from orchestrator.coupling.interface import irregularity_sample
from orchestrator.engines.cosim import CosimEngine
study = load_study(overrides=json.loads(sys.argv[1]))
engine = CosimEngine(study, fmu_dir=sys.argv[2])
try:
    np.savez(sys.argv[3], **engine.run(irregularity_sample(study)).channels)
finally:
    engine.close()
"""


def _run_on_generic_blas(overrides, fmu_dir, tmp_path):
    """:func:`_run` in a fresh process whose OpenBLAS runs its generic x86-64 kernels
    (``OPENBLAS_CORETYPE=Prescott``; OpenBLAS chooses its kernels once, at load), or None off
    x86-64: the same run with every BLAS operation of the NumPy models rounded otherwise."""
    import json
    import os
    import platform
    import subprocess
    import sys
    from types import SimpleNamespace

    if platform.machine() not in ("x86_64", "AMD64"):
        return None
    out = tmp_path / "generic_blas.npz"
    subprocess.run([sys.executable, "-c", _BLAS_RUN, json.dumps(overrides), str(fmu_dir),
                    str(out)], env=dict(os.environ, OPENBLAS_CORETYPE="Prescott"), check=True,
                   cwd=Path(__file__).resolve().parents[2])
    with np.load(out) as f:
        return SimpleNamespace(channels={c: f[c] for c in f.files})


def _worst(result, reference):
    return max(np.abs(result.channels[c] - reference.channels[c]).max()
               / max(reference.peak(c), 1e-300) for c in reference.channels)


@pytest.fixture(scope="module")
def python_crossing(native_dir):
    """The default study (8 cars, vertical irregularity, seed 1), pythonfmu vehicles."""
    return _run({"engine.vehicle_fmu": "python", "output.channels": ALL_CHANNELS}, native_dir)


def test_default_crossing_native_equals_python(native_dir, python_crossing):
    native = _run({"output.channels": ALL_CHANNELS}, native_dir)  # auto: native was built
    assert native.meta["vehicle_fmu"] == "native"
    assert python_crossing.meta["vehicle_fmu"] == "python"
    assert len(native.channels) > 300
    assert _worst(native, python_crossing) < 1e-9


_NO_BRIDGE = bridge_build_tools_missing()
needs_native_bridge = pytest.mark.skipif(bool(_NO_BRIDGE), reason=f"no native bridge: {_NO_BRIDGE}")


def _worst_by_channel(result, reference):
    return {c: np.abs(result.channels[c] - reference.channels[c]).max()
            / max(reference.peak(c), 1e-300) for c in reference.channels}


@needs_native_bridge
def test_default_crossing_full_fe_native_bridge_equals_python_bridge(native_dir):
    """Full FE (n_modes = 0, where the eigen-solution enters the damping constants only), native
    cars: the native bridge against the pythonfmu bridge, all channels, 1e-9 of peak."""
    base = {"output.channels": ALL_CHANNELS, "bridge.n_modes": 0}
    python = _run({**base, "engine.bridge_fmu": "python"}, native_dir)
    native = _run(base, native_dir)  # auto: native was built
    assert (python.meta["bridge_fmu"], native.meta["bridge_fmu"]) == ("python", "native")
    assert len(native.channels) > 300
    assert _worst(native, python) < 1e-9


@needs_native_bridge
def test_default_crossing_modal_native_bridge_within_the_models_own_spread(native_dir,
                                                                           python_crossing,
                                                                           tmp_path):
    """The default 32 modes: every channel within 1e-9 of peak, or within twice the largest
    change of the NumPy model itself when its span eigen-solution comes from SciPy's ``sygv`` or
    ``sygvd`` instead of NumPy's ``syevd`` (the monolithic engine, which runs the same kernel
    in-process: the modal basis is ill-conditioned, so the reference carries this uncertainty;
    it is largest, 1e-8 to 3e-8, on the small lateral mid-span channels of a
    vertical-irregularity crossing). Both drivers, as the FMU tier's modal test, and the
    pythonfmu crossing itself under OpenBLAS's generic kernels: which of them moves the model
    most depends on the BLAS kernels (measured on OpenBLAS's ``Zen`` kernels: ``sygv`` 4.3e-9,
    ``sygvd`` 3.0e-8, where the native bridge differs by up to 3.9e-8; on the deck's lateral
    acceleration the drivers 8e-10, the generic kernels 3.9e-9, the native bridge 2.8e-9). More
    than 90 % of the channels are within once their spread or 1e-9 (95 % on ``Zen``)."""
    import scipy.linalg

    import fmus.bridge.kernel as km
    from orchestrator.engines.monolithic import MonolithicEngine

    native = _run({"output.channels": ALL_CHANNELS}, native_dir)
    assert native.meta["bridge_fmu"] == "native"
    assert python_crossing.meta["bridge_fmu"] == "native"  # the vehicle comparison's run
    python = _run({"output.channels": ALL_CHANNELS, "engine.bridge_fmu": "python",
                   "engine.vehicle_fmu": "python"}, native_dir)
    study = load_study(overrides={"engine.name": "monolithic", "output.channels": ALL_CHANNELS})
    runs = []
    for driver in (None, "gv", "gvd"):
        saved = km.eigh_generalized
        if driver is not None:
            km.eigh_generalized = lambda K, M, d=driver: scipy.linalg.eigh(K, M, driver=d)
        try:
            runs.append(MonolithicEngine(study).run(irregularity_sample(study)))
        finally:
            km.eigh_generalized = saved
    spreads = [_worst_by_channel(run, runs[0]) for run in runs[1:]]
    generic = _run_on_generic_blas({"output.channels": ALL_CHANNELS, "engine.bridge_fmu":
                                    "python", "engine.vehicle_fmu": "python"}, native_dir,
                                   tmp_path)
    if generic is not None:
        spreads.append(_worst_by_channel(generic, python))
    spread = {c: max(s[c] for s in spreads) for c in spreads[0]}
    assert 1e-12 < max(spread.values()) < 1e-7
    errors = _worst_by_channel(native, python)
    bad = {c: (e, spread[c]) for c, e in errors.items() if e >= max(1e-9, 2 * spread[c])}
    assert not bad, bad
    within = sum(e < max(1e-9, spread[c]) for c, e in errors.items())
    assert within > 0.9 * len(errors)  # most within once the spread, not twice


@needs_native_bridge
def test_result_file_records_the_bridge_fmu(native_dir, tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n')
    for kind in ("native", "python"):
        out = tmp_path / f"{kind}.h5"
        assert main(["run", "--config", str(cfg), "--irregularity", "none", "--fmu-dir",
                     str(native_dir), "--bridge-fmu", kind, "--out", str(out)]) == 0
        with h5py.File(out) as f:
            assert f.attrs["bridge_fmu"] == kind


def test_native_bridge_requested_where_not_built_is_exit_2(tmp_path, fmu_dir, capsys):
    """fmu_dir of the orchestrator tests holds the pythonfmu FMUs only."""
    code = main(["run", "--irregularity", "none", "--bridge-fmu", "native", "--fmu-dir",
                 str(fmu_dir), "--out", str(tmp_path / "r.h5")])
    assert code == 2
    assert "engine.bridge_fmu" in capsys.readouterr().err


def test_mixed_train_equals_all_python(native_dir, python_crossing):
    """Native FMUs named per car in [train.fmus] for cars 1, 3, 5, 7; pythonfmu for the rest."""
    native = str(native_dir / "VehicleNative.fmu")
    mixed = _run({"engine.vehicle_fmu": "python", "output.channels": ALL_CHANNELS,
                  "train.fmus": {str(i): native for i in (1, 3, 5, 7)}}, native_dir)
    label = mixed.meta["vehicle_fmu"]
    assert label.startswith("car1: ") and "car2: python" in label and "VehicleNative" in label
    assert _worst(mixed, python_crossing) < 1e-9


def _broken_fmu(source, target, drop=("wheelset[3].Fz_s",), make_input=("speed",), units=None):
    """A copy of ``source`` whose modelDescription lacks ``drop``, has ``make_input`` as
    inputs and declares ``units`` (name → unit): an FMU from elsewhere."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(source) as z:
        members = {n: z.read(n) for n in z.namelist()}
    root = ET.fromstring(members["modelDescription.xml"])
    variables = root.find("ModelVariables")
    for sv in list(variables):
        if sv.get("name") in drop:  # renamed: the model structure's indices stay valid
            sv.set("name", sv.get("name") + "_renamed")
        elif sv.get("name") in make_input:
            sv.set("causality", "input")
            sv.set("variability", "continuous")
            sv.attrib.pop("initial", None)
        if units and sv.get("name") in units:
            sv.find("Real").set("unit", units[sv.get("name")])
    members["modelDescription.xml"] = ET.tostring(root)
    with zipfile.ZipFile(target, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return target


def test_interface_check_lists_what_is_missing(native_dir, tmp_path):
    # the two FMUs `trainbridge build --native` wrote carry the interface
    assert interface_problems(native_dir / "VehicleNative.fmu", native_dir / "Vehicle.fmu") == []
    assert interface_problems(native_dir / "Vehicle.fmu", native_dir / "Vehicle.fmu") == []
    bad = _broken_fmu(native_dir / "VehicleNative.fmu", tmp_path / "MyCar.fmu")
    problems = interface_problems(bad, native_dir / "Vehicle.fmu")
    assert "wheelset[3].Fz_s: missing output" in problems
    assert "speed: causality input, expected parameter" in problems
    assert len(problems) == 2
    assert "wheelset[3].Fz_s" in REQUIRED_OUTPUTS
    assert interface_problems(native_dir / "Bridge.fmu", native_dir / "Vehicle.fmu")
    # units: compared where both declare one
    ref = _broken_fmu(native_dir / "Vehicle.fmu", tmp_path / "Ref.fmu", drop=(), make_input=(),
                      units={"wheelset[1].Fz_s": "N", "m_c": "kg"})
    kn = _broken_fmu(native_dir / "VehicleNative.fmu", tmp_path / "Kn.fmu", drop=(),
                     make_input=(), units={"wheelset[1].Fz_s": "kN", "m_c": "kg"})
    assert interface_problems(kn, ref) == ["wheelset[1].Fz_s: unit kN, expected N"]
    assert interface_problems(native_dir / "VehicleNative.fmu", ref) == []


def test_bad_user_fmu_is_exit_2_naming_the_car_before_the_run(native_dir, tmp_path, capsys):
    bad = _broken_fmu(native_dir / "VehicleNative.fmu", tmp_path / "MyCar.fmu")
    cfg = tmp_path / "study.toml"
    cfg.write_text(f'[train]\ncars = ["trailer", "trailer", "tractor"]\n'
                   f'[train.fmus]\n3 = "{bad}"\n')
    code = main(["run", "--config", str(cfg), "--fmu-dir", str(native_dir),
                 "--out", str(tmp_path / "r.h5")])
    err = capsys.readouterr().err
    assert code == 2
    assert "train.fmus.3" in err and "wheelset[3].Fz_s: missing output" in err
    assert not (tmp_path / "r.h5").exists()
    absent = load_study(overrides={"train.cars": ["trailer"] * 2,
                                   "train.fmus": {"2": str(tmp_path / "absent.fmu")}})
    with pytest.raises(StudyError, match="train.fmus.2 names .* not a file"):
        CosimEngine(absent, fmu_dir=native_dir)
    with pytest.raises(StudyError, match="train.fmus.9"):
        load_study(overrides={"train.fmus": {"9": str(bad)}})
    with pytest.raises(StudyError, match="only the cosim engine"):
        load_study(overrides={"train.fmus": {"1": str(bad)}, "engine.name": "monolithic"})


def test_native_requested_where_not_built_is_exit_2(tmp_path, fmu_dir, capsys):
    """fmu_dir of the orchestrator tests holds the pythonfmu FMUs only."""
    code = main(["run", "--irregularity", "none", "--vehicle-fmu", "native", "--fmu-dir",
                 str(fmu_dir), "--out", str(tmp_path / "r.h5")])
    assert code == 2
    assert "engine.vehicle_fmu" in capsys.readouterr().err


def test_result_file_records_the_vehicle_fmu(native_dir, tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n')
    for kind in ("native", "python"):
        out = tmp_path / f"{kind}.h5"
        assert main(["run", "--config", str(cfg), "--irregularity", "none", "--fmu-dir",
                     str(native_dir), "--vehicle-fmu", kind, "--out", str(out)]) == 0
        with h5py.File(out) as f:
            assert f.attrs["vehicle_fmu"] == kind


def test_export_ssp_with_native_vehicles_runs_in_libcosim(native_dir, tmp_path):
    """The car's FMU copy in the archive is VehicleNative.fmu; libcosim runs it like the pythonfmu
    export."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    cfg = tmp_path / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n')
    finals = {}
    for kind in ("native", "python"):
        ssp = tmp_path / f"{kind}.ssp"
        assert main(["export-ssp", "--config", str(cfg), "--fmu-dir", str(native_dir),
                     "--vehicle-fmu", kind, "--out", str(ssp)]) == 0
        identifier = "VehicleNative" if kind == "native" else "Vehicle"
        with zipfile.ZipFile(ssp) as z:
            ssd = z.read("SystemStructure.ssd").decode()
            with zipfile.ZipFile(z.open("resources/car1.fmu")) as car:  # the car's own copy
                description = car.read("modelDescription.xml").decode()
        assert 'source="resources/car1.fmu"' in ssd
        assert f'modelIdentifier="{identifier}"' in description
        execution = CosimExecution.from_ssp_file(str(ssp))
        index = {s.name.decode(): s.index for s in execution.slave_infos()}
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(index["car1"])}
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        execution.simulate_until(500 * 1_000_000)  # 0.5 s in integer nanoseconds
        finals[kind] = np.array(observer.last_real_values(
            index["car1"], [refs["wheelset[1].Fz_s"], refs["body.z"]]))
    np.testing.assert_allclose(finals["native"], finals["python"], rtol=1e-9)
    assert 1.0e5 < finals["native"][0] < 2.0e5  # a wheel load of the order of the static one


_SSP_PROBES = {"bridge.span1.mid.z": ("bridge", "span[1].mid.z"),
               "car1.body.az": ("car1", "body.az"),
               "bridge.span1.mid.az": ("bridge", "span[1].mid.az")}


@pytest.mark.skipif(bool(bridge_build_tools_missing()),
                    reason=f"no native bridge build tools: {bridge_build_tools_missing()}")
@pytest.mark.parametrize("bridge", ["auto", "native", "python"])
def test_export_ssp_packs_the_bridge_the_study_runs(native_dir, tmp_path, bridge):
    """``--bridge-fmu`` (``engine.bridge_fmu``) picks the archive's bridge as it picks the
    co-simulation's: BridgeNative.fmu for auto (it was built) and native, Bridge.fmu for python.
    The archive runs in FMPy (``ssp_host.fmpy_jacobi``: no start value set by the host) and in
    ecos (its library, no parameter set named) like the project's jacobi run of the same FMUs,
    to 1e-9 of peak (the bound of tests/orchestrator/test_ssp.py)."""
    from .ssp_host import ecos_series, fmpy_jacobi, jacobi_reference

    cfg = tmp_path / "study.toml"
    cfg.write_text('[train]\ncars = ["trailer"]\n[run]\nrun_in = 0.0\ntail = 0.1\n')
    ssp = tmp_path / "system.ssp"
    assert main(["export-ssp", "--config", str(cfg), "--fmu-dir", str(native_dir),
                 "--bridge-fmu", bridge, "--out", str(ssp)]) == 0
    kind = "python" if bridge == "python" else "native"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(z.open("resources/bridge.fmu")) as fmu:
        description = fmu.read("modelDescription.xml").decode()
    identifier = "BridgeNative" if kind == "native" else "Bridge"
    assert f'modelIdentifier="{identifier}"' in description
    study = load_study(overrides={**SHORT, "engine.bridge_fmu": bridge})
    ref, n_steps, h = jacobi_reference(study, native_dir)
    assert ref.meta["bridge_fmu"] == kind
    runs = {"FMPy": fmpy_jacobi(ssp, tmp_path / "fmpy", n_steps, h, _SSP_PROBES)}
    if kind == "native":
        runs["ecos"] = ecos_series(ssp, n_steps, h, _SSP_PROBES)
    for host, series in runs.items():
        for channel, values in series.items():
            mine = ref.channels[channel]
            assert len(values) == len(mine), (host, channel)
            err = np.abs(np.asarray(values) - mine).max() / np.abs(mine).max()
            assert err < 1e-9, f"{host} {channel}: the archive vs jacobi differ by {err:.3g}"


@pytest.mark.parametrize("coupling", ["jacobi", "iterative"])
def test_other_couplings_native_vs_python_on_one_car(native_dir, coupling):
    """The one-car short study, smooth rail, 1e-9 of peak; ``iterative`` rolls the native
    vehicle back with fmi2GetFMUstate/fmi2SetFMUstate every step."""
    runs = [_run({**SHORT, "engine.vehicle_fmu": kind, "coupling.name": coupling}, native_dir)
            for kind in ("native", "python")]
    assert runs[0].meta["iterations_max"] >= (2 if coupling == "iterative" else 1)
    assert _worst(runs[0], runs[1]) < 1e-9



def test_build_cache_holds_the_native_vehicle_where_a_compiler_exists(tmp_path, monkeypatch):
    """The default (auto) runs native from the cache; without a compiler, python (no error)."""
    import fmus.native
    from orchestrator.fmi.locate import locate_fmus
    from orchestrator.fmi.vehicle_fmus import vehicle_plan

    study = load_study(overrides=SHORT)
    monkeypatch.setenv("TRAINBRIDGE_CACHE", str(tmp_path / "with"))
    vehicle, _ = locate_fmus()
    assert (vehicle.parent / "VehicleNative.fmu").is_file()
    assert vehicle_plan(study, vehicle).kinds == ("native",)
    assert locate_fmus()[0] == vehicle  # built once
    monkeypatch.setenv("TRAINBRIDGE_CACHE", str(tmp_path / "without"))
    monkeypatch.setattr(fmus.native, "compiler_available", lambda: "no C compiler (test)")
    vehicle, _ = locate_fmus()
    assert not (vehicle.parent / "VehicleNative.fmu").exists()
    assert vehicle_plan(study, vehicle).kinds == ("python",)


def test_cache_without_the_bridge_tools_falls_back_with_the_reason_logged(tmp_path, monkeypatch,
                                                                          caplog):
    """Where the native bridge cannot be built, the cache holds the pythonfmu FMUs, logs why, and
    ``bridge_fmu = "auto"`` runs the pythonfmu bridge (``"native"`` is exit 2 naming the setting)."""
    import logging

    from orchestrator.fmi.locate import locate_fmus
    from orchestrator.fmi.vehicle_fmus import bridge_choice

    monkeypatch.setenv("TRAINBRIDGE_CACHE", str(tmp_path))
    monkeypatch.setattr("fmus.native.compiler_available", lambda: "disabled by the test")
    monkeypatch.setattr("fmus.native_bridge.bridge_build_tools_missing",
                        lambda: "the Eigen 3 headers were not found (test)")

    def fake_build(out, n_contacts, fmi=2):
        paths = tuple(Path(out) / f"{name}.fmu" for name in ("Vehicle", "Bridge"))
        for p in paths:
            with zipfile.ZipFile(p, "w") as z:
                z.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="2.0"/>')
        return paths

    monkeypatch.setattr("fmus.build.build_all", fake_build)
    with caplog.at_level(logging.INFO):
        _, bridge = locate_fmus(fmi=2)
        path, kind = bridge_choice(load_study(), bridge)
    assert (path, kind) == (bridge, "python")
    assert "native bridge FMU is not built (the Eigen 3 headers were not found (test))" \
        in caplog.text
    assert "bridge FMU: python" in caplog.text
    with pytest.raises(StudyError, match="engine.bridge_fmu"):
        bridge_choice(load_study(overrides={"engine.bridge_fmu": "native"}), bridge)


def test_hertz_lift_off_crossing_native_equals_python(native_dir, tmp_path):
    """Hertz contact over a rail defect that lifts the wheels (the lift-off case of
    ``test_hertz.py``: one tractor over one span, 4 cycles of 0.3 mm at 1 m wavelength, 240
    km/h): native cars against pythonfmu cars, all 47 channels, within 1e-9 of peak or twice
    the larger of the two runs' own round-off spreads, whichever is larger (the pythonfmu run
    under OpenBLAS's generic kernels, the native one at a speed changed by one ulp). The
    impacts after each lift amplify round-off: the native cars were 7.6e-10 off on OpenBLAS's
    SkylakeX kernels and 1.2e-9 on its Zen ones, on a wheelset's Mx. A wheelset must lift (398
    of the 3961 steps) and land again."""
    from .test_hertz import ONE_SPAN, _defect_file

    profile = _defect_file(tmp_path / "defect.csv")
    base = {**ONE_SPAN, "track.profile": str(profile), "output.channels": ALL_CHANNELS}
    python = _run({**base, "engine.vehicle_fmu": "python"}, native_dir)
    native = _run({**base, "engine.vehicle_fmu": "native"}, native_dir)
    assert (python.meta["vehicle_fmu"], native.meta["vehicle_fmu"]) == ("python", "native")
    loads = np.array([python.channels[f"car1.wheelset{k}.Fz"] for k in range(1, 5)])
    lifted = (loads <= 1e-6).any(axis=0)  # a wheelset off the rail (both wheels)
    assert lifted.any() and not lifted[-1]  # lifted, landed
    # each implementation's own round-off, amplified by the impacts: the pythonfmu run under
    # OpenBLAS's generic kernels, the native run (no BLAS) at a speed one part in 2^52 higher
    generic = _run_on_generic_blas({**base, "engine.vehicle_fmu": "python"}, native_dir,
                                   tmp_path)
    nudged = _run({**base, "engine.vehicle_fmu": "native",
                   "train.speed_kmh": 240.0 * (1.0 + 2.0 ** -52)}, native_dir)
    spreads = (0.0 if generic is None else _worst(generic, python), _worst(nudged, native))
    assert max(spreads) < 1e-6  # round-off amplified, not another trajectory
    assert _worst(native, python) < max(1e-9, 2 * max(spreads))


def test_hertz_default_contact_takes_the_native_vehicle_under_auto(native_dir):
    """``vehicle_fmu = "auto"`` under Hertz contact: the native cars, as under rigid contact."""
    from .test_hertz import ONE_SPAN

    result = _run({**ONE_SPAN, "run.run_in": 0.5, "track.transition_length": 0.0}, native_dir)
    assert result.meta["vehicle_fmu"] == "native"
