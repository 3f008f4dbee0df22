"""FMI 3.0 Vehicle and Bridge FMUs (``trainbridge build --fmi 3``, pythonfmu3).

The FMI 2.0 FMUs are the reference for the interface: the FMI 3 descriptions must carry the same
variables (names, value references, causality, variability, initial, start values, units), as
their model descriptions are generated from one variable table. The behaviour is checked through
FMPy's ``simulate_fmu`` against the in-process slave (the FMI 2 adapter class, run without any
FMU), against the FMI 2 FMU, and against the closed-form static deflection PL³/48EI.
"""

import contextlib
import io
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from fmus.build import fmi3_adapter_source
from orchestrator.cli.main import main

from .test_fmu_tier import harmonic_input, in_process_vehicle


@pytest.fixture(scope="module")
def fmu3_dir(tmp_path_factory):
    """Both FMUs built by ``trainbridge build --fmi 3`` (the README's command)."""
    out = tmp_path_factory.mktemp("fmus3")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["build", "--fmi", "3", "--out", str(out)]) == 0
    return out


def _root(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _fmi2_variables(root):
    """name → (vr, causality, variability, initial, type, start, unit, displayUnit)."""
    out = {}
    for sv in root.find("ModelVariables"):
        typed = sv[0]
        out[sv.get("name")] = (int(sv.get("valueReference")), sv.get("causality"),
                               sv.get("variability"), sv.get("initial"),
                               {"Real": "Float64", "Integer": "Int32"}[typed.tag],
                               typed.get("start"), typed.get("unit"), typed.get("displayUnit"))
    return out


def _fmi3_variables(root):
    return {v.get("name"): (int(v.get("valueReference")), v.get("causality"),
                            v.get("variability"), v.get("initial"), v.tag, v.get("start"),
                            v.get("unit"), v.get("displayUnit"))
            for v in root.find("ModelVariables") if v.get("causality") != "independent"}


@pytest.mark.parametrize("name", ["Vehicle.fmu", "Bridge.fmu"])
def test_fmi3_fmu_passes_fmpy_validation(fmu3_dir, name):
    assert _root(fmu3_dir / name).get("fmiVersion") == "3.0"
    assert validate_fmu(str(fmu3_dir / name)) == []


@pytest.mark.parametrize("name", ["Vehicle.fmu", "Bridge.fmu"])
def test_fmi3_variables_equal_the_fmi2_ones(fmu_dir, fmu3_dir, name):
    v2 = _fmi2_variables(_root(fmu_dir / name))
    v3 = _fmi3_variables(_root(fmu3_dir / name))
    assert list(v3) == list(v2)
    for var in v2:
        vr2, caus2, var2, init2, type2, start2, unit2, disp2 = v2[var]
        vr3, caus3, var3, init3, type3, start3, unit3, disp3 = v3[var]
        assert (vr3, caus3, var3, init3, type3, unit3, disp3) == \
            (vr2, caus2, var2, init2, type2, unit2, disp2), var
        if start2 is not None:
            assert float(start3) == float(start2), var


@pytest.mark.parametrize("name", ["Vehicle.fmu", "Bridge.fmu"])
def test_fmi3_units_types_initial_and_model_structure(fmu3_dir, name):
    root = _root(fmu3_dir / name)
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    variables = list(root.find("ModelVariables"))
    # exactly one independent variable, time in s (FMI 3.0 requires it)
    independent = [v for v in variables if v.get("causality") == "independent"]
    assert [(v.get("name"), v.get("unit")) for v in independent] == [("time", "s")]
    by_vr = {int(v.get("valueReference")): v for v in variables}
    assert len(by_vr) == len(variables)
    for v in variables:
        assert v.tag in ("Float64", "Int32"), v.get("name")
        if v.tag == "Float64":  # a unit on every Float64, defined in UnitDefinitions
            assert v.get("unit") in units, v.get("name")
            if v.get("displayUnit"):
                assert v.get("displayUnit") in {d.get("name") for d in
                                                units[v.get("unit")].findall("DisplayUnit")}
        if v.get("causality") == "parameter":
            assert (v.get("variability"), v.get("initial")) == ("fixed", "exact"), v.get("name")
    counts = {v.get("name") for v in variables if v.tag == "Int32"}
    assert counts == ({"n_spans", "n_elements", "n_modes"} if name == "Bridge.fmu" else set())
    # base units: N is kg.m/s2, N.m2 is kg.m3/s2 (SI)
    assert units["N"].find("BaseUnit").attrib == {"kg": "1", "m": "1", "s": "-2"}
    structure = root.find("ModelStructure")
    outputs = {int(v.get("valueReference")) for v in variables if v.get("causality") == "output"}
    listed = {int(o.get("valueReference")): o.get("dependencies")
              for o in structure.findall("Output")}
    assert set(listed) == outputs
    calculated = {vr for vr in outputs if by_vr[vr].get("initial") == "calculated"}
    assert {int(u.get("valueReference")) for u in structure.findall("InitialUnknown")} == calculated
    if name == "Vehicle.fmu":
        # no direct feedthrough; every output's start depends on the parameters
        assert set(listed.values()) == {""}
        assert calculated == outputs
    else:
        # contact[k].{z,...} depends on contact[k].x alone; the monitors on no input
        names = {vr: by_vr[vr].get("name") for vr in by_vr}
        vr_of = {n: vr for vr, n in names.items()}
        for vr, deps in listed.items():
            out = names[vr]
            if out.startswith("contact["):
                assert deps.split() == [str(vr_of[out.split(".")[0] + ".x"])], out
            else:
                assert deps == "", out
        assert calculated == set()


def test_fmi3_adapter_differs_from_fmi2_only_in_the_base(tmp_path):
    from fmus import build

    for name in ("vehicle", "bridge"):
        text = fmi3_adapter_source(name)
        assert "Fmi2Slave" not in text and "from pythonfmu " not in text
        assert "\nFMI_VERSION = 3\n" in text
        two = (build.HERE / name / f"tb_{name}_slave.py").read_text()
        assert len(text.splitlines()) == len(two.splitlines())


def test_fmi3_vehicle_simulate_fmu_equals_in_process_slave(fmu3_dir):
    h, stop = 1e-3, 0.5
    times = np.arange(0, stop + h / 2, h)
    signal = harmonic_input(times)
    outputs = ["body.z", "body.az", "body.ay", "body.aroll", "body.ayaw", "wheelset[1].Fz",
               "wheelset[1].Fz_s", "wheelset[1].Fy", "wheelset[3].Mx", "wheelset[1].x"]
    res = simulate_fmu(str(fmu3_dir / "Vehicle.fmu"), start_time=0, stop_time=stop, step_size=h,
                       output_interval=h, input=signal, output=outputs)
    ref = in_process_vehicle(signal, h, outputs)
    n = min(len(res), len(ref))
    assert n > 400
    for j, name in enumerate(outputs):
        np.testing.assert_allclose(res[name][:n], ref[:n, j], rtol=1e-12, atol=1e-12, err_msg=name)
    assert np.ptp(res["wheelset[1].Fz"]) > 100.0 and np.ptp(res["body.ayaw"]) > 1e-4


def test_fmi3_bridge_moving_load_equals_the_fmi2_fmu(fmu_dir, fmu3_dir):
    # a 100 kN load crossing span 1 at 60 m/s, through simulate_fmu in both FMI versions: the same
    # kernel behind either adapter gives the same numbers, bit for bit. (Against the in-process
    # slave both FMUs differ by 6e-12 of peak here, the FMI 2 one as much as the FMI 3 one: the
    # harness, not the FMI version; the vehicle test above compares with the in-process slave.)
    h, stop, speed, load = 1e-3, 0.8, 60.0, 1e5
    times = np.arange(0, stop + h / 2, h)
    signal = np.array(list(zip(times, speed * times, np.full_like(times, load))),
                      dtype=[("time", float), ("contact[1].x", float), ("contact[1].Fz", float)])
    outputs = ["span[1].mid.z", "span[1].mid.az", "span[2].mid.z", "contact[1].z",
               "contact[1].vz", "contact[1].az"]
    runs = [simulate_fmu(str(d / "Bridge.fmu"), start_time=0, stop_time=stop, step_size=h,
                         output_interval=h, input=signal, output=outputs,
                         start_values={"n_modes": 0})  # full FE: the Integer path
            for d in (fmu_dir, fmu3_dir)]
    assert len(runs[1]) == len(runs[0]) > 700
    for name in outputs:
        np.testing.assert_array_equal(runs[1][name], runs[0][name], err_msg=name)
    assert np.abs(runs[1]["span[1].mid.z"]).max() > 1e-4  # the load deflects the span


def test_fmi3_bridge_static_load_deflection(fmu3_dir):
    # P at mid-span of a damped simply supported span: mid-span deflection → PL³/48EI
    # (Euler–Bernoulli); the same check as the FMI 2 FMU's in test_fmu_tier.py
    P, L, EI = 1e5, 32.0, 377.4e9
    res = simulate_fmu(str(fmu3_dir / "Bridge.fmu"), stop_time=4.0, step_size=1e-3,
                       output_interval=1e-3,
                       start_values={"contact[1].x": L / 2, "contact[1].Fz": P,
                                     "damping_ratio": 0.05},
                       output=["span[1].mid.z", "span[2].mid.z"])
    tail = res["span[1].mid.z"][res["time"] > 3.0]
    np.testing.assert_allclose(tail.mean(), -P * L**3 / (48 * EI), rtol=0.01)
    assert np.max(np.abs(res["span[2].mid.z"])) == 0.0
