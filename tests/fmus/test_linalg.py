"""The NumPy-only linear algebra of the FMU kernels (``fmus.linalg``) against independent answers."""

import math

import numpy as np
import pytest
import scipy.linalg

from fmus.bridge.beam import assemble_span
from fmus.bridge.kernel import BridgeParams
from fmus.linalg import block_diag, eigh_generalized


def test_two_mass_chain_matches_the_closed_form():
    # Masses m1, m2 on springs k1 (ground–m1) and k2 (m1–m2): det(K − λM) = 0 is the quadratic
    # m1 m2 λ² − (m1 k2 + m2 (k1 + k2)) λ + k1 k2 = 0 (expand the 2×2 determinant).
    m1, m2, k1, k2 = 3.0, 1.5, 2.0e4, 5.0e3
    K = np.array([[k1 + k2, -k2], [-k2, k2]])
    M = np.diag([m1, m2])
    a, b, c = m1 * m2, -(m1 * k2 + m2 * (k1 + k2)), k1 * k2
    disc = math.sqrt(b * b - 4 * a * c)
    exact = np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])
    lam, phi = eigh_generalized(K, M)
    np.testing.assert_allclose(lam, exact, rtol=1e-14)
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(2), atol=1e-14)
    np.testing.assert_allclose(phi.T @ K @ phi, np.diag(exact), rtol=1e-13, atol=1e-10)


def test_random_pencil_matches_lapack_sygvd():
    # Second method: SciPy's eigh (LAPACK dsygvd) on a well-conditioned random pencil.
    rng = np.random.default_rng(7)
    a = rng.standard_normal((12, 12))
    b = rng.standard_normal((12, 12))
    K, M = a @ a.T, b @ b.T + 12 * np.eye(12)
    lam, phi = eigh_generalized(K, M)
    ref_lam, ref_phi = scipy.linalg.eigh(K, M)
    np.testing.assert_allclose(lam, ref_lam, rtol=1e-12)
    # vectors up to sign: |φ_iᵀ M φ_ref,i| = 1 for simple eigenvalues
    np.testing.assert_allclose(np.abs(np.sum(phi * (M @ ref_phi), axis=0)), 1.0, rtol=1e-11)


def test_bridge_span_eigenvalues_are_their_rayleigh_quotients():
    # The span's pencil is stiff (‖K‖₂ ≈ 3.5e13, low ω² ≈ 1.6e3): each computed eigenvalue must
    # equal the Rayleigh quotient φᵀKφ / φᵀMφ of its own vector, evaluated in extended precision
    # (x86 80-bit long double), to the accuracy a backward-stable solver promises, not to a fixed
    # rtol. A backward-stable generalized symmetric solver returns (λ, φ) with a residual
    # ‖Kφ − λMφ‖ ≤ p(n)·ε·(‖K‖ + |λ|‖M‖)·‖φ‖ (LAPACK Users' Guide, 3rd ed., §4.10), so
    # |RQ(φ) − λ| = |φᵀr| / φᵀMφ ≤ n·ε·κ·|λ| with the eigenvalue's condition number
    #   κ = (‖K‖₂ + |λ|‖M‖₂)·‖φ‖² / (|λ|·φᵀMφ)
    # (p(n) = n). For the first bending mode κ ≈ 6e5, so its bound is 1.7e-8 relative; the
    # discrepancies measured are 2e-3 to 0.26 of each bound on OpenBLAS 0.3.31 (a fixed rtol of
    # 1e-10 failed there at 1.57e-10, and LAPACK's dsygvd had missed it by 3.7e-10 before).
    assert np.finfo(np.longdouble).eps < 1e-18, "needs an extended-precision long double"
    span = assemble_span(BridgeParams().section(), 32.0, 20)
    lam, phi = eigh_generalized(span.K, span.M)
    lam, phi = lam[:25], phi[:, :25]
    v = phi.astype(np.longdouble)
    k, m = span.K.astype(np.longdouble), span.M.astype(np.longdouble)
    quotient = np.einsum("ik,ij,jk->k", v, k, v) / np.einsum("ik,ij,jk->k", v, m, v)
    n = span.K.shape[0]
    kappa = ((np.linalg.norm(span.K, 2) + lam * np.linalg.norm(span.M, 2))
             * np.sum(phi * phi, axis=0) / (lam * np.einsum("ik,ij,jk->k", phi, span.M, phi)))
    bound = n * np.finfo(float).eps * kappa * lam
    error = np.abs(lam - quotient.astype(float))
    assert np.all(error <= bound), (error / bound).max()


def test_not_positive_definite_mass_is_refused():
    with pytest.raises(np.linalg.LinAlgError):
        eigh_generalized(np.eye(2), np.diag([1.0, -1.0]))


def test_block_diag_matches_scipy_and_keeps_shapes():
    blocks = [np.arange(4.0).reshape(2, 2), np.array([[5.0]]), np.arange(6.0).reshape(2, 3)]
    np.testing.assert_array_equal(block_diag(*blocks), scipy.linalg.block_diag(*blocks))
    with pytest.raises(ValueError, match="block 0"):
        block_diag(np.zeros((2, 2, 2)))


def test_solve_spd_lapack_and_numpy_paths_agree():
    """The bridge's per-step solve: SciPy's dposv (when present) and NumPy's solve (a host
    without SciPy) give the same solution to round-off, and both refuse a bad matrix."""
    from fmus.linalg import solve_spd

    rng = np.random.default_rng(3)
    a = rng.standard_normal((48, 48))
    spd = a @ a.T + 48 * np.eye(48)
    rhs = rng.standard_normal((48, 3))
    fast = solve_spd(spd, rhs, "test")
    plain = solve_spd(spd, rhs, "test", lapack=False)
    np.testing.assert_allclose(spd @ plain, rhs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast, plain, rtol=1e-12, atol=1e-14)
    with pytest.raises(np.linalg.LinAlgError, match="test"):
        solve_spd(np.zeros((3, 3)), np.ones(3), "test", lapack=False)
    with pytest.raises(np.linalg.LinAlgError, match="test"):
        solve_spd(-np.eye(3), np.ones(3), "test")
