"""The compiled GPDEE stepper (pdem/tvd.c) against the NumPy stepper, which it replaces.

The two perform the same operations in the same order on every row, the compiled one on each
row's support only (cells below 1e-30 of the initial peak at its edges set to zero), so the
densities must agree to round-off of their peak, for every limiter, with sub-stepping, with
mass leaving the grid, and on a recorded channel of the default study.
"""

import numpy as np
import pytest

from pdem import gpdee, kernel
from pdem.gpdee import LIMITERS, solve

needs_compiler = pytest.mark.skipif(kernel.tvd_kernel() is None,
                                    reason=f"no compiled stepper: {kernel.kernel_problem()}")


def _harmonics(n=41, dt=2e-3, t_end=1.5, seed=3):
    """Responses with several frequencies and random phases: rates of both signs, points that
    cross each other, a few sub-steps per analysis step on the default grid."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    om = rng.uniform(4.0, 40.0, size=(n, 3))
    ph = rng.uniform(0, 2 * np.pi, size=(n, 3))
    amp = rng.uniform(0.2, 1.0, size=(n, 3))
    arg = om[:, :, None] * t + ph[:, :, None]
    x = np.einsum("nk,nkt->nt", amp, np.sin(arg))
    a = np.einsum("nk,nkt->nt", amp * om, np.cos(arg))
    p = rng.uniform(0.5, 1.5, n)
    return x, a, t, p / p.sum()


def _assert_same(c, ref):
    scale = np.abs(ref.pdf).max()
    np.testing.assert_array_equal(c.grid, ref.grid)
    np.testing.assert_array_equal(c.substeps, ref.substeps)
    np.testing.assert_allclose(c.pdf, ref.pdf, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(c.absorbed, ref.absorbed, rtol=0, atol=1e-13)
    np.testing.assert_allclose(c.mean, ref.mean, rtol=0, atol=1e-12 * np.abs(ref.grid).max())
    # the variance, not the std: both come from E[x²] − mean², whose round-off the square root
    # magnifies where the spread is nil (a density still in one cell)
    np.testing.assert_allclose(c.std**2, ref.std**2, rtol=0,
                               atol=1e-12 * np.abs(ref.grid).max() ** 2)


@needs_compiler
@pytest.mark.parametrize("limiter", sorted(LIMITERS))
def test_compiled_stepper_equals_numpy_for_every_limiter(limiter):
    x, a, t, p = _harmonics()
    ref = solve(x, a, t, p, limiter=limiter, n_grid=161, kernel="numpy")
    assert ref.substeps.max() > 1  # the sub-stepping is exercised
    _assert_same(solve(x, a, t, p, limiter=limiter, n_grid=161, kernel="c"), ref)


@needs_compiler
def test_compiled_stepper_equals_numpy_in_chunks_and_with_mass_leaving_the_grid():
    x, a, t, p = _harmonics(n=23)
    grid = np.linspace(-0.8, 1.2, 121)  # narrower than the responses: mass leaves both ends
    ref = solve(x, a, t, p, grid=grid, kernel="numpy", max_memory_bytes=5 * 8 * 16 * 125)
    assert ref.absorbed[-1] > 0.05
    _assert_same(solve(x, a, t, p, grid=grid, kernel="c", max_memory_bytes=5 * 8 * 16 * 125),
                 ref)


@needs_compiler
def test_compiled_stepper_equals_numpy_on_a_recorded_channel(tmp_path):
    """The deck acceleration at mid-span of eight of the default study's random-function
    points (monolithic engine), its first 2000 steps: the real signal, with content to
    100 Hz and up to 10 sub-steps per step."""
    from orchestrator.analysis.plan import plan_pdem
    from orchestrator.config.study import load_study
    from orchestrator.engines.registry import make_engine

    study = load_study()
    plan = plan_pdem(study, out=tmp_path / "p.h5", engine="monolithic")
    engine = make_engine(study, "monolithic")
    samples = [plan.irregularity_model.sample(plan.points[q]) for q in range(0, 301, 40)]
    x = engine.run_batch(samples, channels=["bridge.span1.mid.az"])[
        "bridge.span1.mid.az"][:, :2000]
    t = plan.grid.times[:2000]
    p = np.full(x.shape[0], 1.0 / x.shape[0])
    a = np.gradient(x, t[1] - t[0], axis=1)
    ref = solve(x, a, t, p, kernel="numpy")
    assert ref.substeps.max() >= 5
    _assert_same(solve(x, a, t, p, kernel="c"), ref)


@needs_compiler
def test_compiled_stepper_reports_a_courant_number_above_one():
    x, a, t, p = _harmonics(n=5)
    state = np.zeros((5, 165))
    state[:, 82] = 1.0
    pdf = np.zeros((t.size, 161))
    n_sub = np.ones(t.size - 1, dtype=np.int64)  # no sub-stepping: Courant numbers above 1
    with pytest.raises(RuntimeError, match=r"Courant number .* > 1 at step 0 \(t = 0 s\)"):
        gpdee._advance_compiled(kernel.tvd_kernel(), state, a, n_sub, np.diff(t), 1e-4, p,
                                "superbee", pdf, t)


def test_without_a_compiler_auto_falls_back_and_c_says_why(monkeypatch):
    monkeypatch.setattr(kernel, "_loaded", (None, "no C compiler (cc, gcc or clang) on PATH"))
    x, a, t, p = _harmonics(n=7, t_end=0.3)
    ref = solve(x, a, t, p, kernel="numpy")
    fallback = solve(x, a, t, p, kernel="auto")
    np.testing.assert_array_equal(fallback.pdf, ref.pdf)
    with pytest.raises(RuntimeError, match="not available: no C compiler"):
        solve(x, a, t, p, kernel="c")
    with pytest.raises(ValueError, match="kernel must be"):
        solve(x, a, t, p, kernel="fortran")
