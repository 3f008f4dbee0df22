"""The linear maps of one rail car (15 free DOFs, 12 prescribed): matrices from the geometry.

The car (Yu, Mao, Guo & Guo 2016, Section 2.1.2, Table 2) is a car body and two bogies, each a rigid
body with 5 DOF ``(y, θ, ψ, z, φ)`` (lateral, roll, yaw, vertical, pitch), on four wheelsets whose
``(y, θ, z)`` follow the rail. Axes: ``x`` forward, ``y`` left, ``z`` up; rotations by the right-hand
rule, so a point at ``r = (x, y, z)`` of a body moves by ``u + ω × r`` with ``ω = (θ, φ, ψ)``.
Displacements are measured from static equilibrium on a rigid straight track.

DOF order
---------
free ``x`` (15): body ``(y, θ, ψ, z, φ)``, bogie 1 (front, at ``x = +s``), bogie 2 (rear, ``x = −s``);
prescribed ``u_w`` (12): wheelsets 1..4 numbered from the front (ws1 at bogie 1 + d, ws2 at
bogie 1 − d, ws3 at bogie 2 + d, ws4 at bogie 2 − d), each ``(y, θ, z)``.

Equations
---------
Each spring–damper joins a point of body A to a point of body B along a unit direction ``n``; its
elongation is ``δ = n · (δr_A − δr_B) = B q`` with ``q = (x, u_w)`` (27), so ``K = Σ k BᵀB`` and
``C = Σ c BᵀB`` over all springs. Partitioned into free and prescribed DOFs:

    M ẍ + C_vv ẋ + K_vv x = −K_vw u_w − C_vw u̇_w                       (paper Eq. 2, 4)

What wheelset ``k`` exerts on the rail, per wheelset ``(Fy, Mx, Fz)`` (``Fz`` the wheel load, positive
**down**), with ``f_w = −(K_wv x + K_ww u_w + C_wv ẋ + C_ww u̇_w)`` the suspension's generalised force
on the wheelsets (``+y``, ``+x`` moment, ``+z``) and ``S = diag(1, 1, −1)`` per wheelset:

    F_s = f_static + S f_w,            f_static = (0, 0, g (m_c/4 + m_t/2 + m_w)) per wheelset
    F   = F_s + diag(inertia_sign · inertia) ü_w,   inertia = (m_w, J_wx, m_w), sign = (−1, −1, +1)

i.e. ``Fy = Fy_s − m_w ÿ_w``, ``Mx = Mx_s − J_wx θ̈_w``, ``Fz = Fz_s + m_w z̈_w`` (``docs/design.md``).

This module holds the DOF order and the names built from it (:data:`BODY_NAMES`,
:data:`BODY_DOF_NAMES`, :data:`WHEELSET_DOF_NAMES`, :data:`WHEEL_FORCE_NAMES`, …), the spring
rows, and :class:`VehicleMatrices` / :func:`vehicle_matrices`; :mod:`.kernel` steps them in time
and :mod:`.modes` finds the car's natural modes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import VehicleParams

#: The car's rigid bodies, in kernel order: the car body, the front and the rear bogie. The FMI
#: outputs of a body are ``<body>.<quantity>`` (e.g. ``bogie[1].az``).
BODY_NAMES = ("body", "bogie[1]", "bogie[2]")
#: The DOFs of a rigid body, in kernel order: lateral ``y`` [m], roll [rad], yaw [rad], vertical
#: ``z`` [m], pitch [rad].
BODY_DOF_NAMES = ("y", "roll", "yaw", "z", "pitch")
#: What ``Vehicle.fmu`` outputs for each body: its displacements (:data:`BODY_DOF_NAMES`), then
#: their accelerations ``a<dof>`` [m/s², rad/s²].
BODY_OUTPUT_NAMES = BODY_DOF_NAMES + tuple(f"a{dof}" for dof in BODY_DOF_NAMES)
#: Wheelsets of a car, numbered ``wheelset[1..N_WHEELSETS]`` from the front.
N_WHEELSETS = 4
#: The DOFs of a wheelset, prescribed by the rail: lateral ``y`` [m], roll [rad], vertical ``z`` [m].
WHEELSET_DOFS = ("y", "roll", "z")
#: The motion the rail imposes on a wheelset, in the input order of ``Vehicle.fmu``
#: (``wheelset[k].<name>``): displacements :data:`WHEELSET_DOFS` [m, rad, m], their rates ``v*``
#: and accelerations ``a*``. The same quantities, in the same order, as the bridge's deck motion
#: at a contact (``fmus.bridge.kernel.CONTACT_MOTION_NAMES``), which a master connects to them.
WHEELSET_MOTION_NAMES = (WHEELSET_DOFS + tuple(f"v{dof}" for dof in WHEELSET_DOFS)
                         + tuple(f"a{dof}" for dof in WHEELSET_DOFS))
#: What a wheelset exerts on the rail: ``Fy`` (+y) [N], ``Mx`` (+x) [N·m], ``Fz`` (wheel load,
#: positive down) [N]. ``Vehicle.fmu`` outputs them as ``wheelset[k].<name>`` (wheelset inertia
#: included) and ``wheelset[k].<name>_s`` (without it).
WHEEL_FORCE_NAMES = ("Fy", "Mx", "Fz")
#: The two wheels of a wheelset: ``Fz_left``, ``Fz_right`` (wheel loads at ``y = ±b``, positive
#: down) [N] and ``contact`` (1 while both carry load) [1]; ``Vehicle.fmu`` outputs them as
#: ``wheelset[k].<name>``.
WHEEL_CONTACT_NAMES = ("Fz_left", "Fz_right", "contact")

#: Names of the 15 free DOFs, in kernel order.
DOF_NAMES = tuple(f"{body}.{dof}" for body in BODY_NAMES for dof in BODY_DOF_NAMES)
#: Names of the 12 prescribed wheelset DOFs, in kernel order.
WHEELSET_DOF_NAMES = tuple(
    f"wheelset[{k}].{dof}" for k in range(1, N_WHEELSETS + 1) for dof in WHEELSET_DOFS
)
#: Names of the 12 wheel forces, in kernel order (same order as the wheelset DOFs).
FORCE_NAMES = tuple(
    f"wheelset[{k}].{f}" for k in range(1, N_WHEELSETS + 1) for f in WHEEL_FORCE_NAMES
)

N_FREE = len(BODY_NAMES) * len(BODY_DOF_NAMES)
N_WHEELSET = N_WHEELSETS * len(WHEELSET_DOFS)

_BODY_DOFS = len(BODY_DOF_NAMES)  # 5: (y, θ, ψ, z, φ)
_WHEELSET_DOFS = len(WHEELSET_DOFS)  # 3: (y, θ, z)


def _rigid_point_rows(r, n_dofs):
    """Rows mapping a rigid body's DOFs to the (y, z) displacement of its point ``r``.

    A body with DOFs ``(y, θ, ψ, z, φ)`` (``n_dofs = 5``) moves its point ``r = (x, y, z)`` (relative
    to its centre) by ``u + ω × r``, ``ω = (θ, φ, ψ)``:
    ``δy = Y − θ r_z + ψ r_x``, ``δz = Z + θ r_y − φ r_x``. A wheelset ``(y, θ, z)`` (``n_dofs = 3``)
    has no yaw or pitch.

    Returns
    -------
    ndarray, shape (2, n_dofs)
        Rows for ``δy`` and ``δz``.
    """
    rx, ry, rz = r
    if n_dofs == _BODY_DOFS:
        return np.array([[1.0, -rz, rx, 0.0, 0.0], [0.0, ry, 0.0, 1.0, -rx]])
    return np.array([[1.0, -rz, 0.0], [0.0, ry, 1.0]])


@dataclass(frozen=True)
class _Spring:
    """A linear spring–damper between point ``r_a`` of body ``a`` and ``r_b`` of body ``b``."""

    a: int  # index of the upper body in _bodies()
    r_a: tuple
    b: int
    r_b: tuple
    direction: int  # 0: lateral (y), 1: vertical (z)
    k: float
    c: float


def _bodies(p: VehicleParams):
    """``(first DOF index in q, n_dofs, centre (x, z))`` of body, bogies 1–2, wheelsets 1–4."""
    z_t = -(p.h1 + p.h2)
    z_w = z_t - p.h3
    bodies = [(0, _BODY_DOFS, (0.0, 0.0)), (5, _BODY_DOFS, (p.s, z_t)), (10, _BODY_DOFS, (-p.s, z_t))]
    for k, x in enumerate((p.s + p.d, p.s - p.d, -p.s + p.d, -p.s - p.d)):
        bodies.append((N_FREE + _WHEELSET_DOFS * k, _WHEELSET_DOFS, (x, z_w)))
    return bodies


def _springs(p: VehicleParams):
    """Every spring–damper of the car, one per side."""
    springs = []
    for j in (1, 2):  # secondary: body ↔ bogie j, at the bogie pivot, h1 below the body's CG
        x_t = p.s if j == 1 else -p.s
        for side in (1.0, -1.0):
            r_a = (x_t, side * p.d2, -p.h1)
            r_b = (0.0, side * p.d2, p.h2)
            springs.append(_Spring(0, r_a, j, r_b, 0, p.k2y, p.c2y))
            springs.append(_Spring(0, r_a, j, r_b, 1, p.k2z, p.c2z))
    for k in range(4):  # primary: bogie ↔ wheelset k, at the wheelset centre height
        j = 1 if k < 2 else 2
        dx = p.d if k % 2 == 0 else -p.d
        for side in (1.0, -1.0):
            r_a = (dx, side * p.d1, -p.h3)
            r_b = (0.0, side * p.d1, 0.0)
            springs.append(_Spring(j, r_a, 3 + k, r_b, 0, p.k1y, p.c1y))
            springs.append(_Spring(j, r_a, 3 + k, r_b, 1, p.k1z, p.c1z))
    return springs


def spring_rows(params: VehicleParams):
    """The elongation rows ``B`` and the stiffness and damping of every spring–damper.

    Parameters
    ----------
    params : VehicleParams

    Returns
    -------
    B : ndarray, shape (n_springs, 27)
        ``δ = B q`` with ``q = (x, u_w)``: elongation of each spring (upper point minus lower point
        along its direction).
    k : ndarray, shape (n_springs,)
        Stiffness [N/m].
    c : ndarray, shape (n_springs,)
        Damping [N s/m].
    """
    bodies = _bodies(params)
    springs = _springs(params)
    B = np.zeros((len(springs), N_FREE + N_WHEELSET))
    for i, sp in enumerate(springs):
        first_a, n_a, _ = bodies[sp.a]
        first_b, n_b, _ = bodies[sp.b]
        B[i, first_a:first_a + n_a] += _rigid_point_rows(sp.r_a, n_a)[sp.direction]
        B[i, first_b:first_b + n_b] -= _rigid_point_rows(sp.r_b, n_b)[sp.direction]
    k = np.array([sp.k for sp in springs])
    c = np.array([sp.c for sp in springs])
    return B, k, c


@dataclass(frozen=True)
class VehicleMatrices:
    """Linear maps of one car, for the stepping kernel and for a monolithic solver.

    Equation of motion of the free DOFs ``x`` (15) under the wheelset motion ``u_w`` (12)::

        M ẍ + C ẋ + K x = −K_vw u_w − C_vw u̇_w

    Wheel forces on the rail, per wheelset ``(Fy [N], Mx [N m], Fz [N, positive down])``::

        F_s = f_static + K_fv x + C_fv ẋ + K_fw u_w + C_fw u̇_w
        F   = F_s + inertia_sign * inertia * ü_w        (element-wise)

    Attributes
    ----------
    M, C, K : ndarray, shape (15, 15)
        Mass, damping and stiffness of the free DOFs (symmetric).
    K_vw, C_vw : ndarray, shape (15, 12)
        Coupling of the free DOFs to the wheelset DOFs.
    K_ww, C_ww : ndarray, shape (12, 12)
        Suspension stiffness and damping seen by the wheelset DOFs.
    f_static : ndarray, shape (12,)
        Static wheel forces: ``(0, 0, g (m_c/4 + m_t/2 + m_w))`` per wheelset.
    K_fv, C_fv : ndarray, shape (12, 15)
        Wheel forces per unit free displacement/velocity (``= −S K_vwᵀ``, ``−S C_vwᵀ``).
    K_fw, C_fw : ndarray, shape (12, 12)
        Wheel forces per unit wheelset displacement/velocity (``= −S K_ww``, ``−S C_ww``).
    inertia : ndarray, shape (12,)
        ``(m_w, J_wx, m_w)`` per wheelset, the mass a carrier takes on itself [kg, kg m², kg].
    inertia_sign : ndarray, shape (12,)
        ``(−1, −1, +1)`` per wheelset.

    Notes
    -----
    ``S = diag(1, 1, −1)`` per wheelset turns the suspension force on the wheelset (+z up) into
    what the wheelset exerts on the rail (wheel load positive down).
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

    @property
    def M_fw(self) -> np.ndarray:
        """``inertia_sign * inertia``, shape (12,): the diagonal of the wheel-force inertia map."""
        return self.inertia_sign * self.inertia

    def excitation(self, u_w, v_w):
        """``−K_vw u_w − C_vw u̇_w``, shape (15,) or (15, n_batch)."""
        return -(self.K_vw @ u_w) - self.C_vw @ v_w

    def forces(self, x, v, u_w, v_w, a_w):
        """Wheel forces ``(F, F_s)``, each shape (12,) (or (12, n_batch) for batched states)."""
        f_static = self.f_static if np.ndim(x) == 1 else self.f_static[:, None]
        m_fw = self.M_fw if np.ndim(x) == 1 else self.M_fw[:, None]
        F_s = f_static + self.K_fv @ x + self.C_fv @ v + self.K_fw @ u_w + self.C_fw @ v_w
        return F_s + m_fw * a_w, F_s


def vehicle_matrices(params: VehicleParams) -> VehicleMatrices:
    """Assemble :class:`VehicleMatrices` from the geometry of the suspension.

    Parameters
    ----------
    params : VehicleParams

    Returns
    -------
    VehicleMatrices
    """
    p = params
    B, k, c = spring_rows(p)
    K_full = B.T @ (k[:, None] * B)
    C_full = B.T @ (c[:, None] * B)
    K_full = 0.5 * (K_full + K_full.T)  # exact symmetry (the products round differently)
    C_full = 0.5 * (C_full + C_full.T)
    v, w = slice(0, N_FREE), slice(N_FREE, N_FREE + N_WHEELSET)
    body = [p.m_c, p.J_cx, p.J_cz, p.m_c, p.J_cy]  # (y, θ, ψ, z, φ)
    bogie = [p.m_t, p.J_tx, p.J_tz, p.m_t, p.J_ty]
    M = np.diag(body + bogie + bogie).astype(float)
    sign = np.tile([1.0, 1.0, -1.0], 4)
    f_static = np.tile([0.0, 0.0, p.g * (p.m_c / 4.0 + p.m_t / 2.0 + p.m_w)], 4)
    inertia = np.tile([p.m_w, p.J_wx, p.m_w], 4)
    return VehicleMatrices(
        M=M,
        C=C_full[v, v].copy(),
        K=K_full[v, v].copy(),
        K_vw=K_full[v, w].copy(),
        C_vw=C_full[v, w].copy(),
        K_ww=K_full[w, w].copy(),
        C_ww=C_full[w, w].copy(),
        f_static=f_static,
        K_fv=-sign[:, None] * K_full[w, v],
        C_fv=-sign[:, None] * C_full[w, v],
        K_fw=-sign[:, None] * K_full[w, w],
        C_fw=-sign[:, None] * C_full[w, w],
        inertia=inertia,
        inertia_sign=np.tile([-1.0, -1.0, 1.0], 4),
    )
