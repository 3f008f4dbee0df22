"""The engine contract of :class:`orchestrator.engines.base.Engine`: one progress unit, a context
manager, unknown options refused, the default ``run_batch``, and callers that ask the engine in
use for its declarations (an engine under an unknown name, with the declarations the test sets,
is run and refused as they say)."""

import numpy as np
import pytest

from orchestrator.config.study import load_study
from orchestrator.coupling.interface import irregularity_model
from orchestrator.coupling.layout import time_grid
from orchestrator.engines.base import Engine
from orchestrator.engines.monolithic import MonolithicEngine
from orchestrator.engines.registry import ENGINES, engine_class, make_engine

#: One trailer over one short span, a fraction of a second (about 400 steps of 2 ms).
TINY = {"train.cars": ["trailer"], "bridge.n_spans": 1, "bridge.n_elements": 10,
        "track.wavelength_min": 5.0, "track.n_components": 10, "run.dt": 0.002,
        "run.run_in": 0.0, "run.tail": 0.2, "track.irregularity": "vertical",
        "track.wavenumbers": 1,  # the 4 Θ points below are more than its 2 N + 1 = 3
        "output.channels": ["bridge.span1.mid.*", "car1.body.az", "car1.wheelset1.Fz"]}


class OneByOne(Engine):
    """An engine without a batch path of its own: each run is one monolithic run, so the base
    class's ``run_batch`` (sample by sample) is what is tested against the batched integration."""

    name = "one-by-one"

    def __init__(self, study):
        self.inner = MonolithicEngine(study, batch_size=1)
        self.closed = 0

    @classmethod
    def coupling_label(cls, study):
        return "monolithic"

    @classmethod
    def step_seconds(cls, study):
        return MonolithicEngine.step_seconds(study)

    def run(self, irregularity=None, progress=None):
        return self.inner.run(irregularity, progress=progress)

    def close(self):
        self.closed += 1


def _samples(study, n):
    model = irregularity_model(study)
    rng = np.random.default_rng(11)
    return [model.sample(rng.random(model.n_dim)) for _ in range(n)]


def test_progress_counts_sample_steps_in_run_and_in_run_batch():
    study = load_study(overrides=TINY)
    n_steps = time_grid(study).n_steps
    engine = MonolithicEngine(study, batch_size=2)
    seen = []
    engine.run(None, progress=seen.append)
    assert seen[-1] == n_steps and seen == sorted(seen)
    seen.clear()
    engine.run_batch(_samples(study, 3), progress=seen.append)  # batches of 2 + 1
    assert seen[-1] == 3 * n_steps and seen == sorted(seen)
    assert 2 * n_steps in seen  # the first batch ends at two samples' steps


def test_default_run_batch_equals_the_batched_integration():
    """Base-class ``run_batch`` (one ``run`` per sample) against the monolithic engine's own
    batched integration of the same samples (tolerance: BLAS summation order with the batch
    width, as in test_monolithic.py)."""
    study = load_study(overrides=TINY)
    samples = _samples(study, 3) + [None]
    seen = []
    with OneByOne(study) as engine:
        one = engine.run_batch(samples, progress=seen.append)
    assert engine.closed == 1  # the context manager closed it
    assert seen[-1] == len(samples) * time_grid(study).n_steps and seen == sorted(seen)
    batched = MonolithicEngine(study, batch_size=4).run_batch(samples)
    assert set(one) == set(batched)
    for name, values in batched.items():
        np.testing.assert_allclose(one[name], values, rtol=1e-10,
                                   atol=1e-9 * np.abs(values).max())


def test_unknown_options_are_refused_by_name():
    study = load_study(overrides=TINY)
    with pytest.raises(ValueError, match="'fmu_dir'.*batch_size, chunk_steps"):
        make_engine(study, "monolithic", fmu_dir="somewhere")
    with pytest.raises(TypeError):
        MonolithicEngine(study, fmu_dir="somewhere")


def test_every_registered_engine_declares_the_contract():
    study = load_study(overrides=TINY)
    for name in ENGINES:
        cls = engine_class(name)
        assert issubclass(cls, Engine) and cls.name == name
        assert cls.step_seconds(study) > 0
        assert isinstance(cls.coupling_label(study), str)
    assert engine_class("cosim").coupling_label(study) == study.coupling.name


class Renamed(OneByOne):
    """The monolithic equations under a name no caller knows, with declarations the test sets:
    what a caller does with an engine must follow from its declarations, never from its name."""

    name = "renamed"
    linear_in_irregularity = False


@pytest.fixture
def renamed(monkeypatch):
    monkeypatch.setitem(ENGINES, Renamed.name, f"{__name__}:Renamed")
    monkeypatch.setattr(Renamed, "linear_in_irregularity", False)
    monkeypatch.setattr(Renamed, "supports_batch", False)
    return Renamed


def test_callers_ask_the_engine_in_use_for_its_declarations(renamed, tmp_path, monkeypatch):
    """The Gaussian closure asks the engine in use whether it is linear; the batch rule asks
    whether it integrates samples together; PEM asks the engine it declares (PEM_ENGINE); a
    study on an unknown name runs and records that name and its coupling label."""
    from orchestrator.analysis import pem
    from orchestrator.analysis.plan import StochasticSettings, plan_pdem
    from orchestrator.analysis.stochastic import run_pdem
    from orchestrator.errors import StudyError

    study = load_study(overrides=TINY)
    channels = StochasticSettings(channels=("car1.body.az",))
    gaussian = StochasticSettings(channels=("car1.body.az",), extreme="gaussian")
    with pytest.raises(StudyError, match="renamed engine does not declare") as err:
        plan_pdem(study, out=tmp_path / "a.h5", n_points=4, engine="renamed", settings=gaussian)
    assert err.value.setting == "extreme"
    monkeypatch.setattr(renamed, "linear_in_irregularity", True)
    plan = plan_pdem(study, out=tmp_path / "a.h5", n_points=4, engine="renamed",
                     settings=gaussian)
    assert plan.settings.extreme == "gaussian" and plan.batch_size(40, 1) == 1
    monkeypatch.setattr(renamed, "supports_batch", True)
    assert plan.batch_size(40, 1) == 40

    monkeypatch.setattr(pem, "PEM_ENGINE", "renamed")
    monkeypatch.setattr(renamed, "linear_in_irregularity", False)
    assert pem.pem_refusal(study)[0] == "engine"
    monkeypatch.setattr(renamed, "linear_in_irregularity", True)
    assert pem.pem_refusal(study) is None

    out = run_pdem(study, out=tmp_path / "r.h5", n_points=4, engine="renamed",
                   settings=channels, progress=False)
    import h5py

    with h5py.File(out.path, "r") as f:
        assert f.attrs["engine"] == "renamed" and f.attrs["coupling"] == "monolithic"
        assert f["done"][()].all()


def test_the_cosim_system_declares_what_the_algorithms_use():
    """Every member of the coupling contract is on ``CosimSystem`` with the contract's
    parameters, and every member the algorithms call on their system is in the contract (a
    recording system stands in and runs one step of each algorithm from the contract alone)."""
    import inspect

    from orchestrator.coupling.algorithms import ALGORITHMS
    from orchestrator.coupling.system import CoupledSystem
    from orchestrator.engines.cosim import CosimSystem

    members = [m for m in dir(CoupledSystem) if not m.startswith("_")]
    for name in members:
        want = getattr(CoupledSystem, name)
        if callable(want):
            have = getattr(CosimSystem, name)
            assert list(inspect.signature(have).parameters) == \
                list(inspect.signature(want).parameters), name
    declared = set(members) | set(CoupledSystem.__annotations__)

    class Recording:
        """Answers every contract member with a neutral value; anything else fails."""

        def __init__(self, nw):
            self.n_wheelsets, self.used = nw, set()
            self.deck_motion = np.zeros((9, nw))

        def __getattr__(self, name):
            assert name in declared, f"the algorithms use {name!r}, which the contract lacks"
            self.used.add(name)
            if name == "vehicle_positions":
                return lambda: np.zeros(self.n_wheelsets)
            if name == "save_states":
                return lambda: []
            return lambda *args, **kwargs: None

    grid = time_grid(load_study(overrides=TINY))

    class Interface:
        motion = loads = None
        positions = np.zeros((grid.n_instants, 4))

    Interface.grid = grid

    for name, cls in ALGORITHMS.items():
        system = Recording(4)
        system.board = None
        algorithm = cls(system, Interface())
        algorithm._step_impl(0)
        assert system.used, name
