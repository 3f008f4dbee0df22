"""The law of total variance on a discrete measure (orchestrator.analysis.parameters).

References: a two-group example worked by hand below; the identity
``Σ_q P_q (x_q − m)² = Σ_k P_k v_k + Σ_k P_k (m_k − m)²`` checked on random data against the
direct weighted variance (``numpy.cov`` with ``aweights``), to round-off.
"""

from __future__ import annotations

import numpy as np

from orchestrator.analysis.parameters import mixture_moments, variance_split


def test_hand_example():
    # group 0: values 1, 3 (P = 1/4 each); group 1: value 6 twice (P = 1/4 each)
    x = np.array([[1.0], [3.0], [6.0], [6.0]])
    s = variance_split(x, np.full(4, 0.25), np.array([0, 0, 1, 1]))
    # m = 4, Var = (9 + 1 + 4 + 4)/4 = 4.5; E[Var|θ] = ½·1 + ½·0 = 0.5; Var[E|θ] = ½·4 + ½·4 = 4
    assert s["total"][0] == 4.5 and s["irregularity"][0] == 0.5 and s["parameters"][0] == 4.0
    assert np.array_equal(s["group_mean"][:, 0], [2.0, 6.0])


def test_sums_to_the_weighted_variance_to_round_off():
    rng = np.random.default_rng(5)
    n, k = 600, 12
    groups = np.repeat(np.arange(k), n // k)
    p = rng.random(n)
    p /= p.sum()
    x = 3.0 + rng.standard_normal((n, 40)) * 1e-3 + groups[:, None] * 1e-3
    s = variance_split(x, p, groups)
    direct = np.array([np.cov(x[:, j], aweights=p, bias=True) for j in range(x.shape[1])])
    assert np.allclose(s["total"], direct, rtol=1e-9, atol=0)
    assert np.abs(s["irregularity"] + s["parameters"] - s["total"]).max() \
        <= 1e-12 * s["total"].max()


def test_mixture_moments():
    # two equally likely Gaussians N(0, 1) and N(2, 9): mean 1, Var = 5 + 1 = 6
    m = mixture_moments(np.array([[0.0], [2.0]]), np.array([[1.0], [9.0]]), np.array([1, 1]))
    assert m["mean"][0] == 1.0 and m["irregularity"][0] == 5.0 and m["parameters"][0] == 1.0
    assert m["total"][0] == 6.0
