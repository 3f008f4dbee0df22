"""Three-dimensional Euler–Bernoulli beam elements and the finite-element model of one span.

Each node carries six DOFs in the order ``(u, v, w, θx, θy, θz)``: axial, lateral and vertical
displacement, and the rotations about x, y, z (right-hand rule). With this rule the bending
rotations are

    dv/dx = +θz   (lateral plane x–y),     dw/dx = −θy   (vertical plane x–z).

The section is doubly symmetric with its shear centre at the centroid, so the four families
(axial, lateral bending, vertical bending, torsion) decouple. Element matrices are the standard
ones (Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, §5.6 and §11.5; Bathe,
*Finite Element Procedures*, Ex. 5.17): Hermite cubics for bending, linear shape functions for
the axial displacement and the twist, consistent masses. Rotary inertia of the bending planes
is neglected (Euler–Bernoulli).

This module knows nothing about contacts or time stepping; :mod:`.kernel` builds on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: DOF names in their order at a node.
NODE_DOFS = ("u", "v", "w", "theta_x", "theta_y", "theta_z")
U, V, W, TX, TY, TZ = range(6)

#: DOFs held at the first node of a span (x, y, z, θx) and at its last node (y, z, θx).
START_SUPPORT = (U, V, W, TX)
END_SUPPORT = (V, W, TX)

#: Mode families and the node DOFs whose kinetic energy identifies them.
MODE_KINDS = {
    "axial": (U,),
    "lateral": (V, TZ),
    "vertical": (W, TY),
    "torsional": (TX,),
}

# Cubic Hermite shape functions N_k(ξ) = Σ_p c[k, p] ξ^p on ξ ∈ [0, 1] (the factors of the
# element length multiply N2 and N4 at use): N1 = 1 − 3ξ² + 2ξ³, N2 = L(ξ − 2ξ² + ξ³),
# N3 = 3ξ² − 2ξ³, N4 = L(−ξ² + ξ³).
HERMITE = np.array(
    [
        [1.0, 0.0, -3.0, 2.0],
        [0.0, 1.0, -2.0, 1.0],
        [0.0, 0.0, 3.0, -2.0],
        [0.0, 0.0, -1.0, 1.0],
    ]
)
# Linear shape functions 1 − ξ and ξ, padded to cubic coefficients.
LINEAR = np.array([[1.0, -1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class Section:
    """Section properties of a straight prismatic beam.

    Parameters
    ----------
    m : float
        Mass per length [kg/m] (``ρA``).
    EA : float
        Axial stiffness [N].
    EI_y : float
        Bending stiffness about y, i.e. for vertical deflection w [N·m²].
    EI_z : float
        Bending stiffness about z, i.e. for lateral deflection v [N·m²].
    GI_t : float
        Torsional stiffness [N·m²].
    J_x : float
        Torsional mass moment of inertia per length [kg·m²/m] (``ρI₀``).
    """

    m: float
    EA: float
    EI_y: float
    EI_z: float
    GI_t: float
    J_x: float


def _bending(EI, m, L):
    """Stiffness and consistent mass of one bending plane on ``(d1, d1', d2, d2')``, shape (4, 4)."""
    k = (EI / L**3) * np.array(
        [
            [12.0, 6 * L, -12.0, 6 * L],
            [6 * L, 4 * L**2, -6 * L, 2 * L**2],
            [-12.0, -6 * L, 12.0, -6 * L],
            [6 * L, 2 * L**2, -6 * L, 4 * L**2],
        ]
    )
    mm = (m * L / 420.0) * np.array(
        [
            [156.0, 22 * L, 54.0, -13 * L],
            [22 * L, 4 * L**2, 13 * L, -3 * L**2],
            [54.0, 13 * L, 156.0, -22 * L],
            [-13 * L, -3 * L**2, -22 * L, 4 * L**2],
        ]
    )
    return k, mm


def element_matrices(section: Section, L: float):
    """Stiffness and consistent mass of one 3D Euler–Bernoulli element.

    Parameters
    ----------
    section : Section
    L : float
        Element length [m].

    Returns
    -------
    K, M : ndarray, shape (12, 12)
        On the DOFs ``(u, v, w, θx, θy, θz)`` of node 1 then node 2.
    """
    K = np.zeros((12, 12))
    M = np.zeros((12, 12))
    bar = np.array([[1.0, -1.0], [-1.0, 1.0]])
    bar_mass = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6.0
    axial = [U, 6 + U]
    K[np.ix_(axial, axial)] = section.EA / L * bar
    M[np.ix_(axial, axial)] = section.m * L * bar_mass
    twist = [TX, 6 + TX]
    K[np.ix_(twist, twist)] = section.GI_t / L * bar
    M[np.ix_(twist, twist)] = section.J_x * L * bar_mass
    # Lateral plane: (v, θz) with θz = +dv/dx, the textbook matrices as they are.
    lateral = [V, TZ, 6 + V, 6 + TZ]
    k, mm = _bending(section.EI_z, section.m, L)
    K[np.ix_(lateral, lateral)] = k
    M[np.ix_(lateral, lateral)] = mm
    # Vertical plane: (w, θy) with θy = −dw/dx, so the slope DOFs change sign.
    vertical = [W, TY, 6 + W, 6 + TY]
    flip = np.diag([1.0, -1.0, 1.0, -1.0])
    k, mm = _bending(section.EI_y, section.m, L)
    K[np.ix_(vertical, vertical)] = flip @ k @ flip
    M[np.ix_(vertical, vertical)] = flip @ mm @ flip
    return K, M


@dataclass(frozen=True)
class SpanModel:
    """Finite-element model of one simply supported span, reduced to its free DOFs.

    Attributes
    ----------
    length : float
        Span length [m].
    n_elements : int
    K, M : ndarray, shape (n_free, n_free)
        Stiffness and consistent mass on the free DOFs.
    free : ndarray of int, shape (n_free,)
        Index of each free DOF in the full list of ``6 (n_elements + 1)`` node DOFs.
    point_coefficients : ndarray, shape (n_elements, 4, 3, n_free)
        Polynomial coefficients of the centroid motion inside each element:
        ``(Y, θ, Z)(ξ) = Σ_p ξ^p point_coefficients[e, p] @ u_free``, with ξ ∈ [0, 1] the local
        coordinate of the element.
    """

    length: float
    n_elements: int
    K: np.ndarray
    M: np.ndarray
    free: np.ndarray
    point_coefficients: np.ndarray

    @property
    def n_free(self) -> int:
        return self.free.size

    @property
    def element_length(self) -> float:
        return self.length / self.n_elements

    def kind_fractions(self, vectors):
        """Share of the kinetic energy of each mode family in each vector.

        Parameters
        ----------
        vectors : ndarray, shape (n_free, n_vectors)

        Returns
        -------
        ndarray, shape (len(MODE_KINDS), n_vectors)
            Rows in the order of :data:`MODE_KINDS`; each column sums to one.
        """
        node_dof = self.free % 6
        energy = vectors * (self.M @ vectors)
        shares = np.array(
            [energy[np.isin(node_dof, dofs)].sum(axis=0) for dofs in MODE_KINDS.values()]
        )
        return shares / shares.sum(axis=0)


def n_non_axial_modes(n_elements: int) -> int:
    """Number of non-axial natural modes of a span of ``n_elements`` elements.

    The section is doubly symmetric with the shear centre at the centroid, so the axial DOFs ``u``
    decouple from the others: a span has one non-axial mode per free DOF other than ``u``, i.e.
    ``5 (n_elements + 1)`` minus the non-axial support conditions (3 at each end): ``5 n − 1``.

    Parameters
    ----------
    n_elements : int
        Elements per span (>= 1).

    Returns
    -------
    int
    """
    held = sum(1 for d in START_SUPPORT + END_SUPPORT if d != U)
    return (len(NODE_DOFS) - 1) * (n_elements + 1) - held


def assemble_span(section: Section, length: float, n_elements: int) -> SpanModel:
    """Assemble one span of ``n_elements`` equal elements with the supports of the paper.

    Parameters
    ----------
    section : Section
    length : float
        Span length [m].
    n_elements : int

    Returns
    -------
    SpanModel
    """
    n_nodes = n_elements + 1
    n_all = 6 * n_nodes
    L = length / n_elements
    Ke, Me = element_matrices(section, L)
    K = np.zeros((n_all, n_all))
    M = np.zeros((n_all, n_all))
    for e in range(n_elements):
        sl = slice(6 * e, 6 * e + 12)
        K[sl, sl] += Ke
        M[sl, sl] += Me
    fixed = [d for d in START_SUPPORT] + [6 * (n_nodes - 1) + d for d in END_SUPPORT]
    free = np.setdiff1d(np.arange(n_all), fixed)

    # Centroid motion inside element e: Y from (v, θz), Z from (w, −θy), θ from θx (linear).
    coeff = np.zeros((n_elements, 4, 3, n_all))
    for e in range(n_elements):
        i, j = 6 * e, 6 * (e + 1)
        coeff[e, :, 0, i + V] = HERMITE[0]
        coeff[e, :, 0, i + TZ] = L * HERMITE[1]
        coeff[e, :, 0, j + V] = HERMITE[2]
        coeff[e, :, 0, j + TZ] = L * HERMITE[3]
        coeff[e, :, 1, i + TX] = LINEAR[0]
        coeff[e, :, 1, j + TX] = LINEAR[1]
        coeff[e, :, 2, i + W] = HERMITE[0]
        coeff[e, :, 2, i + TY] = -L * HERMITE[1]
        coeff[e, :, 2, j + W] = HERMITE[2]
        coeff[e, :, 2, j + TY] = -L * HERMITE[3]
    return SpanModel(
        length=float(length),
        n_elements=int(n_elements),
        K=K[np.ix_(free, free)],
        M=M[np.ix_(free, free)],
        free=free,
        point_coefficients=coeff[..., free],
    )
