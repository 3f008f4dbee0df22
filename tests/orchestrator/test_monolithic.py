"""The monolithic engine against references it does not compute itself."""

import numpy as np
import pytest

from fmus.bridge.kernel import BridgeKernel, BridgeParams
from fmus.vehicle.kernel import VehicleModel
from fmus.vehicle.matrices import DOF_NAMES
from fmus.vehicle.params import VehicleParams
from orchestrator.coupling.layout import time_grid, train_layout
from orchestrator.engines.monolithic import MonolithicEngine
from orchestrator.config.study import load_study
from track.irregularity import TrackIrregularity


def short_study(**overrides):
    """One tractor at 240 km/h over the bridge (a few thousand steps)."""
    base = {
        "train.cars": ["tractor"],
        "run.tail": 0.3,
        "output.channels": ["bridge.span*.mid.*", "car1.body.*", "car1.wheelset*.*"],
    }
    base.update(overrides)
    return load_study(None, base)


class HarmonicRail(TrackIrregularity):
    """A vertical rail profile r(x) = A cos(Ωx + φ) everywhere (no modulation), exact derivatives."""

    def __init__(self, amplitude=1e-3, wavelength=20.0, phase=0.3):
        self.a, self.k, self.p = amplitude, 2 * np.pi / wavelength, phase

    def evaluate(self, x):
        x = np.asarray(x, dtype=float)
        arg = self.k * x + self.p
        zeros = np.zeros((2,) + x.shape)
        r = np.concatenate([zeros, (self.a * np.cos(arg))[None]])
        r1 = np.concatenate([zeros, (-self.a * self.k * np.sin(arg))[None]])
        r2 = np.concatenate([zeros, (-self.a * self.k**2 * np.cos(arg))[None]])
        return r, r1, r2


def test_rigid_bridge_gives_the_vehicle_alone_on_the_rail():
    """A bridge 10⁶ times stiffer does not move: the car must respond as the vehicle kernel alone.

    Reference: ``VehicleModel`` stepped directly with the wheelset motion = rail profile (its own
    Newmark path; no bridge, no Schur elimination).
    """
    study = short_study(**{"bridge.EI_y": 377.4e15, "bridge.EI_z": 2963.8e15,
                           "bridge.GI_t": 289.8e15})
    engine = MonolithicEngine(study)
    rail = HarmonicRail()
    res = engine.run(rail)

    params = VehicleParams(**dict(study.train.cars[0]))
    layout = train_layout(study.train.cars)
    grid = time_grid(study, layout)
    x = layout.contact_positions(grid.front_positions)  # (n_instants, 4)
    r, r1, r2 = rail.evaluate(x)
    v = grid.speed
    car = VehicleModel(params, grid.h)

    def wheel_motion(n):
        u = np.zeros((4, 3))
        vel, acc = np.zeros((4, 3)), np.zeros((4, 3))
        u[:, 2], vel[:, 2], acc[:, 2] = r[2, n], v * r1[2, n], v * v * r2[2, n]
        return u.reshape(-1), vel.reshape(-1), acc.reshape(-1)

    car.reset(*wheel_motion(0))
    body_az = [car.acceleration[DOF_NAMES.index("body.z")]]
    fz = [car.wheel_forces()[0][2]]
    for n in range(1, grid.n_instants):
        car.step(*wheel_motion(n))
        body_az.append(car.acceleration[DOF_NAMES.index("body.z")])
        fz.append(car.wheel_forces()[0][2])
    body_az, fz = np.array(body_az), np.array(fz)
    peak = np.abs(body_az).max()
    assert peak > 0.01  # the rail excites the car
    np.testing.assert_allclose(res.channels["car1.body.az"], body_az, atol=1e-4 * peak)
    dyn = fz - fz[0]
    np.testing.assert_allclose(res.channels["car1.wheelset1.Fz"] - fz[0], dyn,
                               atol=1e-3 * np.abs(dyn).max())


def test_smooth_rail_deflection_against_moving_forces():
    """Smooth rail: the mid-span deflection differs from a moving-force run (the same static axle
    loads ``g(M_c/4 + M_t/2 + m_w)`` crossing the bridge kernel, no vehicle) only by the
    vehicle–bridge interaction, a few per cent for a 32 m span at 240 km/h (Yang, Yau & Wu,
    *Vehicle–Bridge Interaction Dynamics*, 2004, ch. 2: the moving-force model is accurate for
    the deflection when the vehicle-to-bridge mass ratio is small)."""
    study = load_study(None, {"run.tail": 0.5,
                              "output.channels": ["bridge.span1.mid.z", "bridge.span2.mid.z"]})
    res = MonolithicEngine(study).run(None)

    layout = train_layout(study.train.cars)
    grid = time_grid(study, layout)
    cars = [VehicleParams(**dict(c)) for c in study.train.cars]
    loads = np.repeat([c.g * (c.m_c / 4 + c.m_t / 2 + c.m_w) for c in cars], 4)
    bridge = BridgeKernel(BridgeParams(**study.bridge.fmu_parameters()), layout.n_contacts, grid.h)
    positions = layout.contact_positions(grid.front_positions)
    zero = np.zeros(layout.n_contacts)
    z = [0.0]
    for n in range(1, grid.n_instants):
        bridge.set_contacts(positions[n])
        bridge.step(zero, zero, loads, zero, zero)
        z.append(bridge.monitors()[0, 0])
    z = np.array(z)
    peak_mf = np.abs(z).max()
    peak = np.abs(res.channels["bridge.span1.mid.z"]).max()
    # Measured on this, the 8-car default case: peaks 1.0446 mm (vehicles) against 1.0463 mm
    # (moving forces), −0.17 %; histories within 2.4 % of the peak. Tolerances 0.5 % (margin 2.9)
    # and 3 % (margin 1.25): a vehicle–bridge interaction of a few per cent is expected, a
    # static-load error of 1 % (one mass or g wrong) shifts the whole history by 1 % and fails.
    assert abs(peak - peak_mf) / peak_mf < 0.005
    # the histories follow each other: the train's load pattern is the same
    assert np.abs(res.channels["bridge.span1.mid.z"] - z).max() < 0.03 * peak_mf


def test_batch_equals_single_runs():
    study = short_study(**{"track.irregularity": "vertical"})
    from orchestrator.coupling.interface import irregularity_model

    model = irregularity_model(study)
    rng = np.random.default_rng(3)
    samples = [model.sample(rng.random(model.n_dim)) for _ in range(3)]
    engine = MonolithicEngine(study, batch_size=2)  # two batches: 2 + 1
    batch = engine.run_batch(samples + [None])
    for j, sample in enumerate(samples + [None]):
        single = engine.run(sample)
        for name in ("bridge.span1.mid.az", "car1.body.az", "car1.wheelset2.Fz"):
            np.testing.assert_allclose(batch[name][j], single.channels[name], rtol=1e-10,
                                       atol=1e-9 * np.abs(single.channels[name]).max())  # BLAS summation order differs with the batch width


def test_unknown_channel_is_rejected_by_name():
    engine = MonolithicEngine(short_study())
    with pytest.raises(ValueError, match="car9.body.az"):
        engine.run_batch([None], channels=["car9.body.az"])
