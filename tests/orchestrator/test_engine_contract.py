"""The engine contract of :class:`orchestrator.engines.base.Engine`: one progress unit, a context
manager, unknown options refused, the default ``run_batch``, and callers that never ask an
engine for its name."""

import re
from pathlib import Path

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


def test_no_caller_branches_on_an_engine_name():
    root = Path(__file__).resolve().parents[2] / "orchestrator"
    pattern = re.compile(r"""(name|engine)\s*[!=]=\s*["'](cosim|monolithic)["']""")
    hits = [f"{p.relative_to(root)}:{i}" for p in root.rglob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, hits
