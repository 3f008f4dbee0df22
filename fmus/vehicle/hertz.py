"""Hertz wheel–rail contact: wheelsets with their own vertical and roll DOFs on nonlinear springs.

Under the ``"hertz"`` contact model each wheelset ``k`` gets two free DOFs, its roll ``θ_k`` and
vertical ``z_k`` (laterally it still follows the rail), and each of its two wheels stands on the
rail through a Hertz spring (``docs/model.md``)::

    P = (δ / G)^{3/2}  for δ > 0,    P = 0 otherwise (loss of contact)
    G = 4.57·10⁻⁸ R^{−0.149}  [m/N^{2/3}]  (R the wheel radius [m]; Zhai's conical tread)

The compression of the left (``+b``) and right (``−b``) wheel of wheelset ``k``, with the rail's
motion ``u = (y, θ, z)`` at the contact (deck + irregularity) and displacements measured from
static equilibrium, is ``δ = δ0 − e`` with the elongation ``e = (z_k ± b θ_k) − (u_z ± b u_θ)``
and the static compression ``δ0 = G P₀^{2/3}`` under the static wheel load
``P₀ = g (m_c/4 + m_t/2 + m_w) / 2``.

The equations are split into a linear car on the linearised contact stiffness
``k_H = (3/2) P₀^{1/3} / G`` and a remainder ``N = P(δ) − P₀ − k_H (δ − δ0)`` per wheel::

    M Ẍ + C Ẋ + K X = −K_vw u − C_vw u̇ + L N(δ)          X: 15 car DOFs + (θ_k, z_k) × 4

(``L = ∂e/∂X`` transposed). The implicit Newmark step solves the remainder by a fixed-point
(chord) iteration on the eight wheel compressions with the step's constant matrix; its contraction
factor is about ``|k_t − k_H| / (a0 m_w / 2)`` (< 0.02 at 0.25 ms), so two to four iterations
reach :data:`CHORD_TOLERANCE`. What the wheelsets put on the rail, per contact::

    Fy = f_y − m_w ÿ_rail,   Mx = b (P_right − P_left),   Fz = P_left + P_right

(``f_y`` the primary suspension's lateral force on the wheelset). The rail carries none of the
wheelset's vertical mass or roll inertia: they are the vehicle's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..newmark import NewmarkCoefficients
from .matrices import N_FREE, N_WHEELSET, N_WHEELSETS, spring_rows
from .params import VehicleParams

#: Zhai's Hertz constant for a conical wheel tread, ``G = HERTZ_G_COEFFICIENT · R^HERTZ_G_EXPONENT``
#: [m/N^{2/3}] with the wheel radius ``R`` in m (Zhai, *Vehicle–Track Coupled Dynamics*, 2020).
HERTZ_G_COEFFICIENT = 4.57e-8
HERTZ_G_EXPONENT = -0.149
#: ``P = (δ/G)^HERTZ_EXPONENT``.
HERTZ_EXPONENT = 1.5
#: Default wheel (rolling) radius [m].
WHEEL_RADIUS = 0.46
#: Free DOFs of a car under Hertz contact: 15 of the bodies, (θ, z) of four wheelsets.
N_FREE_HERTZ = N_FREE + 2 * N_WHEELSETS
#: Wheels of a car, ordered (left, right) per wheelset.
N_WHEELS = 2 * N_WHEELSETS
#: The chord iteration stops when no wheel force changes by more than this fraction of ``P₀``.
CHORD_TOLERANCE = 1e-10
#: ... or after this many iterations (then it raises).
CHORD_MAX_ITERATIONS = 50


def hertz_constant(wheel_radius: float) -> float:
    """Zhai's ``G = 4.57·10⁻⁸ R^{−0.149}`` [m/N^{2/3}] for the wheel radius ``R`` [m]."""
    if not (math.isfinite(wheel_radius) and wheel_radius > 0):
        raise ValueError(f"wheel_radius must be positive, got {wheel_radius} m")
    return HERTZ_G_COEFFICIENT * wheel_radius ** HERTZ_G_EXPONENT


def hertz_force(delta, G: float):
    """Contact force ``(max(δ, 0) / G)^{3/2}`` [N] of a compression ``δ`` [m] (any shape)."""
    return (np.maximum(delta, 0.0) / G) ** HERTZ_EXPONENT


def static_wheel_load(params: VehicleParams) -> float:
    """``P₀ = g (m_c/4 + m_t/2 + m_w) / 2`` [N]: one wheel's share of a symmetric car's weight."""
    p = params
    return 0.5 * p.g * (p.m_c / 4.0 + p.m_t / 2.0 + p.m_w)


def static_compression(params: VehicleParams, G: float) -> float:
    """``δ0 = G P₀^{2/3}`` [m]."""
    return G * static_wheel_load(params) ** (1.0 / HERTZ_EXPONENT)


def linear_contact_stiffness(params: VehicleParams, G: float) -> float:
    """``k_H = dP/dδ`` at ``δ0``: ``(3/2) P₀^{1/3} / G`` [N/m] per wheel."""
    return HERTZ_EXPONENT * static_wheel_load(params) ** (1.0 / 3.0) / G


def hertz_wheelset_frequency(params: VehicleParams, G: float) -> float:
    """``√(2 k_H / m_w) / 2π`` [Hz]: a wheelset bouncing on its two contact springs."""
    return math.sqrt(2.0 * linear_contact_stiffness(params, G) / params.m_w) / (2.0 * math.pi)


@dataclass(frozen=True)
class HertzCarMatrices:
    """Linear maps of one car on linearised Hertz springs, and the maps of the remainder ``N``.

    Free DOFs ``X`` (23): the 15 of :mod:`.matrices`, then ``(θ_k, z_k)`` of wheelsets 1..4.
    Prescribed ``u`` (12): the rail's ``(y, θ, z)`` at each contact. Wheels ``j = 2(k−1)`` (left,
    ``+b``) and ``2(k−1) + 1`` (right, ``−b``).

    The same names as :class:`.matrices.VehicleMatrices` mean the same things (wheel forces
    ``F_s = f_static + K_fv X + C_fv Ẋ + K_fw u + C_fw u̇ + F_N N``, ``F = F_s + inertia_sign ·
    inertia · ü``); ``inertia`` is ``(m_w, 0, 0)`` per wheelset, the lateral mass the rail carries.

    Attributes
    ----------
    e_x, e_u : ndarray, shape (8, 23), (8, 12)
        Wheel elongation ``e = e_x X + e_u u``; the compression is ``δ = δ0 − e``.
    L : ndarray, shape (23, 8)
        Generalized force on ``X`` per unit ``N`` (``e_xᵀ``).
    U : ndarray, shape (12, 8)
        Generalized force on the rail DOFs ``(y, θ, z up)`` per unit ``N`` (``e_uᵀ``).
    F_N : ndarray, shape (12, 8)
        Wheel forces on the rail ``(Fy, Mx, Fz)`` per unit ``N``.
    G, P0, delta0, k_H : float
        Hertz constant, static wheel load, static compression, linearised stiffness per wheel.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    K_vw: np.ndarray
    C_vw: np.ndarray
    K_ww: np.ndarray
    C_ww: np.ndarray
    f_static: np.ndarray
    K_fv: np.ndarray
    C_fv: np.ndarray
    K_fw: np.ndarray
    C_fw: np.ndarray
    inertia: np.ndarray
    inertia_sign: np.ndarray
    e_x: np.ndarray
    e_u: np.ndarray
    L: np.ndarray
    U: np.ndarray
    F_N: np.ndarray
    G: float
    P0: float
    delta0: float
    k_H: float
    b: float

    @property
    def M_fw(self) -> np.ndarray:
        return self.inertia_sign * self.inertia

    def compression(self, X, u):
        """``δ = δ0 − e_x X − e_u u``, shape (8,) or (8, n_batch)."""
        return self.delta0 - self.e_x @ X - self.e_u @ u

    def remainder(self, delta):
        """``N = P(δ) − P₀ − k_H (δ − δ0)`` [N]: what the linearised spring leaves out."""
        return hertz_force(delta, self.G) - self.P0 - self.k_H * (delta - self.delta0)


def hertz_car_matrices(params: VehicleParams, G: float) -> HertzCarMatrices:
    """Assemble :class:`HertzCarMatrices` from the suspension's geometry and the Hertz constant."""
    p = params
    if not (math.isfinite(G) and G > 0):
        raise ValueError(f"G must be positive, got {G} m/N^(2/3)")
    B27, k, c = spring_rows(p)
    K27 = B27.T @ (k[:, None] * B27)
    C27 = B27.T @ (c[:, None] * B27)
    nx, nu = N_FREE_HERTZ, N_WHEELSET
    # q27 = T (X, u): body DOFs as they are; wheelset y from the rail, (θ, z) free
    T = np.zeros((N_FREE + N_WHEELSET, nx + nu))
    T[:N_FREE, :N_FREE] = np.eye(N_FREE)
    for w in range(N_WHEELSETS):
        T[N_FREE + 3 * w + 0, nx + 3 * w + 0] = 1.0          # y follows the rail
        T[N_FREE + 3 * w + 1, N_FREE + 2 * w + 0] = 1.0      # θ free
        T[N_FREE + 3 * w + 2, N_FREE + 2 * w + 1] = 1.0      # z free
    K_full = T.T @ K27 @ T
    C_full = T.T @ C27 @ T
    e = np.zeros((N_WHEELS, nx + nu))
    for w in range(N_WHEELSETS):
        for side, j in ((1.0, 2 * w), (-1.0, 2 * w + 1)):  # left at +b, right at −b
            e[j, N_FREE + 2 * w + 0] = side * p.b
            e[j, N_FREE + 2 * w + 1] = 1.0
            e[j, nx + 3 * w + 1] = -side * p.b
            e[j, nx + 3 * w + 2] = -1.0
    P0 = static_wheel_load(p)
    delta0 = G * P0 ** (1.0 / HERTZ_EXPONENT)
    k_H = HERTZ_EXPONENT * P0 ** (1.0 / 3.0) / G
    K_full = K_full + k_H * (e.T @ e)
    K_full = 0.5 * (K_full + K_full.T)
    C_full = 0.5 * (C_full + C_full.T)
    v, w_ = slice(0, nx), slice(nx, nx + nu)
    body = [p.m_c, p.J_cx, p.J_cz, p.m_c, p.J_cy]
    bogie = [p.m_t, p.J_tx, p.J_tz, p.m_t, p.J_ty]
    M = np.diag(body + bogie + bogie + [p.J_wx, p.m_w] * N_WHEELSETS).astype(float)
    sign = np.tile([1.0, 1.0, -1.0], N_WHEELSETS)
    e_x, e_u = e[:, v].copy(), e[:, w_].copy()
    return HertzCarMatrices(
        M=M, C=C_full[v, v].copy(), K=K_full[v, v].copy(),
        K_vw=K_full[v, w_].copy(), C_vw=C_full[v, w_].copy(),
        K_ww=K_full[w_, w_].copy(), C_ww=C_full[w_, w_].copy(),
        f_static=np.tile([0.0, 0.0, 2.0 * P0], N_WHEELSETS),
        K_fv=-sign[:, None] * K_full[w_, v], C_fv=-sign[:, None] * C_full[w_, v],
        K_fw=-sign[:, None] * K_full[w_, w_], C_fw=-sign[:, None] * C_full[w_, w_],
        inertia=np.tile([p.m_w, 0.0, 0.0], N_WHEELSETS),
        inertia_sign=np.tile([-1.0, -1.0, 1.0], N_WHEELSETS),
        e_x=e_x, e_u=e_u, L=e_x.T.copy(), U=e_u.T.copy(), F_N=sign[:, None] * e_u.T,
        G=float(G), P0=P0, delta0=delta0, k_H=k_H, b=float(p.b),
    )


class ChordIterationError(RuntimeError):
    """The contact iteration of a step did not converge."""


class HertzVehicleModel:
    """Newmark stepping of one car on Hertz contacts under the rail's motion.

    The same interface as :class:`.kernel.VehicleModel` (``reset``, ``step``, ``wheel_forces``,
    ``displacement``/``acceleration`` of the 15 body DOFs, ``get_state``/``set_state``), plus
    :meth:`wheel_loads` (left and right wheel force, contact flags).

    Parameters
    ----------
    params : VehicleParams
    h : float
        Step size [s].
    G : float
        Hertz constant [m/N^{2/3}].
    """

    def __init__(self, params: VehicleParams, h: float, G: float):
        params.validate()
        self.params = params
        self.matrices = hertz_car_matrices(params, G)
        n = N_FREE_HERTZ
        self._z = np.zeros(3 * n + 3 * N_WHEELSET + N_WHEELS)  # X, Ẋ, Ẍ, u, u̇, ü, N
        self._X, self._V, self._A = self._z[:n], self._z[n:2 * n], self._z[2 * n:3 * n]
        o = 3 * n
        self.wheelset_displacement = self._z[o:o + 12]
        self.wheelset_velocity = self._z[o + 12:o + 24]
        self.wheelset_acceleration = self._z[o + 24:o + 36]
        self._N = self._z[o + 36:]
        self.displacement = self._X[:N_FREE]
        self.velocity = self._V[:N_FREE]
        self.acceleration = self._A[:N_FREE]
        self._forces = np.zeros(N_WHEELSET)
        self._forces_s = np.zeros(N_WHEELSET)
        self._wheels = np.zeros(N_WHEELS)
        self.iterations = 0
        self.set_step_size(h)
        self.reset()

    @property
    def h(self) -> float:
        return self._c.h

    def set_step_size(self, h: float) -> None:
        m = self.matrices
        self._c = NewmarkCoefficients(h)
        c = self._c
        self._A_inv = np.linalg.inv(c.effective_matrix(m.M, m.C, m.K))
        self._AL = self._A_inv @ m.L  # (23, 8): displacement per unit N
        self._D = m.e_x @ self._AL  # (8, 8): elongation per unit N

    def reset(self, u_w=None, v_w=None, a_w=None) -> None:
        """At rest in static equilibrium on a smooth rail, then put on the given rail motion.

        The car body and bogies start at ``X = Ẋ = 0``; the wheelsets start on the rail, their
        roll and vertical motion the rail's (``θ_k = u_θ``, ``z_k = u_z`` and their rates), so each
        wheel starts with its static compression, as the rigid wheelset starts on the rail. The
        acceleration follows from the equations of motion (a non-zero rail motion starts a
        transient through the suspension).
        """
        self._z[:] = 0.0
        for target, value in ((self.wheelset_displacement, u_w),
                              (self.wheelset_velocity, v_w), (self.wheelset_acceleration, a_w)):
            if value is not None:
                target[:] = value
        on_rail = slice(N_FREE, None)
        self._X[on_rail] = self.wheelset_displacement.reshape(N_WHEELSETS, 3)[:, 1:].reshape(-1)
        self._V[on_rail] = self.wheelset_velocity.reshape(N_WHEELSETS, 3)[:, 1:].reshape(-1)
        m = self.matrices
        self._N[:] = m.remainder(m.compression(self._X, self.wheelset_displacement))
        f = self._load()
        self._A[:] = np.linalg.solve(m.M, f - m.C @ self._V - m.K @ self._X)
        self._update_forces()

    def set_free_state(self, X, V) -> None:
        """Start from the free DOFs' displacement ``X`` and velocity ``V`` (shape (23,), the
        wheelsets' ``(θ_k, z_k)`` last) under the current rail motion; the acceleration follows
        from the equations of motion."""
        m = self.matrices
        self._X[:] = X
        self._V[:] = V
        self._N[:] = m.remainder(m.compression(self._X, self.wheelset_displacement))
        self._A[:] = np.linalg.solve(m.M, self._load() - m.C @ self._V - m.K @ self._X)
        self._update_forces()

    def _load(self):
        m = self.matrices
        return (-(m.K_vw @ self.wheelset_displacement) - m.C_vw @ self.wheelset_velocity
                + m.L @ self._N)

    def step(self, u_w, v_w, a_w) -> None:
        """One step to the rail motion ``u_w, v_w, a_w`` (shape (12,)) at the step end."""
        m, c = self.matrices, self._c
        self.wheelset_displacement[:] = u_w
        self.wheelset_velocity[:] = v_w
        self.wheelset_acceleration[:] = a_w
        X_new = self._A_inv @ (self._load() + c.history_load(m.M, m.C, self._X, self._V,
                                                             self._A))
        N = self._N
        tol = CHORD_TOLERANCE * m.P0
        for it in range(1, CHORD_MAX_ITERATIONS + 1):
            delta = m.compression(X_new, u_w)
            dN = m.remainder(delta) - N
            N += dN
            X_new += self._AL @ dN
            if np.max(np.abs(dN)) <= tol:
                break
        else:
            raise ChordIterationError(
                f"the contact iteration did not converge in {CHORD_MAX_ITERATIONS} iterations")
        self.iterations = it
        c.update(X_new, self._X, self._V, self._A)
        self._update_forces()

    def _update_forces(self) -> None:
        m = self.matrices
        X, V = self._X, self._V
        u, ud = self.wheelset_displacement, self.wheelset_velocity
        self._forces_s[:] = (m.f_static + m.K_fv @ X + m.C_fv @ V + m.K_fw @ u + m.C_fw @ ud
                             + m.F_N @ self._N)
        self._forces[:] = self._forces_s + m.M_fw * self.wheelset_acceleration
        self._wheels[:] = hertz_force(m.compression(X, u), m.G)

    def wheel_forces(self):
        """``(F, F_s)`` per wheelset ``(Fy, Mx, Fz)``, shape (12,) each (copies).

        ``F`` includes the lateral inertia of the wheelset (which follows the rail); ``F_s`` is
        what a carrier holding none of the wheelset's mass receives (here equal to ``F``, since
        the vehicle owns every inertia: the lateral one through the rail acceleration handed in).
        """
        return self._forces.copy(), self._forces.copy()

    def wheel_loads(self):
        """``(P_left, P_right)`` per wheelset [N], shape (4, 2), and contact flags (4, 2) (copies)."""
        P = self._wheels.reshape(N_WHEELSETS, 2).copy()
        return P, (P > 0.0).astype(float)

    def wheelset_motion(self):
        """``(θ_k, z_k)`` of the four wheelsets, shape (4, 2) (a copy)."""
        return self._X[N_FREE:].reshape(N_WHEELSETS, 2).copy()

    def get_state(self) -> np.ndarray:
        return self._z.copy()

    def set_state(self, state) -> None:
        state = np.asarray(state, dtype=float)
        if state.shape != self._z.shape:
            raise ValueError(f"state must have shape {self._z.shape}, got {state.shape}")
        self._z[:] = state
        self._update_forces()
