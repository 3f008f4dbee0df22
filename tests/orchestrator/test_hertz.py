"""Hertz contact and measured track geometry through the study, both engines and the CLI.

References: the step rule worked by hand; the car's weight by hand (the bridge's static load);
the rigid-contact model (the deflection of a smooth crossing, which the contact model hardly
changes: an independent vertical-plane model measured 0.25 %); the monolithic engine
against the co-simulation with the iterative coupling on a lift-off case from a profile file;
a cubic polynomial (which a not-a-knot cubic spline reproduces exactly).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.config.study import load_study
from orchestrator.errors import StudyError

from .conftest import TINY

#: One tractor over one span, a short run: the lift-off case of the engine comparison.
ONE_SPAN = {"train.cars": ["tractor"], "bridge.n_spans": 1, "run.run_in": 5.0,
            "run.tail": 0.1, "track.transition_length": 0.0, "track.irregularity": "none",
            "contact.model": "hertz",
            "output.channels": ["bridge.span1.mid.*", "car1.body.az", "car1.wheelset*.*"]}


def _defect_file(path, amplitude=0.3e-3, start=10.0, cycles=4):
    """A harmonic vertical defect of 1 m wavelength on [start, start + cycles] m (sampled at
    5 cm, zero padding around)."""
    x = np.round(np.arange(start - 2.0, start + cycles + 2.0 + 1e-9, 0.05), 4)
    z = np.where((x >= start) & (x <= start + cycles),
                 amplitude * np.sin(2 * np.pi * (x - start)), 0.0)
    lines = ["# a test defect", "x,vertical"] + [f"{a:.2f},{b:.9e}" for a, b in zip(x, z)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_step_rule_resolves_the_hertz_wheelset_mode():
    # tractor: k_H = 1.5 · 78480^(1/3) / 5.1306e-8 = 1.2517e9 N/m per wheel, two wheels under
    # m_w = 2400 kg: f = √(2 · 1.2517e9 / 2400) / 2π = 162.5 Hz; 20 steps a period need
    # dt ≤ 1 / 3250 s = 0.308 ms, so 1 ms is divided by 4
    assert load_study(overrides={"contact.model": "hertz"}).run.dt == pytest.approx(2.5e-4)
    assert load_study().run.dt == pytest.approx(1e-3)
    # a softer contact (G × 4: f / 2 = 81 Hz, 0.615 ms) needs dt/2 only
    study = load_study(overrides={"contact.model": "hertz", "contact.G": 4 * 5.13057e-8})
    assert study.run.dt == pytest.approx(5e-4)


@pytest.mark.parametrize("key, value", [("model", "elastic"), ("wheel_radius", -1.0),
                                        ("G", 0.0), ("G", "big")])
def test_bad_contact_settings_are_named(key, value):
    with pytest.raises(StudyError, match=f"contact.{key}"):
        load_study(overrides={f"contact.{key}": value})


def test_bridge_carries_no_wheelset_mass_and_the_whole_weight_under_hertz(fmu_dir, caplog):
    """Static load on the bridge = the car's weight g (m_c + 2 m_t + 4 m_w), counted once; the
    wheelset mass rides on the deck under rigid contact only (both engines)."""
    from orchestrator.coupling.interface import carried_wheelset_inertia
    from orchestrator.engines.cosim import CosimEngine
    from orchestrator.engines.monolithic import MonolithicEngine

    hertz = load_study(overrides=ONE_SPAN)
    rigid = hertz.with_overrides({"contact.model": "rigid"})
    car = hertz.train.cars[0]
    weight = car["g"] * (car["m_c"] + 2 * car["m_t"] + 4 * car["m_w"])  # 9.81 · 64000 N
    assert weight == pytest.approx(627_840.0)
    m, j = carried_wheelset_inertia(hertz)
    assert not m.any() and not j.any()
    m, j = carried_wheelset_inertia(rigid)
    np.testing.assert_array_equal(m, 2400.0)
    np.testing.assert_array_equal(j, 1200.0)
    # monolithic: the static wheel loads sum to the weight, the deck carries m_w laterally only
    mono = MonolithicEngine(hertz)
    assert mono.f_static[0, 2::3].sum() == pytest.approx(weight, rel=1e-12)
    np.testing.assert_array_equal(mono.W_diag[0].reshape(4, 3), [[2400.0, 0.0, 0.0]] * 4)
    assert MonolithicEngine(rigid).W_diag[0].reshape(4, 3)[:, 2].tolist() == [2400.0] * 4
    # co-simulation: the vehicle FMU reports m = J = 0 and its Fz at rest sums to the weight
    with caplog.at_level("WARNING", logger="orchestrator.engines.cosim"):
        engine = CosimEngine(hertz, fmu_dir=fmu_dir, coupling="gauss-seidel")
    # a fixed-step coupling under Hertz contact is warned about (32 % of the peak wheel load
    # through impacts, docs/validation.md)
    assert any("'iterative'" in r.getMessage() for r in caplog.records)
    try:
        system = engine.system
        system.initialize(engine.grid)
        assert not system.wheelset_mass.any() and not system.wheelset_inertia.any()
        loads = np.empty((3, 4))
        system.vehicle_loads(out=loads)
        assert loads[2].sum() == pytest.approx(weight, rel=1e-12)
    finally:
        engine.close()


def test_smooth_crossing_deflection_as_rigid_contact():
    """The contact hardly moves the deck: peak mid-span deflection of hertz within 0.25 % of
    rigid (an independent model: 0.25 %), with 1-3 contact iterations a step."""
    from orchestrator.engines.monolithic import MonolithicEngine

    study = load_study(overrides=dict(ONE_SPAN, **{"track.transition_length": 20.0}))
    engine = MonolithicEngine(study)
    hertz = engine.run(None).channels["bridge.span1.mid.z"]
    assert engine.chord_iterations.max() <= 4
    rigid = MonolithicEngine(study.with_overrides({"contact.model": "rigid"})).run(None)
    z_r = rigid.channels["bridge.span1.mid.z"]
    assert np.abs(hertz).max() == pytest.approx(np.abs(z_r).max(), rel=2.5e-3)


@pytest.fixture(scope="module")
def lift_off_runs(tmp_path_factory, fmu_dir):
    from orchestrator.coupling.interface import irregularity_sample
    from orchestrator.engines.cosim import CosimEngine
    from orchestrator.engines.monolithic import MonolithicEngine

    profile = _defect_file(tmp_path_factory.mktemp("profile") / "defect.csv")
    study = load_study(overrides=dict(ONE_SPAN, **{
        "track.profile": str(profile), "engine.vehicle_fmu": "python",
        "coupling.max_iterations": 30, "coupling.tolerance": 1e-10}))
    sample = irregularity_sample(study)
    mono = MonolithicEngine(study).run(sample)
    engine = CosimEngine(study, fmu_dir=fmu_dir, coupling="iterative")
    try:
        cosim = engine.run(sample)
    finally:
        engine.close()
    return study, mono, cosim


def test_cosim_equals_monolithic_on_a_lift_off_case(lift_off_runs):
    """≤ 0.5 % of the peak wheel load, and the same lift-off intervals to one step."""
    _, mono, cosim = lift_off_runs
    lifted_any = False
    for k in range(1, 5):
        a = mono.channels[f"car1.wheelset{k}.Fz"]
        b = cosim.channels[f"car1.wheelset{k}.Fz"]
        assert np.abs(a - b).max() <= 5e-3 * np.abs(a).max()
        off_a, off_b = a <= 1e-6, b <= 1e-6
        edges_a = np.flatnonzero(np.diff(off_a.astype(int)))
        edges_b = np.flatnonzero(np.diff(off_b.astype(int)))
        assert len(edges_a) == len(edges_b)
        assert np.abs(edges_a - edges_b).max(initial=0) <= 1
        lifted_any |= off_a.any()
    assert lifted_any  # the case lifts the wheels (4 cycles of 0.3 mm at 1 m and 240 km/h)


def test_lift_off_run_from_the_cli_shows_the_lift(tmp_path, monkeypatch):
    """``trainbridge run`` with a profile under hertz: ΔP/P reaches exactly 1, the wheel loads
    never pull, and contact_loss reports the lifted fraction."""
    import h5py

    profile = _defect_file(tmp_path / "defect.csv")
    text = TINY.replace('cars = ["trailer"]', 'cars = ["tractor"]').replace(
        "speed_kmh = 250.0", "speed_kmh = 240.0").replace("dt = 0.002", "dt = 0.001").replace(
        "[track]\n", f'[track]\nirregularity = "none"\nprofile = "{profile.as_posix()}"\n')
    text += '[contact]\nmodel = "hertz"\n[engine]\nname = "monolithic"\n'
    text += '[output]\nchannels = ["car1.wheelset*.*"]\n'
    config = tmp_path / "hertz.toml"
    config.write_text(text)
    out = tmp_path / "run.h5"
    assert main(["-q", "run", "--config", str(config), "--out", str(out)]) == 0
    with h5py.File(out) as f:
        unloading = f["channels/car1.wheelset1.unloading/samples"][0]
        left = f["channels/car1.wheelset1.Fz_left/samples"][0]
        loss = f["channels/car1.wheelset1.contact_loss/samples"][0]
    assert unloading.max() == 1.0
    assert left.min() == 0.0
    lifted = np.mean(left <= 0.0)
    assert 0.0 < loss[-1] and loss[-1] >= lifted - 1e-12


def test_pem_and_gaussian_closure_refuse_hertz(tmp_path, capsys):
    hertz = tmp_path / "hertz.toml"
    hertz.write_text(TINY + '[contact]\nmodel = "hertz"\n')
    assert main(["-q", "pem", "--config", str(hertz), "--out", str(tmp_path / "p.h5")]) == 2
    err = capsys.readouterr().err
    assert "linear" in err and "hertz" in err
    assert not (tmp_path / "p.h5").exists()
    from orchestrator.analysis.plan import _extreme_estimator
    from orchestrator.engines.cosim import CosimEngine
    from orchestrator.engines.monolithic import MonolithicEngine

    study = load_study(hertz)
    assert not MonolithicEngine.linear_for(study)
    assert MonolithicEngine.linear_for(study.with_overrides({"contact.model": "rigid"}))
    assert not CosimEngine.linear_for(study)  # the engine in use is asked, whichever it is
    for engine in (MonolithicEngine, CosimEngine):
        with pytest.raises(StudyError, match="extreme"):
            _extreme_estimator(study, engine, "pdem", "gaussian")
        assert _extreme_estimator(study, engine, "pdem", "auto") == "samples"


def test_profile_spline_reproduces_a_cubic_and_is_zero_outside(tmp_path):
    from track.profile import read_profile

    x = np.linspace(0.0, 10.0, 41)
    cubic = lambda s: 1e-4 * (s ** 3 - 12 * s ** 2 + 30 * s) / 100  # noqa: E731
    path = tmp_path / "p.csv"
    path.write_text("x,cross-level,alignment\n" + "\n".join(
        f"{float(a)!r},{float(cubic(a))!r},{float(-cubic(a))!r}" for a in x) + "\n")
    profile = read_profile(path)
    s = np.array([0.3, 4.71, 9.9])
    r, r1, r2 = profile.evaluate(s)
    np.testing.assert_allclose(r[1], cubic(s), rtol=1e-10, atol=1e-18)
    np.testing.assert_allclose(r1[1], 1e-4 * (3 * s ** 2 - 24 * s + 30) / 100, rtol=1e-9)
    np.testing.assert_allclose(r2[1], 1e-4 * (6 * s - 24) / 100, rtol=1e-8)
    np.testing.assert_allclose(r[0], -cubic(s), rtol=1e-10)
    assert not r[2].any()  # no vertical column: zero
    r, r1, r2 = profile.evaluate(np.array([-0.5, 10.5]))
    assert not (r.any() or r1.any() or r2.any())


@pytest.mark.parametrize("text, where", [
    ("x,vertical\n0,0\n1,x1\n", "line 3, column 'vertical'"),
    ("x,vertical\n0,0\n0,1e-4\n", "line 3, column 'x'"),
    ("x,vertical\n1,0\n0.5,1e-4\n", "line 3, column 'x'"),
    ("vertical\n0\n1e-4\n", "line 1, column 'x'"),
    ("x,vertical,gauge\n0,0,0\n1,0,0\n", "line 1, column 'gauge'"),
    ("x,vertical\n0,0\n1\n", "line 3"),
])
def test_malformed_profile_exits_2_naming_line_and_column(tmp_path, capsys, text, where):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    config = tmp_path / "s.toml"
    config.write_text(TINY.replace("[track]\n", f'[track]\nprofile = "{path.as_posix()}"\n'))
    assert main(["-q", "run", "--config", str(config), "--out", str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err
    assert "track.profile" in err and where in err


def test_hertz_run_starts_on_the_rail_under_a_random_irregularity():
    """At t0 the rail is displaced by the irregularity (mm) against a static compression of
    0.09 mm: the wheelsets start on it, each wheel with P0 (as the rigid wheelset starts on the
    rail), so no wheel starts lifted."""
    from orchestrator.coupling.interface import irregularity_sample
    from orchestrator.engines.monolithic import MonolithicEngine

    study = load_study(overrides=dict(ONE_SPAN, **{"track.irregularity": "vertical",
                                                   "track.transition_length": 20.0}))
    sample = irregularity_sample(study, seed=3)
    r, _, _ = sample.evaluate(MonolithicEngine(study).layout.contact_positions(
        np.array([MonolithicEngine(study).grid.x_start]))[0])
    assert np.abs(r[2]).max() > 1e-4  # more than δ0 = 9.4e-5 m of rail displacement at t0
    result = MonolithicEngine(study).run(sample)
    P0 = 78_480.0  # tractor, by hand (test_zhai_constant_and_static_compression_by_hand)
    for k in range(1, 5):
        assert result.channels[f"car1.wheelset{k}.Fz"][0] == pytest.approx(2 * P0, rel=1e-9)


def test_convective_rigid_car_body_as_hertz_and_cosim_refuses_it(tmp_path, capsys):
    """The convective terms are what the Hertz wheelset has by construction (its contact is a
    spring on the displacements): on a smooth one-car crossing the rigid car body's peak
    acceleration moves to the Hertz model's within 2 % (an independent model: 1.7 %),
    from 16 % below it without them; the deflection within 0.1 %."""
    from orchestrator.engines.monolithic import MonolithicEngine

    base = dict(ONE_SPAN, **{"track.transition_length": 20.0})
    peaks = {}
    for name, extra in (("rigid", {"contact.model": "rigid"}),
                        ("convective", {"contact.model": "rigid", "contact.convective": True}),
                        ("hertz", {})):
        ch = MonolithicEngine(load_study(overrides=dict(base, **extra))).run(None).channels
        peaks[name] = {c: np.abs(ch[c]).max() for c in ("car1.body.az", "bridge.span1.mid.z")}
    body = {n: p["car1.body.az"] for n, p in peaks.items()}
    assert body["convective"] == pytest.approx(body["hertz"], rel=0.02)
    assert body["rigid"] < 0.9 * body["hertz"]
    assert peaks["convective"]["bridge.span1.mid.z"] == pytest.approx(
        peaks["hertz"]["bridge.span1.mid.z"], rel=1e-3)
    # the Bridge FMU has no convective terms: the co-simulation refuses, exit 2, naming it
    config = tmp_path / "conv.toml"
    config.write_text(TINY + "[contact]\nconvective = true\n")
    assert main(["-q", "run", "--config", str(config), "--out", str(tmp_path / "r.h5")]) == 2
    assert "contact.convective" in capsys.readouterr().err


def test_stochastic_commands_run_a_hertz_study(tmp_path):
    """pdem and mcs of a Hertz study (monolithic): the wheel-load indices stay finite through
    the contact model and their maxima come from the samples (no Gaussian closure)."""
    import h5py

    config = tmp_path / "hertz.toml"
    config.write_text(TINY + '[contact]\nmodel = "hertz"\n[engine]\nname = "monolithic"\n')
    for command, count in (("pdem", ["--points", "6"]), ("mcs", ["--samples", "4"])):
        out = tmp_path / f"{command}.h5"
        assert main(["-q", command, "--config", str(config), *count, "--out", str(out)]) == 0
        with h5py.File(out) as f:
            for name in ("car1.wheelset1.unloading", "car1.wheelset1.Q_over_P"):
                samples = f[f"channels/{name}/samples"][...]
                assert samples.shape[0] == int(count[1]) and np.isfinite(samples).all()


def test_stiff_hertz_contact_approaches_rigid_with_convective_terms():
    """G → 0 turns the Hertz springs rigid: the car-body history approaches the rigid wheelset
    with the convective terms (largest difference 1.7 % of its peak at Zhai's G, 0.5 % at G/10,
    0.17 % at G/100: as √G), not the paper's rigid wheelset without them (20 %)."""
    from orchestrator.engines.monolithic import MonolithicEngine

    from fmus.vehicle.hertz import hertz_constant

    base = dict(ONE_SPAN, **{"track.transition_length": 20.0,
                             "output.channels": ["bridge.span1.mid.z", "car1.body.az"]})
    errors = []
    for factor in (1.0, 10.0):
        study = load_study(overrides=dict(base, **{"contact.G": hertz_constant(0.46) / factor}))
        hertz = MonolithicEngine(study).run(None).channels["car1.body.az"]
        rigid_overrides = dict(base, **{"contact.model": "rigid", "run.dt": study.run.dt})
        conv = MonolithicEngine(load_study(overrides=dict(
            rigid_overrides, **{"contact.convective": True}))).run(None).channels["car1.body.az"]
        errors.append(np.abs(hertz - conv).max() / np.abs(conv).max())
    rigid = MonolithicEngine(load_study(overrides=rigid_overrides)).run(None).channels
    assert errors[1] < errors[0] / 2.5 and errors[1] < 0.01
    assert np.abs(rigid["car1.body.az"] - conv).max() > 0.15 * np.abs(conv).max()


def test_profile_is_added_to_every_random_sample(tmp_path):
    """pdem/mcs: sample(θ) with a profile = the random sample + the profile, at any x."""
    import pickle

    from orchestrator.coupling.interface import irregularity_model
    from track.profile import read_profile

    profile = _defect_file(tmp_path / "defect.csv")
    study = load_study(overrides={"track.profile": str(profile)})
    plain = irregularity_model(study.with_overrides({"track.profile": ""}))
    model = pickle.loads(pickle.dumps(irregularity_model(study)))  # as a worker gets it
    point = np.random.default_rng(4).random(model.n_dim)
    x = np.array([-30.0, 9.0, 11.37, 13.9, 50.0])
    got = model.sample(point).evaluate(x)
    for a, b, c in zip(got, plain.sample(point).evaluate(x), read_profile(profile).evaluate(x)):
        np.testing.assert_allclose(a, b + c, rtol=1e-12, atol=1e-15)
    assert np.abs(got[0][2][2] - plain.sample(point).evaluate(x)[0][2][2]) > 1e-5  # on the defect
