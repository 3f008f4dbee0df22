"""Contract tests for the point sets, and the GP set's known properties."""

import numpy as np
import pytest

from pdem.points import (
    POINT_SETS,
    first_primes,
    gf_points,
    gp_points,
    mc_block,
    mc_points,
    point_set,
    rank_rearrange,
    sobol_points,
    voronoi_probabilities,
)

FAST_OPTIONS = {"gf": {"n_cloud": 20_000}}


def _weighted_ks(x, p):
    """Largest |F_w(t) − t| over t of the probability-weighted empirical CDF of ``x``."""
    order = np.argsort(x)
    xs, cdf = x[order], np.cumsum(p[order])
    return max(np.max(np.abs(cdf - xs)), np.max(np.abs(cdf - p[order] - xs)))


@pytest.mark.parametrize("name", sorted(POINT_SETS))
class TestPointSetContract:
    n, d = 128, 6

    def _make(self, name, seed=7):
        return point_set(name, self.n, self.d, rng=seed, **FAST_OPTIONS.get(name, {}))

    def test_shape_range_probabilities(self, name):
        x, p = self._make(name)
        assert x.shape == (self.n, self.d) and p.shape == (self.n,)
        assert np.all(x >= 0) and np.all(x < 1)
        assert np.all(p > 0) and p.sum() == pytest.approx(1.0, abs=1e-12)

    def test_reproducible_with_the_same_seed(self, name):
        a, pa = self._make(name, seed=3)
        b, pb = self._make(name, seed=3)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(pa, pb)

    def test_marginals_are_uniform(self, name):
        x, p = self._make(name)
        # Kolmogorov–Smirnov bound at α = 1e-3 / d (Bonferroni over the columns):
        # D_crit ≈ √(−ln(α/2) / (2n)); quasi-random sets sit far below it.
        alpha = 1e-3 / self.d
        d_crit = np.sqrt(-np.log(alpha / 2) / (2 * self.n))
        for col in range(self.d):
            assert _weighted_ks(x[:, col], p) < d_crit, col


def test_seeded_sets_change_with_the_seed():
    for fn in (sobol_points, mc_points):
        assert not np.array_equal(fn(64, 3, rng=1)[0], fn(64, 3, rng=2)[0])


def test_gp_equals_openturns_haselgrove_from_its_initial_state():
    ot = pytest.importorskip("openturns")
    x, _ = gp_points(300, 100)
    # OpenTURNS starts at q = 1 (its initial seed is 1): the first row is frac(√p_i).
    ref = np.array(ot.HaselgroveSequence(100).generate(300))
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-12)


def test_gp_formula_and_primes():
    np.testing.assert_array_equal(first_primes(10), [2, 3, 5, 7, 11, 13, 17, 19, 23, 29])
    x, p = gp_points(5, 3)
    q = np.arange(1, 6)[:, None]
    np.testing.assert_allclose(x, np.mod(q * np.sqrt([2.0, 3.0, 5.0]), 1.0), atol=1e-14)
    np.testing.assert_allclose(p, 0.2)


def test_gp_set_known_correlation_weakness():
    # docs/pdem.md: at n = 300 in 100 dimensions, primes 61 and 449 give |corr| ≈ 0.86.
    x, _ = gp_points(300, 100)
    primes = list(first_primes(100))
    i, j = primes.index(61), primes.index(449)
    r = np.corrcoef(x[:, i], x[:, j])[0, 1]
    assert r == pytest.approx(-0.8634, abs=1e-3)
    c = np.abs(np.corrcoef(x.T))
    np.fill_diagonal(c, 0.0)
    assert c.max() == pytest.approx(abs(r), abs=1e-12)  # the worst pair of the set
    # Rank rearrangement keeps the ordering, hence the weakness.
    xr = rank_rearrange(x)
    assert abs(np.corrcoef(xr[:, i], xr[:, j])[0, 1]) > 0.8
    # Measured worst pairs at n = 300, d = 100 (seed 0): scrambled Sobol 0.40 (itself
    # above independent sampling, MC 0.21), both far from the GP set's 0.86.
    for other in (sobol_points(300, 100, rng=0)[0], mc_points(300, 100, rng=0)[0]):
        co = np.abs(np.corrcoef(other.T))
        np.fill_diagonal(co, 0.0)
        assert co.max() < abs(r) - 0.3


def test_rank_rearrange_gives_centred_ranks():
    x = np.array([[0.9, 0.1], [0.2, 0.5], [0.4, 0.3]])
    np.testing.assert_allclose(rank_rearrange(x), [[5 / 6, 1 / 6], [1 / 6, 5 / 6], [0.5, 0.5]])


def test_mc_blocks_do_not_depend_on_the_number_of_workers():
    seed, d = 42, 5
    whole, _ = mc_points(200, d, rng=seed, block_size=64)
    blocks = np.concatenate([mc_block(seed, b, d, block_size=64) for b in range(4)])
    np.testing.assert_array_equal(whole, blocks[:200])
    np.testing.assert_array_equal(mc_points(100, d, rng=seed, block_size=64)[0], whole[:100])
    ss = np.random.SeedSequence(seed)
    np.testing.assert_array_equal(mc_block(ss, 2, d, 64), mc_block(ss, 2, d, 64))


def test_voronoi_probabilities_of_a_symmetric_pair():
    x = np.array([[0.25, 0.5], [0.75, 0.5]])
    p = voronoi_probabilities(x, n_cloud=40_000, rng=0)
    # Exact: each half of the square; binomial standard error 0.0025.
    np.testing.assert_allclose(p, [0.5, 0.5], atol=0.01)


def test_gf_rearrangement_lowers_the_marginal_discrepancy():
    n, d = 64, 4
    base = sobol_points(n, d, rng=9)[0]
    p_base = voronoi_probabilities(base, 20_000, rng=9)
    x, p = gf_points(n, d, rng=9, n_cloud=20_000)
    before = max(_weighted_ks(base[:, k], p_base) for k in range(d))
    after = max(_weighted_ks(x[:, k], p) for k in range(d))
    assert after < before


def test_unknown_point_set_is_rejected():
    with pytest.raises(ValueError, match="point set"):
        point_set("halton", 4, 2)
    with pytest.raises(ValueError, match="n must"):
        gp_points(0, 2)
