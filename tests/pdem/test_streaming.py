"""Running statistics (pdem.streaming) against direct NumPy computations on the whole set.

References computed independently here: the two-pass weighted moments ``Σ p x`` and
``sqrt(Σ p (x − m)²)`` of all samples at once, and ``numpy.histogram`` of all values on the
accumulator's final edges. Samples arrive in several random orders, and one run is stopped
half-way and continued from its saved state.
"""

from __future__ import annotations

import numpy as np
import pytest

from pdem.streaming import AlignedHistogram, WeightedMoments


def _samples(n=300, n_steps=64, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n_steps)
    # a drifting response: mean 50 times the spread, the case that ruins sum-of-squares formulas
    x = 50.0 + np.sin(7 * t) + rng.standard_normal((n, n_steps)) * (0.5 + t)
    p = rng.random(n) + 0.1
    return x, p / p.sum()


def test_weighted_moments_equal_two_pass_in_any_order_and_after_resume():
    x, p = _samples()
    mean = p @ x
    std = np.sqrt(p @ (x - mean) ** 2)
    rng = np.random.default_rng(1)
    for _ in range(3):
        order = rng.permutation(len(p))
        acc = WeightedMoments(x.shape[1])
        for q in order[:150]:
            acc.add(x[q], p[q])
        acc = WeightedMoments.from_state(acc.state())  # resumed from the saved state
        for q in order[150:]:
            acc.add(x[q], p[q])
        assert acc.count == len(p) and acc.weight == pytest.approx(1.0, abs=1e-13)
        np.testing.assert_allclose(acc.mean, mean, rtol=1e-13)
        np.testing.assert_allclose(acc.std(), std, rtol=1e-10)


def test_weighted_moments_reject_bad_input():
    acc = WeightedMoments(4)
    with pytest.raises(ValueError, match="shape"):
        acc.add(np.zeros(3), 0.5)
    with pytest.raises(ValueError, match="positive"):
        acc.add(np.zeros(4), 0.0)


def test_histogram_counts_equal_numpy_on_its_edges_whatever_the_order():
    x, _ = _samples(n=500, n_steps=40, seed=2)
    x[123, 5] = -80.0  # one far value forces a coarser grid late in some orders
    states = []
    rng = np.random.default_rng(3)
    for r in range(4):
        order = rng.permutation(x.shape[0])
        acc = AlignedHistogram(x.shape[1], 101)
        for i, q in enumerate(order):
            acc.add(x[q])
            if i == 250:
                acc = AlignedHistogram.from_state(acc.state())
        states.append(acc)
    first = states[0]
    for other in states[1:]:  # integer counts on one grid: bit-identical in any order
        assert other.k == first.k and other.j0 == first.j0
        np.testing.assert_array_equal(other.counts, first.counts)
    edges = first.edges()
    assert edges[0] <= x.min() and x.max() < edges[-1]
    # the smallest power-of-two width: at half the width the values would not fit in 101 bins
    half = first.width / 2
    assert np.floor(x.max() / half) - np.floor(x.min() / half) >= 101
    for k in range(x.shape[1]):
        ref, _ = np.histogram(x[:, k], bins=edges)
        np.testing.assert_array_equal(first.counts[k], ref)
    dens = first.density()
    np.testing.assert_allclose(dens.sum(axis=1) * first.width, 1.0, rtol=1e-14)


def test_histogram_starts_from_an_all_zero_sample():
    acc = AlignedHistogram(3, 11)
    acc.add(np.zeros(3))
    acc.add(np.array([0.0, 1.0, -2.0]))
    edges = acc.edges()
    ref = [np.histogram([0.0, v], bins=edges)[0] for v in (0.0, 1.0, -2.0)]
    np.testing.assert_array_equal(acc.counts, ref)
    with pytest.raises(ValueError, match="finite"):
        acc.add(np.array([0.0, np.nan, 1.0]))
