"""One rail car with 15 degrees of freedom: matrices from geometry, wheel loads, Newmark stepping.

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
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np

from ..linalg import eigh_generalized
from ..newmark import Newmark

_log = logging.getLogger(__name__)

#: Names of the 15 free DOFs, in kernel order.
DOF_NAMES = tuple(
    f"{body}.{dof}"
    for body in ("body", "bogie[1]", "bogie[2]")
    for dof in ("y", "roll", "yaw", "z", "pitch")
)
#: Names of the 12 prescribed wheelset DOFs, in kernel order.
WHEELSET_DOF_NAMES = tuple(f"wheelset[{k}].{dof}" for k in range(1, 5) for dof in ("y", "roll", "z"))
#: Names of the 12 wheel forces, in kernel order (same order as the wheelset DOFs).
FORCE_NAMES = tuple(f"wheelset[{k}].{f}" for k in range(1, 5) for f in ("Fy", "Mx", "Fz"))

N_FREE = 15
N_WHEELSET = 12

_BODY_DOFS = 5  # (y, θ, ψ, z, φ)
_WHEELSET_DOFS = 3  # (y, θ, z)

_UNITS = {
    "m_c": "kg", "J_cx": "kg m^2", "J_cy": "kg m^2", "J_cz": "kg m^2",
    "m_t": "kg", "J_tx": "kg m^2", "J_ty": "kg m^2", "J_tz": "kg m^2",
    "m_w": "kg", "J_wx": "kg m^2",
    "k1z": "N/m", "k1y": "N/m", "c1z": "N s/m", "c1y": "N s/m",
    "k2z": "N/m", "k2y": "N/m", "c2z": "N s/m", "c2y": "N s/m",
    "s": "m", "d": "m", "d1": "m", "d2": "m", "b": "m",
    "h1": "m", "h2": "m", "h3": "m", "L_c": "m", "g": "m/s^2",
}
_POSITIVE = (
    "m_c", "J_cx", "J_cy", "J_cz", "m_t", "J_tx", "J_ty", "J_tz", "m_w", "J_wx",
    "k1z", "k1y", "k2z", "k2y", "s", "d", "d1", "d2", "b", "L_c",
)
_NON_NEGATIVE = ("c1z", "c1y", "c2z", "c2y", "g")


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of one car, SI units; names are the FMI parameter names of ``Vehicle.fmu``.

    Stiffness and damping are per side: one spring (damper) on each side of a wheelset (primary)
    or of a bogie (secondary).

    Parameters
    ----------
    m_c, J_cx, J_cy, J_cz : float
        Car body mass [kg] and roll, pitch, yaw mass moments [kg m²].
    m_t, J_tx, J_ty, J_tz : float
        Bogie mass [kg] and roll, pitch, yaw mass moments [kg m²].
    m_w, J_wx : float
        Wheelset mass [kg] and roll mass moment [kg m²].
    k1z, k1y, c1z, c1y : float
        Primary vertical/lateral stiffness [N/m] and damping [N s/m], per side.
    k2z, k2y, c2z, c2y : float
        Secondary vertical/lateral stiffness [N/m] and damping [N s/m], per side.
    s : float
        Half-distance of the bogie pivots [m].
    d : float
        Half wheelbase of a bogie [m].
    d1, d2 : float
        Lateral half-span of the primary and secondary suspension [m].
    b : float
        Half-span of the wheel–rail contact points [m] (carried for the FMI interface; the
        kernel does not use it).
    h1 : float
        Height of the body's centre of gravity above the secondary suspension [m].
    h2 : float
        Height of the secondary suspension above the bogie centre [m].
    h3 : float
        Height of the bogie centre above the wheelset centre [m] (may be negative).
    L_c : float
        Length of the car [m]; the front end is ``L_c/2`` ahead of the body centre.
    g : float
        Gravitational acceleration [m/s²].
    """

    m_c: float
    J_cx: float
    J_cy: float
    J_cz: float
    m_t: float
    J_tx: float
    J_ty: float
    J_tz: float
    m_w: float
    J_wx: float
    k1z: float
    k1y: float
    c1z: float
    c1y: float
    k2z: float
    k2y: float
    c2z: float
    c2y: float
    s: float
    d: float
    d1: float
    d2: float
    b: float
    h1: float
    h2: float
    h3: float
    L_c: float
    g: float

    def __post_init__(self):
        self.validate()

    def validate(self):
        """Reject non-finite values, non-positive masses/inertias/stiffnesses/lengths and negative dampings.

        Raises
        ------
        ValueError
            With a message naming the parameter, e.g. ``"k1z must be positive, got -3.0 N/m"``.
        """
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            unit = _UNITS[f.name]
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{f.name} must be finite, got {value} {unit}")
            if f.name in _POSITIVE and not value > 0:
                raise ValueError(f"{f.name} must be positive, got {value} {unit}")
            if f.name in _NON_NEGATIVE and value < 0:
                raise ValueError(f"{f.name} must be non-negative, got {value} {unit}")
        if not self.d < self.s:
            raise ValueError(
                f"d must be smaller than s (wheelsets of the two bogies may not overlap), "
                f"got d = {self.d} m, s = {self.s} m"
            )
        if not self.s + self.d <= 0.5 * self.L_c:
            raise ValueError(
                f"L_c must be at least 2 (s + d) = {2 * (self.s + self.d)} m so that every "
                f"wheelset is under the car, got {self.L_c} m"
            )

    def replace(self, **changes) -> "VehicleParams":
        """A copy with some parameters changed (validated)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` in field order."""
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameter names in field order (= the FMI parameter names)."""
        return tuple(f.name for f in dataclasses.fields(cls))


# ICE-3, paper Table 2 ("Major parameters of the vehicle"). Stiffnesses are printed in kN/m but are
# N/m (docs/model.md: 1.04e9 N/m would put bogie bounce near 180 Hz); dampings are kN s/m as printed.
TRACTOR = VehicleParams(
    m_c=48_000.0,      # Table 2, M_c, mass of body [kg]
    J_cx=115_000.0,    # Table 2, roll mass moment of body [kg m²]
    J_cy=2.7e6,        # Table 2, pitch mass moment of body [kg m²]
    J_cz=2.7e6,        # Table 2, yaw mass moment of body [kg m²]
    m_t=3200.0,        # Table 2, M_t, mass of bogie [kg]
    J_tx=3200.0,       # Table 2, roll mass moment of bogie [kg m²]
    J_ty=7200.0,       # Table 2, pitch mass moment of bogie [kg m²]
    J_tz=6800.0,       # Table 2, yaw mass moment of bogie [kg m²]
    m_w=2400.0,        # Table 2, m_w, mass of wheel-pair [kg]
    J_wx=1200.0,       # Table 2, roll mass moment of wheel-pair [kg m²]
    k1z=1.04e6,        # Table 2, 1 040 000 "kN/m" read as N/m, per side
    k1y=3.0e6,         # Table 2, 3 000 000 "kN/m" read as N/m, per side
    c1z=5.0e4,         # Table 2, 50 kN s/m, per side
    c1y=3.0e4,         # Table 2, 30 kN s/m, per side
    k2z=4.0e5,         # Table 2, 400 000 "kN/m" read as N/m, per side
    k2y=4.8e5,         # Table 2, 480 000 "kN/m" read as N/m, per side
    c2z=6.0e4,         # Table 2, 60 kN s/m, per side
    c2y=3.0e4,         # Table 2, 30 kN s/m, per side
    s=17.375 / 2.0,    # Table 2, half-distance of two bogies [m]
    d=1.25,            # Table 2, half-distance of two wheel-pairs [m]
    d1=1.0,            # Table 2, half-span of the 1st suspension [m]
    d2=0.95,           # Table 2, half-span of the 2nd suspension [m]
    b=1.496 / 2.0,     # Table 2, half-span of the wheel-pair [m]
    h1=0.8,            # Table 2, height of body above 2nd suspension [m]
    h2=0.30,           # Table 2, height of 2nd suspension above bogie [m]
    h3=-0.05,          # Table 2, height of bogie above wheel-pair [m]
    L_c=24.775,        # Table 2, full length of vehicle [m]
    g=9.81,            # standard gravity (not in the paper) [m/s²]
)

TRAILER = VehicleParams(
    m_c=44_000.0,      # Table 2, mass of body [kg]
    J_cx=100_000.0,    # Table 2, roll mass moment of body [kg m²]
    J_cy=2.7e6,        # Table 2, pitch mass moment of body [kg m²]
    J_cz=2.7e6,        # Table 2, yaw mass moment of body [kg m²]
    m_t=2400.0,        # Table 2, mass of bogie [kg]
    J_tx=2400.0,       # Table 2, roll mass moment of bogie [kg m²]
    J_ty=7200.0,       # Table 2, pitch mass moment of bogie [kg m²]
    J_tz=6800.0,       # Table 2, yaw mass moment of bogie [kg m²]
    m_w=2400.0,        # Table 2, mass of wheel-pair [kg]
    J_wx=1200.0,       # Table 2, roll mass moment of wheel-pair [kg m²]
    k1z=7.0e5,         # Table 2, 700 000 "kN/m" read as N/m, per side
    k1y=5.0e6,         # Table 2, 5 000 000 "kN/m" read as N/m, per side
    c1z=5.0e4,         # Table 2, 50 kN s/m, per side
    c1y=3.0e4,         # Table 2, 30 kN s/m, per side
    k2z=3.0e5,         # Table 2, 300 000 "kN/m" read as N/m, per side
    k2y=5.6e5,         # Table 2, 560 000 "kN/m" read as N/m, per side
    c2z=6.0e4,         # Table 2, 60 kN s/m, per side
    c2y=2.5e4,         # Table 2, 25 kN s/m, per side
    s=17.375 / 2.0,    # Table 2 [m]
    d=1.25,            # Table 2 [m]
    d1=1.0,            # Table 2 [m]
    d2=0.95,           # Table 2 [m]
    b=1.496 / 2.0,     # Table 2 [m]
    h1=0.8,            # Table 2 [m]
    h2=0.20,           # Table 2, height of 2nd suspension above bogie [m]
    h3=0.10,           # Table 2, height of bogie above wheel-pair [m]
    L_c=24.775,        # Table 2 [m]
    g=9.81,            # standard gravity [m/s²]
)

PRESETS = {"tractor": TRACTOR, "trailer": TRAILER}


# --------------------------------------------------------------------------------------------------
# Geometry → matrices
# --------------------------------------------------------------------------------------------------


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


def wheelset_offsets(params: VehicleParams) -> np.ndarray:
    """Distance of each wheelset behind the car's front end [m], shape (4,).

    The front end is ``L_c/2`` ahead of the body centre; wheelset ``k`` sits at ``x_k`` =
    ``s + d, s − d, −s + d, −s − d`` from it, so the offsets are ``L_c/2 − x_k``.
    """
    p = params
    x = np.array([p.s + p.d, p.s - p.d, -p.s + p.d, -p.s - p.d])
    return 0.5 * p.L_c - x


# --------------------------------------------------------------------------------------------------
# Modes on a rigid track
# --------------------------------------------------------------------------------------------------

_MOTION_WORDS = {"y": "lateral", "roll": "roll", "yaw": "yaw", "z": "bounce", "pitch": "pitch"}


@dataclass(frozen=True)
class Mode:
    """One natural mode of the car on a rigid track.

    Attributes
    ----------
    frequency_hz : float
        Undamped natural frequency [Hz].
    damping_ratio : float
        Modal damping ratio ``φᵀCφ / (2 ω φᵀMφ)`` (values above 1: the mode is overdamped).
    description : str
        Dominant motion, e.g. ``"body bounce"``, ``"body lateral/roll"``, ``"bogie pitch (in phase)"``.
    shape : ndarray, shape (15,)
        Mode shape, mass-normalised, largest component positive.
    energy_share : ndarray, shape (15,)
        Share of each DOF in the modal kinetic energy (sums to 1).
    """

    frequency_hz: float
    damping_ratio: float
    description: str
    shape: np.ndarray
    energy_share: np.ndarray


def _describe(shape, share):
    """Name a mode by the body and motion types that carry most of its kinetic energy."""
    share5 = share.reshape(3, _BODY_DOFS)
    motions = ("y", "roll", "yaw", "z", "pitch")
    body_share = share5[0]
    bogie_share = share5[1] + share5[2]
    candidates = [("body", m, body_share[i]) for i, m in enumerate(motions)]
    candidates += [("bogie", m, bogie_share[i]) for i, m in enumerate(motions)]
    candidates.sort(key=lambda t: -t[2])
    who, motion, _ = candidates[0]
    words = [_MOTION_WORDS[motion]]
    second = candidates[1]
    if second[0] == who and second[2] > 0.2:
        words.append(_MOTION_WORDS[second[1]])
    text = f"{who} {'/'.join(words)}"
    if who == "bogie":
        i = motions.index(motion)
        a1, a2 = shape[5 + i], shape[10 + i]
        if min(abs(a1), abs(a2)) > 0.2 * max(abs(a1), abs(a2)):
            text += " (in phase)" if a1 * a2 > 0 else " (anti-phase)"
        else:
            text += " (front)" if abs(a1) > abs(a2) else " (rear)"
    return text


def eigen(params: VehicleParams) -> list[Mode]:
    """Natural frequencies and mode types of the car on a rigid track (``u_w = 0``).

    Parameters
    ----------
    params : VehicleParams

    Returns
    -------
    list of Mode
        15 modes, sorted by frequency.

    Notes
    -----
    Undamped modes of ``(K, M)``; the damping ratio is the diagonal modal estimate (the suspension
    damping is not proportional, so it is an estimate; the bogie bounce modes come out overdamped).
    """
    mats = vehicle_matrices(params)
    w2, phi = eigh_generalized(mats.K, mats.M)
    modes = []
    for i in np.argsort(w2):
        shape = phi[:, i]
        shape = shape * np.sign(shape[np.argmax(np.abs(shape))])
        omega = math.sqrt(max(w2[i], 0.0))
        zeta = float(shape @ mats.C @ shape) / (2.0 * omega) if omega > 0 else math.inf
        energy = np.diag(mats.M) * shape**2
        share = energy / energy.sum()
        modes.append(Mode(omega / (2 * math.pi), zeta, _describe(shape, share), shape, share))
    return modes


# --------------------------------------------------------------------------------------------------
# Time stepping
# --------------------------------------------------------------------------------------------------


class VehicleModel:
    """Newmark stepping of one car under prescribed wheelset motion.

    Parameters
    ----------
    params : VehicleParams
    h : float
        Step size [s].

    Attributes
    ----------
    displacement, velocity, acceleration : ndarray, shape (15,)
        State of the free DOFs at the current time (views into the kernel's buffers; do not keep
        them across :meth:`set_state`, which copies values into them).
    wheelset_displacement, wheelset_velocity, wheelset_acceleration : ndarray, shape (12,)
        The wheelset motion last given to :meth:`reset` or :meth:`step`.

    Notes
    -----
    A step is one (57 × 69) matrix product into a preallocated buffer: the Newmark recurrence of
    :class:`fmus.newmark.Newmark` with the excitation and the wheel-force map folded in. It
    allocates nothing.
    """

    #: Layout of the state vector z: x, ẋ, ẍ (15 each), then u_w, u̇_w, ü_w (12 each).
    _X, _V, _A = slice(0, 15), slice(15, 30), slice(30, 45)
    _UW, _VW, _AW = slice(45, 57), slice(57, 69), slice(69, 81)

    def __init__(self, params: VehicleParams, h: float):
        params.validate()
        self.params = params
        self.matrices = vehicle_matrices(params)
        m = self.matrices
        self._z = np.zeros(3 * N_FREE + 3 * N_WHEELSET)
        self.displacement = self._z[self._X]
        self.velocity = self._z[self._V]
        self.acceleration = self._z[self._A]
        self.wheelset_displacement = self._z[self._UW]
        self.wheelset_velocity = self._z[self._VW]
        self.wheelset_acceleration = self._z[self._AW]
        self._wheel_q = self._z[45:69]  # (u_w, u̇_w)
        self._excitation_map = -np.hstack([m.K_vw, m.C_vw])
        self._force_map_x = np.hstack([m.K_fv, m.C_fv])  # over (x, ẋ)
        self._force_map_w = np.hstack([m.K_fw, m.C_fw])  # over (u_w, u̇_w)
        self._m_fw = m.M_fw
        self._excitation = np.zeros(N_FREE)
        self._next = np.zeros(3 * N_FREE + N_WHEELSET)  # (x, ẋ, ẍ) at the step end, then F_s
        self._forces_s = np.zeros(N_WHEELSET)
        self._forces = np.zeros(N_WHEELSET)
        self._forces_s_view = self._forces_s.view()
        self._forces_s_view.flags.writeable = False
        self._forces_view = self._forces.view()
        self._forces_view.flags.writeable = False
        self._newmark = None
        self.set_step_size(h)
        self.reset()

    @property
    def h(self) -> float:
        """Step size [s]."""
        return self._newmark.h

    def set_step_size(self, h: float):
        """Change the step size (rebuilds the Newmark constants; keeps the state).

        Raises
        ------
        ValueError
            If ``h`` is not a positive finite number.
        """
        m = self.matrices
        self._newmark = Newmark(m.M, m.C, m.K, h)
        # One step is one linear map of z[:69] = (x, ẋ, ẍ, u_w, u̇_w) at the step end's wheelset
        # motion: (x, ẋ, ẍ)' = T (x, ẋ, ẍ) + P E (u_w, u̇_w) (fmus.newmark's recurrence with the
        # excitation E), and F_s' = f_static + F_x (x', ẋ') + F_w (u_w, u̇_w).
        T, P = self._newmark.transition, self._newmark.load_map
        PE = P @ self._excitation_map
        state_rows = np.hstack([T, PE])  # (45, 69)
        force_rows = self._force_map_x @ state_rows[:2 * N_FREE]
        force_rows[:, 3 * N_FREE:] += self._force_map_w
        self._step_map = np.vstack([state_rows, force_rows])  # (57, 69)
        _log.debug("vehicle kernel: Newmark constants for h = %g s", h)

    def reset(self, u_w=None, v_w=None, a_w=None):
        """Back to static equilibrium under the given wheelset motion (default: at rest).

        The free DOFs start at rest, ``x = ẋ = 0``; the acceleration satisfies the equation of
        motion, so a non-zero initial wheelset displacement starts a transient.

        Parameters
        ----------
        u_w, v_w, a_w : array_like, shape (12,), optional
            Wheelset displacement, velocity, acceleration at the start (default zero).
        """
        self._z[:] = 0.0
        for target, value in (
            (self.wheelset_displacement, u_w),
            (self.wheelset_velocity, v_w),
            (self.wheelset_acceleration, a_w),
        ):
            if value is not None:
                target[:] = value
        np.matmul(self._excitation_map, self._wheel_q, out=self._excitation)
        self.acceleration[:] = self._newmark.initial_acceleration(
            self._excitation, self.displacement, self.velocity
        )
        self._update_forces()

    def step(self, u_w, v_w, a_w):
        """Advance one step of size :attr:`h` under the wheelset motion at the step end.

        Parameters
        ----------
        u_w, v_w, a_w : array_like, shape (12,)
            Wheelset displacement, velocity and acceleration at the step end, per wheelset
            ``(y [m], θ [rad], z [m])`` and their rates.
        """
        z = self._z
        z[self._UW] = u_w
        z[self._VW] = v_w
        z[self._AW] = a_w
        nxt = self._next
        np.matmul(self._step_map, z[:69], out=nxt)
        z[:45] = nxt[:45]
        np.add(nxt[45:], self.matrices.f_static, out=self._forces_s)
        np.multiply(self._m_fw, self.wheelset_acceleration, out=self._forces)
        self._forces += self._forces_s

    def _update_forces(self):
        np.matmul(self._force_map_x, self._z[:30], out=self._forces_s)
        self._forces_s += self._force_map_w @ self._wheel_q
        self._forces_s += self.matrices.f_static
        np.multiply(self._m_fw, self.wheelset_acceleration, out=self._forces)
        self._forces += self._forces_s

    def wheel_forces(self):
        """What the wheelsets exert on the rail at the current time.

        Returns
        -------
        F : ndarray, shape (12,)
            Per wheelset ``(Fy [N], Mx [N m], Fz [N, positive down])``, including the wheelsets'
            inertia. Read-only view, updated in place by the next step.
        F_s : ndarray, shape (12,)
            The same without the wheelsets' inertia (static share + suspension forces).
        """
        return self._forces_view, self._forces_s_view

    def get_state(self) -> np.ndarray:
        """A copy of the full state: ``(x, ẋ, ẍ, u_w, u̇_w, ü_w)``, shape (81,)."""
        return self._z.copy()

    def set_state(self, state):
        """Restore a state returned by :meth:`get_state` (step size unchanged)."""
        state = np.asarray(state, dtype=float)
        if state.shape != self._z.shape:
            raise ValueError(f"state must have shape {self._z.shape}, got {state.shape}")
        self._z[:] = state
        self._update_forces()
