"""Newmark-β time integration, shared by every engine (FMUs and the monolithic solver).

The paper integrates with Newmark-β, average acceleration (β = 1/4, γ = 1/2), which is
unconditionally stable and conserves the energy of an undamped linear system exactly.

For ``M ü + C u̇ + K u = F`` a step ``t_n → t_{n+1} = t_n + h`` solves

    (K + a0 M + a1 C) u_{n+1} = F_{n+1} + M (a0 u_n + a2 u̇_n + a3 ü_n) + C (a1 u_n + a4 u̇_n + a5 ü_n)

then ``ü_{n+1} = a0 (u_{n+1} − u_n) − a2 u̇_n − a3 ü_n`` and
``u̇_{n+1} = u̇_n + h ((1 − γ) ü_n + γ ü_{n+1})`` (Bathe, *Finite Element Procedures*, Table 9.3).

States may be vectors ``(n,)`` or batches ``(n, n_batch)``; the matrices do not depend on the batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NewmarkCoefficients:
    """The integration constants of one step size.

    Parameters
    ----------
    h : float
        Step size [s].
    beta, gamma : float
        Newmark parameters; the defaults are the average-acceleration rule.
    """

    h: float
    beta: float = 0.25
    gamma: float = 0.5

    def __post_init__(self):
        if not (np.isfinite(self.h) and self.h > 0):
            raise ValueError(f"step size h must be positive, got {self.h} s")
        if not (self.gamma >= 0.5 and self.beta >= 0.25 * (0.5 + self.gamma) ** 2):
            raise ValueError(
                f"Newmark parameters beta={self.beta}, gamma={self.gamma} are not "
                "unconditionally stable (need gamma >= 1/2, beta >= (1/2 + gamma)^2 / 4)"
            )

    @property
    def a0(self) -> float:
        return 1.0 / (self.beta * self.h**2)

    @property
    def a1(self) -> float:
        return self.gamma / (self.beta * self.h)

    @property
    def a2(self) -> float:
        return 1.0 / (self.beta * self.h)

    @property
    def a3(self) -> float:
        return 1.0 / (2.0 * self.beta) - 1.0

    @property
    def a4(self) -> float:
        return self.gamma / self.beta - 1.0

    @property
    def a5(self) -> float:
        return 0.5 * self.h * (self.gamma / self.beta - 2.0)

    def effective_matrix(self, M, C, K):
        """``K + a0 M + a1 C``, the matrix of the implicit step."""
        return K + self.a0 * M + self.a1 * C

    def history_load(self, M, C, u, v, a):
        """The state terms of the right-hand side: ``M(a0 u + a2 v + a3 a) + C(a1 u + a4 v + a5 a)``."""
        return M @ (self.a0 * u + self.a2 * v + self.a3 * a) + C @ (
            self.a1 * u + self.a4 * v + self.a5 * a
        )

    def update(self, u_new, u, v, a):
        """Advance ``u, v, a`` in place to the step end, given the new displacement ``u_new``."""
        a_new = self.a0 * (u_new - u) - self.a2 * v - self.a3 * a
        v += self.h * ((1.0 - self.gamma) * a + self.gamma * a_new)
        u[...] = u_new
        a[...] = a_new

    def update_map(self) -> np.ndarray:
        """The step-end state as one linear map, ``(u, v, a)_{n+1} = U (u_{n+1}, u, v, a)_n``.

        Returns
        -------
        ndarray, shape (3, 4)
            The rows of :meth:`update` (equal to it up to round-off): ``a_{n+1} = a0 (u_{n+1} − u)
            − a2 v − a3 a`` and ``v_{n+1} = v + h ((1 − γ) a + γ a_{n+1})``.
        """
        a_row = np.array([self.a0, -self.a0, -self.a2, -self.a3])
        hg = self.h * self.gamma
        v_row = hg * a_row + np.array([0.0, 0.0, 1.0, self.h * (1.0 - self.gamma)])
        return np.vstack([[1.0, 0.0, 0.0, 0.0], v_row, a_row])


class Newmark:
    """Newmark stepping of a system with constant matrices.

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        Mass, damping and stiffness matrices.
    h : float
        Step size [s].
    beta, gamma : float
        Newmark parameters (average acceleration by default).

    Notes
    -----
    A step is the precomputed linear recurrence (two matrix products, no LAPACK call). Building
    it solves with the effective matrix: for small systems (the 15-DOF car) through its stored
    inverse, for larger ones with NumPy's LU solve (``gesv``) at each :meth:`solve_displacement`.
    """

    _DENSE_INVERSE_MAX = 64

    def __init__(self, M, C, K, h, beta=0.25, gamma=0.5):
        self.M = np.asarray(M, dtype=float)
        self.C = np.asarray(C, dtype=float)
        self.K = np.asarray(K, dtype=float)
        n = self.M.shape[0]
        for name, mat in (("M", self.M), ("C", self.C), ("K", self.K)):
            if mat.shape != (n, n):
                raise ValueError(f"{name} must be square of size {n}, got shape {mat.shape}")
            if not np.all(np.isfinite(mat)):
                raise ValueError(f"{name} has non-finite entries")
        self.coefficients = NewmarkCoefficients(h, beta, gamma)
        c = self.coefficients
        k_eff = c.effective_matrix(self.M, self.C, self.K)
        self._k_eff = k_eff
        self._k_eff_inv = np.linalg.inv(k_eff) if n <= self._DENSE_INVERSE_MAX else None
        # A step with constant matrices is a linear recurrence on the stacked state s = [u; v; a]:
        # s_{n+1} = T s_n + P F_{n+1}. Precomputing T and P makes a step two matrix products.
        self.n = n
        self.transition, self.load_map = self._recurrence()
        self._buffers = {}

    def _recurrence(self):
        c, n = self.coefficients, self.n
        m_u = c.a0 * self.M + c.a1 * self.C
        m_v = c.a2 * self.M + c.a4 * self.C
        m_a = c.a3 * self.M + c.a5 * self.C
        solve = self.solve_displacement
        # u_{n+1} = S (F + m_u u + m_v v + m_a a), S = (K + a0 M + a1 C)^-1
        Su = solve(np.hstack([m_u, m_v, m_a]))
        P_u = solve(np.eye(n))
        eye, zero = np.eye(n), np.zeros((n, n))
        # a_{n+1} = a0 (u_{n+1} - u) - a2 v - a3 a
        Sa = c.a0 * Su - np.hstack([c.a0 * eye, c.a2 * eye, c.a3 * eye])
        P_a = c.a0 * P_u
        # v_{n+1} = v + h((1 - γ) a + γ a_{n+1})
        Sv = np.hstack([zero, eye, c.h * (1 - c.gamma) * eye]) + c.h * c.gamma * Sa
        P_v = c.h * c.gamma * P_a
        return np.vstack([Su, Sv, Sa]), np.vstack([P_u, P_v, P_a])

    def _buffer(self, shape):
        buf = self._buffers.get(shape)
        if buf is None:
            buf = (np.empty((3 * self.n,) + shape), np.empty((3 * self.n,) + shape),
                   np.empty((3 * self.n,) + shape))
            self._buffers[shape] = buf
        return buf

    @property
    def h(self) -> float:
        return self.coefficients.h

    def initial_acceleration(self, F0, u0, v0):
        """Acceleration that satisfies the equation of motion at the start: ``M a = F − C v − K u``."""
        return np.linalg.solve(self.M, F0 - self.C @ v0 - self.K @ u0)

    def solve_displacement(self, rhs):
        """``u`` with ``(K + a0 M + a1 C) u = rhs``."""
        if self._k_eff_inv is not None:
            return self._k_eff_inv @ rhs
        return np.linalg.solve(self._k_eff, rhs)

    def step(self, F_next, u, v, a):
        """Advance the state ``u, v, a`` in place by one step under the load ``F_next`` at the step end.

        ``u, v, a`` have shape ``(n,)`` or ``(n, n_batch)``; ``F_next`` the same.
        """
        n = self.n
        state, new, load = self._buffer(u.shape[1:])
        state[:n] = u
        state[n:2 * n] = v
        state[2 * n:] = a
        np.dot(self.transition, state, out=new)
        np.dot(self.load_map, F_next, out=load)
        new += load
        u[...] = new[:n]
        v[...] = new[n:2 * n]
        a[...] = new[2 * n:]
