"""The two solvers of the bridge's Newmark step: modal superposition and full finite elements.

:class:`~.kernel.BridgeKernel` chooses one at construction (``n_modes > 0``: :class:`ModalSolver`,
``n_modes = 0``: :class:`FullSolver`) and delegates to it the part of a step that depends on the
coordinates of a span: the contact-free effective matrix ``K + a0 M + a1 C`` for a step size, and
the solve of

    (K_eff + a0 Rᵀ W R) q_{n+1} = rhs + M x_m + C x_c

for the displacement at the step end, where ``rhs = Rᵀ (W R x_m + f)`` (contact loads ``f`` and the
contact masses' share of the history) is assembled by the kernel, ``x_m = a0 q + a2 q̇ + a3 q̈`` and
``x_c = a1 q + a4 q̇ + a5 q̈`` are the Newmark history terms, ``R`` the rows of the on-bridge
contacts and ``W`` their masses ``(m, J, m)``. Everything else (contact rows, monitors, the state
update) is the kernel's and is the same for both. Pure NumPy; ``docs/model.md`` explains the model.
"""

from __future__ import annotations

import abc

import numpy as np

from ..linalg import solve_spd
from ..newmark import NewmarkCoefficients


class Placement:
    """Where the on-bridge contacts are: what :meth:`BridgeKernel.set_contacts` found.

    The kernel fills it in place at every placement; the solvers read it.

    Attributes
    ----------
    on : ndarray of int, shape (k,)
        Indices of the ``k`` contacts on the bridge.
    span : ndarray of int, shape (k,)
        The span (0-based) each of them is on.
    local : ndarray, shape (k, 3, n_per_span)
        Their rows ``(y, roll, z)`` over their own span's coordinates.
    rows : ndarray, shape (3·k, n_dof)
        The same rows over every coordinate of the bridge, field-major (row ``f·k + i`` for field
        ``f`` of the ``i``-th on-bridge contact), zero outside the contact's span.
    """

    __slots__ = ("on", "span", "local", "rows")

    def __init__(self):
        self.on = np.empty(0, dtype=np.intp)
        self.span = np.empty(0, dtype=np.intp)
        self.local = np.empty((0, 3, 0))
        self.rows = np.empty((0, 0))


class SpanSolver(abc.ABC):
    """What the bridge kernel asks of the coordinates of a span (all spans are identical).

    A subclass fixes the coordinates at construction (their basis over the span's free FE DOFs,
    the span's matrices over them) and implements :meth:`set_step_size` and :meth:`solve`.

    Parameters
    ----------
    n_spans : int
        Number of spans; the bridge's coordinates are ``n_spans`` copies, span-major.
    basis : ndarray, shape (n_free, n_per_span)
        The span's coordinates over its free finite-element DOFs (identity for full FE).
    frequencies_hz : ndarray, shape (n_per_span,)
        Natural frequency of each coordinate's mode [Hz] (every mode of the span for full FE).
    kinds : tuple of str, length n_per_span
        Mode family of each (``"vertical"``, ``"lateral"``, ``"torsional"``, ``"axial"``).
    M, C, K : ndarray, shape (n_per_span, n_per_span)
        Mass, damping and stiffness of one span over these coordinates (SI units of the FE DOFs,
        or unit modal mass).

    Attributes
    ----------
    n_per_span : int
    label : str
        Short description for log messages, e.g. ``"32 modes"``.
    coefficients : NewmarkCoefficients
        Set by :meth:`set_step_size`.
    """

    label = ""

    def __init__(self, n_spans, basis, frequencies_hz, kinds, M, C, K):
        self.n_spans = int(n_spans)
        self.basis = basis
        self.frequencies_hz = frequencies_hz
        self.kinds = tuple(kinds)
        self.M, self.C, self.K = M, C, K
        self.n_per_span = basis.shape[1]
        self.coefficients = None

    @abc.abstractmethod
    def set_step_size(self, coefficients: NewmarkCoefficients) -> None:
        """Prepare the contact-free effective matrix ``K + a0 M + a1 C`` of a step.

        Parameters
        ----------
        coefficients : NewmarkCoefficients
            The Newmark constants of the step size (kept in :attr:`coefficients`).
        """

    @abc.abstractmethod
    def solve(self, rhs, x_m, x_c, w, placed: Placement) -> np.ndarray:
        """The displacement at the step end.

        Parameters
        ----------
        rhs : ndarray, shape (n_dof,)
            ``Rᵀ (W R x_m + f)``: the generalized contact loads and the contact masses' history
            share; the solver may overwrite it.
        x_m, x_c : ndarray, shape (n_dof,)
            History terms ``a0 q + a2 q̇ + a3 q̈`` and ``a1 q + a4 q̇ + a5 q̈``.
        w : ndarray, shape (3·k,)
            Masses riding on the on-bridge contacts, field-major ``(m, J, m)`` [kg, kg·m², kg].
        placed : Placement
            The on-bridge contacts.

        Returns
        -------
        ndarray, shape (n_dof,)
            ``q_{n+1}``.
        """


class ModalSolver(SpanSolver):
    """Modal superposition: the lowest ``n_modes`` non-axial modes of a span, mass-normalised.

    ``M = I``, ``K = diag(ω²)``, ``C = diag(α + β ω²)``, so the contact-free effective matrix is
    diagonal, and the contact masses add a low-rank part solved with the Woodbury identity: one
    small SPD system over every on-bridge contact row.

    Parameters
    ----------
    omega2 : ndarray, shape (n_free,)
        Squared circular frequencies of every mode of the span, ascending [rad²/s²].
    vectors : ndarray, shape (n_free, n_free)
        The mass-normalised mode shapes (columns).
    frequencies_hz : ndarray, shape (n_free,)
        Natural frequencies [Hz].
    kinds : tuple of str, length n_free
        Mode family of each mode.
    alpha, beta : float
        Rayleigh damping ``C = α M + β K`` [1/s, s].
    n_modes : int
        Modes kept (lowest first, axial modes left out: no contact loads them).
    n_spans : int
    n_elements : int
        Beam elements per span, for the message if the span has fewer modes.

    Raises
    ------
    RuntimeError
        If the span has fewer than ``n_modes`` non-axial modes (``BridgeParams`` admits no such
        ``n_modes``; this guards the count of :func:`.beam.n_non_axial_modes`).
    """

    def __init__(self, omega2, vectors, frequencies_hz, kinds, alpha, beta, n_modes, n_spans,
                 n_elements):
        keep = np.flatnonzero(np.array([k != "axial" for k in kinds]))
        if n_modes > keep.size:  # BridgeParams admits at most beam.n_non_axial_modes
            raise RuntimeError(
                f"the span (n_elements={n_elements}) has {keep.size} non-axial modes, fewer "
                f"than n_modes = {n_modes}")
        keep = keep[:n_modes]
        om2 = omega2[keep]
        self._m_diag = np.ones(keep.size)
        self._k_diag = om2
        self._c_diag = alpha + beta * om2
        super().__init__(n_spans, vectors[:, keep], frequencies_hz[keep],
                         tuple(kinds[i] for i in keep), np.diag(self._m_diag),
                         np.diag(self._c_diag), np.diag(self._k_diag))
        self._c_diag_all = np.tile(self._c_diag, self.n_spans)
        self.label = f"{keep.size} modes"

    def set_step_size(self, coefficients: NewmarkCoefficients) -> None:
        c = self.coefficients = coefficients
        keff_diag = self._k_diag + c.a0 * self._m_diag + c.a1 * self._c_diag
        self._keff_inv_all = np.tile(1.0 / keff_diag, self.n_spans)

    def solve(self, rhs, x_m, x_c, w, placed: Placement) -> np.ndarray:
        rhs += x_m
        rhs += self._c_diag_all * x_c
        q_new = rhs * self._keff_inv_all
        if w.any():
            # K_eff + a0 Rᵀ W R with K_eff diagonal: Woodbury, one SPD system over every
            # on-bridge contact row, (I + B K_eff⁻¹ Bᵀ) z = B K_eff⁻¹ rhs, B = √(a0 W) R.
            b = placed.rows * np.sqrt(self.coefficients.a0 * w)[:, None]
            bd = b * self._keff_inv_all
            cap = bd @ b.T
            cap.flat[:: cap.shape[0] + 1] += 1.0
            q_new -= solve_spd(cap, bd @ rhs, "the bridge") @ bd
        return q_new


class FullSolver(SpanSolver):
    """Full finite elements: every free DOF of a span is a coordinate (the reference).

    The contact-free effective matrix is inverted once per step size; a span carrying contact
    masses solves its own dense SPD system with them added.

    Parameters
    ----------
    M, K : ndarray, shape (n_free, n_free)
        Consistent mass and stiffness of one span's free DOFs.
    frequencies_hz : ndarray, shape (n_free,)
        Natural frequencies of the span [Hz].
    kinds : tuple of str, length n_free
        Mode family of each mode.
    alpha, beta : float
        Rayleigh damping ``C = α M + β K`` [1/s, s].
    n_spans : int
    """

    label = "full FE"

    def __init__(self, M, K, frequencies_hz, kinds, alpha, beta, n_spans):
        super().__init__(n_spans, np.eye(M.shape[0]), frequencies_hz, kinds, M,
                         alpha * M + beta * K, K)

    def set_step_size(self, coefficients: NewmarkCoefficients) -> None:
        self.coefficients = coefficients
        self._keff = coefficients.effective_matrix(self.M, self.C, self.K)
        self._keff_inv = np.linalg.inv(self._keff)

    def solve(self, rhs, x_m, x_c, w, placed: Placement) -> np.ndarray:
        n, S = self.n_per_span, self.n_spans
        rhs = rhs.reshape(S, n)
        rhs += x_m.reshape(S, n) @ self.M
        rhs += x_c.reshape(S, n) @ self.C
        q_new = rhs @ self._keff_inv
        w3 = w.reshape(3, -1)
        span_on = placed.span
        massive = span_on[(w3[0] != 0.0) | (w3[1] != 0.0)]
        for s in np.unique(massive):
            idx = np.flatnonzero(span_on == s)
            r = placed.local[idx].reshape(3 * idx.size, n)
            gram = np.matmul(r.T * w3[:, idx].T.ravel(), r)
            gram *= self.coefficients.a0
            gram += self._keff
            q_new[s] = solve_spd(gram, rhs[s], f"span {s + 1}")
        return q_new.reshape(-1)
