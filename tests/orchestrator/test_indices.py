"""Running-safety and comfort indices (``orchestrator.coupling.indices``) against independent references.

References the code does not compute itself:

* ISO 2631-1:1997 Table 3, the tabulated weighting factors (×1000) of ``W_d`` and ``W_k`` (EN 12299
  uses the same ``W_d``; ``W_k`` has the four-stage form of ``W_b``, so it checks the upward step);
* ISO 8041's reference value of ``W_b`` (ISO 2631-4 parameters) at 100 rad/s: 0.8126, and of
  ``W_d``: 0.1261 (as quoted in the ZETLAB weighting-filter documentation);
* Sperling's closed form for a harmonic acceleration, ``W_z = 0.896 (A³ F(f) / f)^{1/10}``
  (A in cm/s²), with ``F`` written out here from Garg & Dukkipati's table;
* the lever rule about a contact point for the load transfer of a rigid wheelset;
* the vehicle kernel's own static wheel loads (a car at rest: Q/P = 0 and ΔP/P = 0).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from scipy import signal

from orchestrator.coupling import indices
from orchestrator.cli.main import main

from .conftest import TINY

# ISO 2631-1:1997 Table 3 (factors × 1000, nominal one-third-octave frequencies), from a public
# transcription. It has evident slips above 8 Hz (W_d at 10 Hz: 212 where the formula and the
# neighbouring entries give 202; W_k at 16 Hz: 768 where rounding would give 769), so the five
# frequencies below 10 Hz, where the comfort weightings matter for a car body, are used.
ISO_FREQ = np.array([0.5, 1.0, 2.0, 4.0, 8.0])
ISO_TABLE = {"Wd": np.array([853.0, 1011.0, 890.0, 512.0, 253.0]),
             "Wk": np.array([418.0, 482.0, 531.0, 967.0, 1036.0])}


@pytest.mark.parametrize("name", ["Wd", "Wk"])
def test_weighting_against_iso_2631_table(name):
    z, p, k = indices.weighting_zpk(name)
    _, h = signal.freqs_zpk(z, p, k, 2 * np.pi * ISO_FREQ)
    # the table is rounded to whole units (x 1000): within half a unit
    np.testing.assert_allclose(1000 * np.abs(h), ISO_TABLE[name], rtol=0, atol=0.5)
    # the digital realisation at the runs' 1 ms step: bilinear warping is < 0.1 % below 10 Hz
    _, hd = signal.sosfreqz(indices.weighting_sos(name, 1e-3), worN=ISO_FREQ, fs=1000.0)
    np.testing.assert_allclose(1000 * np.abs(hd), ISO_TABLE[name], rtol=3e-3)


@pytest.mark.parametrize("name, reference", [("Wb", 0.8126), ("Wd", 0.1261)])
def test_weighting_at_the_iso_8041_reference_frequency(name, reference):
    z, p, k = indices.weighting_zpk(name)
    _, h = signal.freqs_zpk(z, p, k, [100.0])
    assert abs(h[0]) == pytest.approx(reference, abs=6e-5)  # four published decimals


def test_filtered_sine_has_the_weighted_amplitude():
    """A steady sine through the digital W_b keeps its frequency and is scaled by |W_b(f)|."""
    dt, f, amp = 1e-3, 6.0, 0.4
    t = np.arange(0, 12.0, dt)
    y = indices.weighted(amp * np.sin(2 * np.pi * f * t), "Wb", dt)
    z, p, k = indices.weighting_zpk("Wb")
    gain = abs(signal.freqs_zpk(z, p, k, [2 * np.pi * f])[1][0])
    steady = y[t > 6.0]
    assert np.sqrt(2 * np.mean(steady ** 2)) == pytest.approx(amp * gain, rel=2e-3)


def _sperling_closed_form(a_m_s2: float, f: float, direction: str) -> float:
    """Sperling & Betzhold's W_z of a sine, with F(f) from Garg & Dukkipati's table."""
    if direction == "z":
        F = 0.325 * f ** 2 if f < 5.9 else (400.0 / f ** 2 if f < 20.0 else 1.0)
    else:
        F = 0.8 * f ** 2 if f < 5.4 else (650.0 / f ** 2 if f < 26.0 else 1.0)
    a_cm = 100.0 * a_m_s2
    return 0.896 * (a_cm ** 3 * F / f) ** 0.1


@pytest.mark.parametrize("f, direction", [(1.0, "z"), (3.0, "z"), (8.0, "z"), (25.0, "z"),
                                          (2.0, "y"), (10.0, "y")])
def test_sperling_of_a_pure_sine(f, direction):
    dt, amp = 1e-3, 0.3
    t = np.arange(0, 20.0, dt)
    w = indices.sperling_index(amp * np.sin(2 * np.pi * f * t), dt, direction)
    expected = _sperling_closed_form(amp, f, direction)
    # a window well inside the record (the record's ends see the zero padding)
    assert w[10000] == pytest.approx(expected, rel=1e-5)
    assert indices.sperling_of_sine(amp, f, direction) == pytest.approx(expected, rel=1e-12)


def test_comfort_of_a_pure_vertical_sine():
    """N = 6 a_Wb,rms for a vertical sine alone: 6 |W_b(f)| A / √2 once the window is full."""
    dt, f, amp = 1e-3, 5.0, 0.2
    t = np.arange(0, 10.0, dt)
    n = indices.comfort_index(np.zeros_like(t), amp * np.sin(2 * np.pi * f * t), dt)
    z, p, k = indices.weighting_zpk("Wb")
    gain = abs(signal.freqs_zpk(z, p, k, [2 * np.pi * f])[1][0])
    assert n[-1] == pytest.approx(6 * gain * amp / np.sqrt(2), rel=2e-3)


def test_running_rms_of_a_constant():
    x = np.full(100, 2.0)
    r = indices.running_rms(x, 0.01, window=0.2)  # 20 samples, zero before the record
    np.testing.assert_allclose(r[19:], 2.0, rtol=1e-12)
    np.testing.assert_allclose(r[:19], 2.0 * np.sqrt(np.arange(1, 20) / 20), rtol=1e-12)


def test_load_transfer_by_the_lever_rule():
    """A rigid wheelset under a vertical load W at lateral offset a and a lateral force H at its
    centre: moments about the right contact (y = −b, r_0 below the centre) give
    P_L 2b = W (b + a) + H r_0 (lever rule). The model's resultant of that load is
    Fz = W, Fy = H and Mx = −a W (moment on the rail about the centre)."""
    b, r0 = 0.748, 0.46
    W, a, H = 120e3, 0.05, 30e3
    p_left_lever = (W * (b + a) + H * r0) / (2 * b)
    p_l, p_r = indices.wheel_loads(np.array([W]), np.array([H]), np.array([-a * W]), b, r0)
    assert p_l[0] == pytest.approx(p_left_lever, rel=1e-12)
    assert p_r[0] == pytest.approx(W - p_left_lever, rel=1e-12)
    qp = indices.derailment_quotient(np.array([W]), np.array([H]), np.array([-a * W]), b, r0)
    assert qp[0] == pytest.approx((H / 2) / (W - p_left_lever), rel=1e-12)
    p0 = W / 2
    du = indices.unloading_ratio(np.array([W]), np.array([H]), np.array([-a * W]), b, p0, r0)
    assert du[0] == pytest.approx((p0 - (W - p_left_lever)) / p0, rel=1e-12)
    assert du[0] > 0.15  # a real transfer, not a degenerate case


def test_static_train_has_zero_indices():
    """A car at rest on a level rigid track (the vehicle kernel's own static loads)."""
    from fmus.vehicle.kernel import VehicleModel
    from fmus.vehicle.params import VehicleParams
    from orchestrator.config.study import load_study

    study = load_study(None, {"train.cars": ["trailer"]})
    car = dict(study.train.cars[0])
    model = VehicleModel(VehicleParams(**car), 1e-3)
    zero = np.zeros(12)
    rows = []
    for _ in range(50):
        model.step(zero, zero, zero)
        rows.append(model.wheel_forces()[0].copy())
    forces = np.array(rows).T  # (12, n): Fy, Mx, Fz per wheelset
    ctx = indices.IndexContext.from_study(study)
    hist = {}
    for k in range(4):
        for j, q in enumerate(("Fy", "Mx", "Fz")):
            hist[f"car1.wheelset{k + 1}.{q}"] = forces[3 * k + j]
    names = [n for n in indices.index_catalogue(1) if ".wheelset" in n]
    out = indices.compute_indices(names, hist, ctx)
    for name in names:
        if name.endswith(("Fz_left", "Fz_right")):  # at rest each wheel carries P_0
            np.testing.assert_allclose(out[name], ctx.static_wheel_load[0], rtol=1e-12,
                                       err_msg=name)
        else:
            np.testing.assert_allclose(out[name], 0.0, atol=1e-12, err_msg=name)
    # the static wheel load the indices use is the kernel's
    assert ctx.static_wheel_load[0] == pytest.approx(0.5 * forces[2, 0], rel=1e-12)


def test_catalogue_and_inputs():
    cat = indices.index_catalogue(2)
    assert len(cat) == 2 * (4 * 6 + 3)  # 6 wheelset indices, 3 body indices per car
    assert indices.index_inputs("car2.wheelset3.Q_over_P") == (
        "car2.wheelset3.Fz", "car2.wheelset3.Fy", "car2.wheelset3.Mx")
    assert indices.index_inputs("car1.body.comfort") == ("car1.body.ay", "car1.body.az")
    assert indices.engine_channels(["car1.body.az", "car1.body.sperling_z",
                                    "car1.body.comfort"]) == ["car1.body.az", "car1.body.ay"]
    assert not indices.is_index("car1.body.az") and indices.is_index("car1.body.comfort")


def test_lateral_force_limit_en14363():
    """(ΣY)lim = 10 + P/3 kN with P the static axle load 2 P_0."""
    from orchestrator.config.study import load_study

    study = load_study(None, {"train.cars": ["trailer"]})
    c = study.train.cars[0]
    axle_kn = c["g"] * (c["m_c"] / 4 + c["m_t"] / 2 + c["m_w"]) / 1e3
    (label, value), = indices.index_limits("car1.wheelset2.lateral_force",
                                           indices.IndexContext.from_study(study))
    assert value == pytest.approx(1e3 * (10 + axle_kn / 3), rel=1e-12)
    assert "EN 14363" in label


def test_pdem_writes_indices_with_exceedance(tmp_path):
    """The stored indices follow from the stored wheelset resultant (the track's eccentricity
    couples the vertical irregularity into deck torsion, so Fy and Mx are small but not zero),
    with P_0 from Table 2's trailer and the lever rule's P_{L,R}."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "p.h5"
    chans = ("car1.wheelset1.Fz,car1.wheelset1.Fy,car1.wheelset1.Mx,car1.wheelset1.unloading,"
             "car1.wheelset1.Q_over_P,car1.wheelset1.lateral_force,car1.body.sperling_z,"
             "car1.body.comfort")
    # float64 histories: the indices are checked against the stored loads to round-off
    assert main(["-q", "pdem", "--config", str(cfg), "--points", "16", "--engine", "monolithic",
                 "--workers", "1", "--precision", "64", "--channels", chans,
                 "--out", str(out)]) == 0
    from orchestrator.config.study import load_study

    car = load_study(cfg).train.cars[0]
    p0 = 0.5 * car["g"] * (car["m_c"] / 4 + car["m_t"] / 2 + car["m_w"])
    b, r0 = car["b"], indices.WHEEL_RADIUS_M
    with h5py.File(out, "r") as f:
        prob = f["probabilities"][()]
        fz, fy, mx = (f[f"channels/car1.wheelset1.{q}/samples"][()] for q in ("Fz", "Fy", "Mx"))
        # moments about the right contact: P_L 2b = Fz b − Mx + r0 Fy
        p_left = (fz * b - mx + r0 * fy) / (2 * b)
        p_min = np.minimum(p_left, fz - p_left)
        du = f["channels/car1.wheelset1.unloading/samples"][()]
        np.testing.assert_allclose(du, (p0 - p_min) / p0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f["channels/car1.wheelset1.Q_over_P/samples"][()],
                                   np.abs(fy) / 2 / p_min, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(f["channels/car1.wheelset1.lateral_force/samples"][()],
                                      np.abs(fy))
        assert np.abs(fy).max() > 0 and np.abs(du).max() > 1e-3
        ev = f["channels/car1.wheelset1.unloading/extreme"]
        np.testing.assert_array_equal(ev["maxima"][()], du.max(axis=1))  # one-sided
        np.testing.assert_array_equal(ev["limits"][()], [0.6])
        assert 0.0 <= ev["exceedance"][0] <= 1.0
        assert "pdf" not in f["channels/car1.wheelset1.unloading"]  # indices: no density
        for name, lims in (("car1.body.sperling_z", [2.5, 2.75, 3.0]),
                           ("car1.body.comfort", [1.0, 2.0, 4.0])):
            g = f[f"channels/{name}"]
            x = g["samples"][()]
            assert np.all(np.isfinite(x)) and x.min() >= 0 and np.ptp(x.max(axis=1)) > 0
            np.testing.assert_array_equal(g["extreme/limits"][()], lims)
            np.testing.assert_allclose(g["extreme/exceedance_samples"][()],
                                       [prob @ (x.max(axis=1) > v) for v in lims])


def test_cosim_model_computes_the_indices_like_the_monolithic_one(fmu_dir, tmp_path):
    """The stochastic model computes the indices from either engine's histories; the engines
    agree to 0.2 % of peak (README, ``tests/orchestrator/test_cosim.py``), and so must they."""
    from orchestrator.analysis.plan import StochasticSettings, plan_pdem
    from orchestrator.analysis.model import TrainBridgeFactory
    from orchestrator.config.study import load_study

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    study = load_study(cfg, {"track.irregularity": "all"})
    names = ("car1.body.az", "car1.wheelset1.Q_over_P", "car1.wheelset1.unloading",
             "car1.wheelset2.lateral_force", "car1.body.sperling_y", "car1.body.comfort")
    out = {}
    for engine in ("monolithic", "cosim"):
        plan = plan_pdem(study, out=tmp_path / "unused.h5", n_points=2, engine=engine,
                         settings=StochasticSettings(channels=names, fmu_dir=str(fmu_dir)))
        model = TrainBridgeFactory.from_plan(plan)()
        try:
            out[engine] = model(np.random.default_rng(2).random(model.irregularity_model.n_dim))
        finally:
            model.close()
    for name in names:
        a, b = out["cosim"][name], out["monolithic"][name]
        assert np.abs(a - b).max() <= 2e-3 * np.abs(b).max(), name
