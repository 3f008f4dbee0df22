"""The dense linear algebra of the kernels that NumPy does not offer directly, in NumPy alone.

The FMUs bundle the kernels (``fmus/build.py``) and run in whatever Python the FMI host brings, so
everything they import at instantiation and in a step is NumPy: a host needs NumPy and nothing
else. SciPy stays where it earns its place, outside the FMUs (point sets, spectra, signal filters).
One exception is a speed-up, not a need: :func:`solve_spd`, on the bridge's per-step path, takes
LAPACK's Cholesky solve from SciPy when the host has it (about half the time of NumPy's LU solve
at the bridge's 48 contact rows) and NumPy's solve otherwise; the two agree to round-off
(``tests/fmus/test_linalg.py``).
"""

from __future__ import annotations

import numpy as np

try:  # optional: a faster SPD solve on the bridge's per-step path
    from scipy.linalg.lapack import dposv as _dposv
except ImportError:  # a host Python without SciPy runs the NumPy path
    _dposv = None


def solve_spd(matrix, rhs, what: str, *, lapack: bool = True):
    """``matrix⁻¹ rhs`` for a symmetric positive definite ``matrix``.

    Parameters
    ----------
    matrix : ndarray, shape (n, n)
    rhs : ndarray, shape (n,) or (n, k)
    what : str
        What the matrix belongs to, for the error message.
    lapack : bool
        Use LAPACK ``dposv`` (Cholesky) through SciPy when it is importable; ``False`` forces
        NumPy's ``solve`` (LU, ``gesv``), the path of a host without SciPy.

    Raises
    ------
    numpy.linalg.LinAlgError
        The matrix is singular (NumPy path) or not positive definite (LAPACK path).
    """
    if lapack and _dposv is not None:
        _, x, info = _dposv(matrix, rhs)
        if info != 0:
            raise np.linalg.LinAlgError(
                f"effective matrix of {what} is not positive definite (info={info})")
        return x
    try:
        return np.linalg.solve(matrix, rhs)
    except np.linalg.LinAlgError as exc:
        raise np.linalg.LinAlgError(f"effective matrix of {what} is singular") from exc


def eigh_generalized(K, M):
    """Eigenpairs of the symmetric-definite pencil ``K φ = λ M φ``, ascending.

    Parameters
    ----------
    K : ndarray, shape (n, n)
        Symmetric matrix (a stiffness).
    M : ndarray, shape (n, n)
        Symmetric positive definite matrix (a mass).

    Returns
    -------
    eigenvalues : ndarray, shape (n,)
        ``λ`` in ascending order [the units of K / M, e.g. (rad/s)²].
    vectors : ndarray, shape (n, n)
        Column ``i`` is ``φ_i``, normalised to the mass: ``Φᵀ M Φ = I`` and ``Φᵀ K Φ = diag(λ)``.
        The sign of a column is arbitrary.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``M`` is not positive definite.

    Notes
    -----
    The reduction LAPACK's ``sygv`` performs (Golub & Van Loan, *Matrix Computations*, §8.7.2):
    ``M = L Lᵀ`` (Cholesky), the standard problem ``A y = λ y`` with ``A = L⁻¹ K L⁻ᵀ``
    (symmetrised against round-off), and ``φ = L⁻ᵀ y``.
    """
    K = np.asarray(K, dtype=float)
    M = np.asarray(M, dtype=float)
    L = np.linalg.cholesky(M)
    l_inv_k = np.linalg.solve(L, K)
    A = np.linalg.solve(L, l_inv_k.T)  # L⁻¹ (L⁻¹ K)ᵀ = L⁻¹ K L⁻ᵀ, K symmetric
    A = 0.5 * (A + A.T)
    eigenvalues, y = np.linalg.eigh(A)
    return eigenvalues, np.linalg.solve(L.T, y)


def block_diag(*blocks):
    """The block-diagonal matrix with ``blocks`` on its diagonal, zeros elsewhere.

    Parameters
    ----------
    *blocks : ndarray, shape (n_i, m_i)
        Two-dimensional blocks, top left to bottom right.

    Returns
    -------
    ndarray, shape (Σ n_i, Σ m_i)
    """
    blocks = [np.atleast_2d(np.asarray(b, dtype=float)) for b in blocks]
    for i, b in enumerate(blocks):
        if b.ndim != 2:
            raise ValueError(f"block {i} must be two-dimensional, got shape {b.shape}")
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols))
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r += b.shape[0]
        c += b.shape[1]
    return out
