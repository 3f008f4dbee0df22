"""The bridge: simply supported spans of 3D beams carrying moving contacts.

Pure NumPy (no FMI; SciPy only as an optional speed-up of one solve, :func:`..linalg.solve_spd`,
so that the FMU runs in a host whose Python lacks it). Every span is its own beam (:mod:`.beam`),
solved either in modal coordinates (the lowest ``n_modes`` non-axial modes of a span) or in full
finite-element coordinates (``n_modes = 0``, the reference): the two solver objects of
:mod:`.solvers`, one of which :class:`BridgeKernel` holds. The generalized coordinates of the
bridge are the concatenation of the spans' coordinates, ``n_dof = n_spans · n_per_span``.

This module holds the parameters (:class:`BridgeParams`), the kernel, and the names a master
builds its addresses from (:data:`MONITOR_NAMES`, :data:`CONTACT_MOTION_NAMES`,
:data:`CONTACT_INPUT_NAMES`, :data:`OFF_BRIDGE_X`).

Equation of motion, at the step end ``t_{n+1}`` (paper Eq. 12a for the mass):

    M'(x) q̈ + C q̇ + K q = Σ_c (R_y,cᵀ Fy_c + R_roll,cᵀ Mx_c − R_z,cᵀ Fz_c)
    M'(x) = M + Σ_c [m_c (R_y,c R_y,cᵀ + R_z,c R_z,cᵀ) + J_c R_roll,c R_roll,cᵀ]

where the rows ``R`` map the generalized coordinates to the motion the deck imposes on the
wheelset at contact ``c`` (through the levers ``e``, ``h4``; see ``docs/design.md``)::

    y_w = Y − h4 θ,   θ_w = θ,   z_w = Z + e θ

and the load vector is their transpose, i.e. ``F_Y = Fy``, ``F_Z = −Fz``,
``M_θ = Mx − h4 Fy − e Fz`` on the centroid. Rates at a contact are ``R q̇`` and ``R q̈``
(the paper's form, no convective terms). Newmark average acceleration from ``fmus.newmark``.
"""

from __future__ import annotations

import logging
import math
import numbers
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError
from ..linalg import block_diag, eigh_generalized
from ..newmark import NewmarkCoefficients
from .beam import MODE_KINDS, Section, SpanModel, assemble_span, n_non_axial_modes
from .solvers import FullSolver, ModalSolver, Placement, SpanSolver

logger = logging.getLogger(__name__)

#: The quantities monitored at each span's mid-point (section centroid), in the column order of
#: :meth:`BridgeKernel.monitors`: vertical displacement ``z`` [m] and acceleration ``az`` [m/s²],
#: lateral displacement ``y`` [m] and acceleration ``ay`` [m/s²], roll ``roll`` [rad]. The FMI
#: outputs are ``span[s].mid.<quantity>``; the result channels ``bridge.span<s>.mid.<quantity>``.
MONITOR_NAMES = ("z", "az", "y", "ay", "roll")
#: The deck motion handed to a wheelset at a contact, in the row order of
#: :meth:`BridgeKernel.contact_motion`: displacements ``(y, roll, z)`` [m, rad, m], their rates
#: ``v*`` and accelerations ``a*``. The FMI outputs are ``contact[c].<quantity>``; a vehicle's
#: inputs ``wheelset[k].<quantity>`` are the same quantities.
CONTACT_MOTION_NAMES = ("y", "roll", "z", "vy", "vroll", "vz", "ay", "aroll", "az")
#: What a master gives each contact, in the argument order of :meth:`BridgeKernel.set_contacts`
#: and :meth:`BridgeKernel.step`: position ``x`` [m], loads on the rail ``Fy`` [N], ``Mx`` [N·m],
#: ``Fz`` [N, positive down], and the riding mass ``m`` [kg] and roll inertia ``J`` [kg·m²].
#: The FMI inputs are ``contact[c].<quantity>``.
CONTACT_INPUT_NAMES = ("x", "Fy", "Mx", "Fz", "m", "J")
#: A contact position off the bridge, on rigid ground before its start [m]: the start value of
#: every contact slot, and the position a master gives a slot no wheelset uses. Any position
#: outside ``[0, n_spans · span_length]`` acts the same (zero rows); this is the one the project
#: uses.
OFF_BRIDGE_X = -1000.0

#: unit of each parameter of :class:`BridgeParams`, for messages and documentation
PARAM_UNITS = {
    "n_spans": "",
    "span_length": "m",
    "n_elements": "",
    "m": "kg/m",
    "EI_y": "N·m²",
    "EI_z": "N·m²",
    "GI_t": "N·m²",
    "I_0": "m⁴",
    "rho": "kg/m³",
    "E": "Pa",
    "damping_ratio": "",
    "e": "m",
    "h4": "m",
    "n_modes": "",
}


@dataclass(frozen=True)
class BridgeParams:
    """Parameters of the bridge, named as the FMI parameters of ``Bridge.fmu``.

    Parameters
    ----------
    n_spans : int
        Number of simply supported spans (paper §3.1: three).
    span_length : float
        Length of a span [m] (paper §3.1: 32 m).
    n_elements : int
        Beam elements per span (paper §3.1: 20).
    m : float
        Mass per length [kg/m] (Table 1: 22 197.2 kg/m).
    EI_y : float
        Vertical bending stiffness [N·m²] (Table 1: 377.4 GPa·m⁴).
    EI_z : float
        Lateral bending stiffness [N·m²] (Table 1: 2963.8 GPa·m⁴).
    GI_t : float
        Torsional stiffness [N·m²] (Table 1: 289.8 GPa·m⁴).
    I_0 : float
        Polar second moment of area [m⁴] (Table 1: 96.8 m⁴).
    rho : float
        Density [kg/m³] (assumption, docs/model.md: 2500; area ``A = m/ρ``, torsional mass moment
        per length ``ρ I_0``).
    E : float
        Young's modulus [Pa] for the axial stiffness ``E A`` (assumption, docs/model.md: 34.5 GPa).
    damping_ratio : float
        Rayleigh damping ratio at the first two vertical bending modes of a span (assumption,
        docs/model.md: 1 %, EN 1991-2 Table 6.6).
    e : float
        Track eccentricity [m]: lever of vertical forces and motion (paper Eq. 12e: 2.5 m).
    h4 : float
        Height of the wheelset centre above the centroid [m]: lever of lateral forces and motion
        (paper Eq. 12e: 2.3 m).
    n_modes : int
        Modes per span in modal superposition (lowest frequencies first, axial modes left
        out because no contact loads them), at most the ``5 n_elements − 1`` non-axial modes of
        a span (:func:`.beam.n_non_axial_modes`); 0 selects the full finite-element model. The
        default, 32 (modes up to 443 Hz), agrees with full FE on an 8-car passage with
        contact masses to 0.01 % of the peak mid-span deflection and 0.7–2.8 % of the peak
        mid-span acceleration (measured, ``fmus/bridge/README.md``).
    """

    n_spans: int = 3
    span_length: float = 32.0
    n_elements: int = 20
    m: float = 22197.2
    EI_y: float = 377.4e9
    EI_z: float = 2963.8e9
    GI_t: float = 289.8e9
    I_0: float = 96.8
    rho: float = 2500.0
    E: float = 34.5e9
    damping_ratio: float = 0.01
    e: float = 2.5
    h4: float = 2.3
    n_modes: int = 32


    def __post_init__(self):
        def fail(name, requirement):
            value = getattr(self, name)
            unit = PARAM_UNITS[name]
            shown = f"{value:g}" if isinstance(value, numbers.Real) else repr(value)
            raise ParameterError(name, f"must be {requirement}, got {shown}"
                                       f"{' ' + unit if unit else ''}")

        for f in fields(self):
            value = getattr(self, f.name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                fail(f.name, "a number")
            if not math.isfinite(number):
                fail(f.name, "finite")
        for name, lowest in (("n_spans", 1), ("n_elements", 2), ("n_modes", 0)):
            value = float(getattr(self, name))
            if value != round(value):
                fail(name, "an integer")
            if value < lowest:
                fail(name, f"an integer >= {lowest}")
            object.__setattr__(self, name, int(round(value)))
        for name in ("span_length", "m", "EI_y", "EI_z", "GI_t", "I_0", "rho", "E"):
            if not float(getattr(self, name)) > 0:
                fail(name, "positive")
            object.__setattr__(self, name, float(getattr(self, name)))
        most = n_non_axial_modes(self.n_elements)
        if self.n_modes > most:
            fail("n_modes", f"at most {most} (the non-axial modes of a span with "
                            f"n_elements={self.n_elements})")
        if not 0 <= self.damping_ratio < 1:
            fail("damping_ratio", "in [0, 1)")
        for name in ("damping_ratio", "e", "h4"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def length(self) -> float:
        """Total length of the bridge [m]."""
        return self.n_spans * self.span_length

    def section(self) -> Section:
        """The beam section these parameters describe (``A = m/ρ``, ``J_x = ρ I_0``)."""
        area = self.m / self.rho
        return Section(
            m=self.m,
            EA=self.E * area,
            EI_y=self.EI_y,
            EI_z=self.EI_z,
            GI_t=self.GI_t,
            J_x=self.rho * self.I_0,
        )


@dataclass(frozen=True)
class SpanModes:
    """Natural modes of one span (full finite-element model, no contact masses).

    Attributes
    ----------
    frequencies_hz : ndarray, shape (n_free,)
        Ascending natural frequencies [Hz].
    kinds : tuple of str, length n_free
        ``"vertical"``, ``"lateral"``, ``"torsional"`` or ``"axial"``: the family holding most of
        the mode's kinetic energy.
    shares : ndarray, shape (4, n_free)
        Kinetic-energy share of each family (rows in the order of ``beam.MODE_KINDS``).
    """

    frequencies_hz: np.ndarray
    kinds: tuple
    shares: np.ndarray

    def of_kind(self, kind: str) -> np.ndarray:
        """Frequencies [Hz] of the modes of one family, ascending, shape (n_kind,)."""
        if kind not in MODE_KINDS:
            raise ValueError(f"kind must be one of {tuple(MODE_KINDS)}, got {kind!r}")
        return self.frequencies_hz[np.array([k == kind for k in self.kinds], dtype=bool)]


class ContactRows(NamedTuple):
    """Rows mapping the generalized coordinates to the wheelset motion at contacts.

    Each field has shape ``(n_positions, n_dof)``: ``y_w = y @ q``, ``θ_w = roll @ q``,
    ``z_w = z @ q``; their transposes spread ``Fy``, ``Mx`` and ``−Fz`` onto the coordinates.
    """

    y: np.ndarray
    roll: np.ndarray
    z: np.ndarray


class MonitorRows(NamedTuple):
    """Rows of the centroid motion at each span's mid-point, each shape ``(n_spans, n_dof)``."""

    z: np.ndarray
    y: np.ndarray
    roll: np.ndarray


class BridgeKernel:
    """Multi-span bridge with moving contacts, stepped with Newmark average acceleration.

    Parameters
    ----------
    params : BridgeParams
    n_contacts : int
        Number of contact slots.
    h : float
        Step size [s]; change it later with :meth:`set_step_size`.

    Attributes
    ----------
    solver : SpanSolver
        The coordinates of a span and the solve of a step over them, chosen once from
        ``params.n_modes``: :class:`.solvers.ModalSolver` (``n_modes > 0``) or
        :class:`.solvers.FullSolver` (``n_modes = 0``).
    basis : ndarray, shape (n_free, n_per_span)
        The span's coordinates over its free finite-element DOFs (``solver.basis``).
    n_per_span, n_dof : int
        Coordinates per span and of the whole bridge (``n_spans · n_per_span``).
    alpha, beta : float
        Rayleigh damping ``C = α M + β K`` [1/s, s].

    Notes
    -----
    All spans are identical, so one eigen-analysis serves them all. The state is at rest at
    construction and after :meth:`reset` (the train starts off the bridge).

    Per step: :meth:`set_contacts` (positions at the step end), optionally
    :meth:`contact_motion` (the deck motion there with the current state), then :meth:`step`.
    The kernel assembles the contact loads and the Newmark history terms, which are the same for
    both solvers, and the solver finds the displacement at the step end: in modal form the
    effective matrix is diagonal plus the contact masses' low-rank part, solved with the Woodbury
    identity (one small SPD system over the on-bridge contacts' rows); in full FE form each span
    carrying contact masses solves its own dense system.
    """

    def __init__(self, params: BridgeParams, n_contacts: int, h: float = 1e-3):
        if not isinstance(params, BridgeParams):
            raise TypeError(f"params must be a BridgeParams, got {type(params).__name__}")
        if int(n_contacts) != n_contacts or n_contacts < 1:
            raise ValueError(f"n_contacts must be a positive integer, got {n_contacts!r}")
        self.params = params
        self.n_contacts = int(n_contacts)
        self.n_spans = params.n_spans
        self.span: SpanModel = assemble_span(params.section(), params.span_length, params.n_elements)

        omega2, vectors = eigh_generalized(self.span.K, self.span.M)
        omega2 = np.clip(omega2, 0.0, None)
        shares = self.span.kind_fractions(vectors)
        kinds = tuple(tuple(MODE_KINDS)[i] for i in np.argmax(shares, axis=0))
        self._modes = SpanModes(np.sqrt(omega2) / (2 * np.pi), kinds, shares)

        # Rayleigh damping C = α M + β K with ζ at the first two vertical bending modes.
        w_vert = 2 * np.pi * self._modes.of_kind("vertical")[:2]
        zeta = params.damping_ratio
        self.alpha = 2 * zeta * w_vert[0] * w_vert[1] / (w_vert[0] + w_vert[1])
        self.beta = 2 * zeta / (w_vert[0] + w_vert[1])

        # The span's coordinates and the solve of a step over them, chosen once.
        self.solver: SpanSolver
        if params.n_modes > 0:
            self.solver = ModalSolver(omega2, vectors, self._modes.frequencies_hz, kinds,
                                      self.alpha, self.beta, params.n_modes, self.n_spans,
                                      params.n_elements)
        else:
            self.solver = FullSolver(self.span.M, self.span.K, self._modes.frequencies_hz, kinds,
                                     self.alpha, self.beta, self.n_spans)
        self.basis = self.solver.basis
        self.n_per_span = self.solver.n_per_span
        self.n_dof = self.n_spans * self.n_per_span

        # Row polynomials over one span's coordinates: (n_elements, 4, 3·n) for (y, roll, z).
        e, h4 = params.e, params.h4
        centroid = np.einsum("epjf,fk->epjk", self.span.point_coefficients, self.basis)
        lever = np.array([[1.0, -h4, 0.0], [0.0, 1.0, 0.0], [0.0, e, 1.0]])  # (Y, θ, Z) → wheelset
        self._contact_poly = np.einsum("ij,epjk->epik", lever, centroid).reshape(
            params.n_elements, 4, 3 * self.n_per_span
        )
        self._centroid_poly = centroid.reshape(params.n_elements, 4, 3 * self.n_per_span)

        # Mid-span monitors (centroid; z, y, roll), one span's rows reused on every span.
        mid = self._span_point_rows(np.array([0.5 * params.span_length]), self._centroid_poly)
        mid = mid.reshape(3, self.n_per_span)[[2, 0, 1]]  # (Y, θ, Z) → (z, y, roll)
        self._monitor_rows = mid
        # monitors() as one map from the state (q, q̇, q̈) by span to (span, z|az|y|ay|roll)
        S, n = self.n_spans, self.n_per_span
        monitor_map = np.zeros((3, S, n, S, 5))
        for s in range(S):
            for col, (derivative, row) in enumerate(((0, 0), (2, 0), (0, 1), (2, 1), (0, 2))):
                monitor_map[derivative, s, :, s, col] = mid[row]
        self._monitor_map = monitor_map.reshape(3 * self.n_dof, 5 * S)

        nc, S, n = self.n_contacts, self.n_spans, self.n_per_span
        self._state = np.zeros((3, S, n))  # q, q̇, q̈ per span
        self._state2 = self._state.reshape(3, self.n_dof)
        self._work = np.zeros((4, self.n_dof))  # (q_{n+1}, q, q̇, q̈) of the Newmark update
        # The row polynomials of every element of the bridge, indexed by the global element.
        self._element_poly = np.tile(self._contact_poly, (S, 1, 1))
        self._n_elements_total = S * params.n_elements
        self._inv_le = params.n_elements / params.span_length
        self._x = np.full(nc, -np.inf)
        self._load = np.zeros((3, nc))  # (Fy, Mx, −Fz) by contact
        self._weight = np.zeros((3, nc))  # (m, J, m) by contact
        self._pow = np.ones((nc, 1, 4))
        self._arange = np.arange(nc)
        self._length = params.length
        self._placed = Placement()
        self._place(np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp), np.empty(0))
        self.set_step_size(h)
        logger.debug(
            "bridge kernel: %d spans, %s, %d coordinates per span, alpha=%.4g 1/s, beta=%.4g s",
            S,
            self.solver.label,
            n,
            self.alpha,
            self.beta,
        )

    # ------------------------------------------------------------------ set-up

    def set_step_size(self, h: float) -> None:
        """Prepare the Newmark constants and the contact-free effective matrix for step ``h`` [s]."""
        self.coefficients = NewmarkCoefficients(float(h))
        c = self.coefficients
        self.solver.set_step_size(c)
        self._history = np.array([[c.a0, c.a2, c.a3], [c.a1, c.a4, c.a5]])
        self._update_map = c.update_map()

    @property
    def h(self) -> float:
        """Current step size [s]."""
        return self.coefficients.h

    @property
    def mode_frequencies_hz(self) -> np.ndarray:
        """Natural frequency of each coordinate's mode [Hz], shape (n_per_span,) (full FE: all)."""
        return self.solver.frequencies_hz

    @property
    def mode_kinds(self) -> tuple:
        """Mode family of each coordinate, length n_per_span (full FE: every mode of a span)."""
        return self.solver.kinds

    def modes(self) -> SpanModes:
        """Natural frequencies and mode families of one span (full FE, no contact masses)."""
        return self._modes

    def matrices(self):
        """Mass, damping and stiffness of the bridge alone over the generalized coordinates.

        Returns
        -------
        M, C, K : ndarray, shape (n_dof, n_dof)
            Block diagonal, one block per span (no contact masses).
        """
        blocks = [self.solver.M, self.solver.C, self.solver.K]
        return tuple(block_diag(*([b] * self.n_spans)) for b in blocks)

    # ------------------------------------------------------------------ rows

    def _locate(self, x):
        """Span, element and local coordinate ξ ∈ [0, 1] of positions ``x`` (shape (n,)).

        Off the bridge the span is -1 (and element 0, ξ = 0).
        """
        p = self.params
        n_el = p.n_elements
        on = (x >= 0.0) & (x <= p.length)  # NaN and ±inf fall off the bridge
        all_on = on.all()
        if not all_on:
            self._check_positions(x[~on])
        u = x * self._inv_le
        ge = np.floor(u)
        np.clip(ge, 0, self.n_spans * n_el - 1, out=ge)
        xi = u - ge
        span, elem = np.divmod(ge.astype(np.intp), n_el)
        if not all_on:
            span[~on] = -1
            elem[~on] = 0
            xi[~on] = 0.0
        return span, elem, xi

    def _span_point_rows(self, local_x, poly):
        """Rows over one span's coordinates at span-local positions, shape (n, 3·n_per_span)."""
        le = self.params.span_length / self.params.n_elements
        elem = np.clip(np.floor(local_x / le), 0, self.params.n_elements - 1).astype(np.intp)
        xi = local_x / le - elem
        powers = xi[:, None] ** np.arange(4)
        return np.einsum("cp,cpk->ck", powers, poly[elem])

    def contact_rows(self, x, derivative: int = 0) -> ContactRows:
        """Rows of the wheelset motion at positions ``x`` over all generalized coordinates.

        Parameters
        ----------
        x : array_like, shape (n_positions,)
            Positions from the bridge start [m]; outside ``[0, n_spans·span_length]`` the rows
            are zero (rigid ground).
        derivative : {0, 1, 2}
            The rows of ``∂ⁿ/∂xⁿ`` of the motion at fixed coordinates (the element's cubic
            differentiated; ``∂²/∂x²`` jumps at the nodes).

        Returns
        -------
        ContactRows
            ``y, roll, z``, each shape ``(n_positions, n_dof)``.
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        span, elem, xi = self._locate(x)
        if derivative == 0:
            powers = xi[:, None] ** np.arange(4)
        elif derivative in (1, 2):
            inv_le = self._inv_le
            p0, p1 = np.zeros_like(xi), np.ones_like(xi)
            if derivative == 1:
                powers = np.stack([p0, p1, 2.0 * xi, 3.0 * xi ** 2], axis=1) * inv_le
            else:
                powers = np.stack([p0, p0, 2.0 * p1, 6.0 * xi], axis=1) * inv_le ** 2
        else:
            raise ValueError(f"derivative must be 0, 1 or 2, got {derivative!r}")
        local = np.einsum("cp,cpk->ck", powers, self._contact_poly[elem]).reshape(-1, 3, self.n_per_span)
        rows = np.zeros((x.size, 3, self.n_spans, self.n_per_span))
        on = span >= 0
        rows[np.flatnonzero(on), :, span[on], :] = local[on]
        rows = rows.reshape(x.size, 3, self.n_dof)
        return ContactRows(y=rows[:, 0], roll=rows[:, 1], z=rows[:, 2])

    def monitor_rows(self) -> MonitorRows:
        """Rows of the centroid motion at each span's mid-point.

        Returns
        -------
        MonitorRows
            ``z, y, roll``, each shape ``(n_spans, n_dof)``.
        """
        S, n = self.n_spans, self.n_per_span
        rows = np.zeros((3, S, S, n))
        for s in range(S):
            rows[:, s, s, :] = self._monitor_rows
        rows = rows.reshape(3, S, self.n_dof)
        return MonitorRows(z=rows[0], y=rows[1], roll=rows[2])

    @staticmethod
    def _check_positions(x):
        """Raise ``ValueError`` if a position is NaN or infinite."""
        if not np.all(np.isfinite(x)):
            raise ValueError(f"contact position x must be finite, got {x[~np.isfinite(x)][0]} m")

    # ------------------------------------------------------------------ stepping

    def set_contacts(self, x) -> None:
        """Place the contacts (positions at the end of the next step).

        Parameters
        ----------
        x : array_like, shape (n_contacts,)
            Positions from the bridge start [m]; off the bridge a contact is on rigid ground.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_contacts,):
            raise ValueError(f"x must have shape ({self.n_contacts},), got {x.shape}")
        if not math.isfinite(x.sum()):  # one reduction in the common, all-finite case
            self._check_positions(x)
        self._x[:] = x
        on = np.flatnonzero((x >= 0.0) & (x <= self._length))
        u = x.take(on)
        u *= self._inv_le
        element = u.astype(np.intp)  # floor, as u >= 0
        np.minimum(element, self._n_elements_total - 1, out=element)  # x = length: last element
        u -= element
        self._place(on, element, u)

    def _place(self, on, element, xi):
        """Rows of the on-bridge contacts ``on`` in global element ``element`` at ``xi`` ∈ [0, 1].

        Only contacts on the bridge are kept, in :attr:`_placed` (a :class:`.solvers.Placement`).
        """
        k, n = on.size, self.n_per_span
        placed = self._placed
        placed.on = on
        placed.span = element // self.params.n_elements
        pw = self._pow[:k]
        pw[:, 0, 1] = xi
        np.multiply(xi, xi, out=pw[:, 0, 2])
        np.multiply(pw[:, 0, 2], xi, out=pw[:, 0, 3])
        # (k, 1, 3n) → (3, k, n): field-major, so the loads (3, n_contacts)[:, on] match the rows.
        local = np.matmul(pw, self._element_poly.take(element, axis=0)).reshape(k, 3, n)
        placed.local = local
        rows = np.zeros((3, k, self.n_spans, n))
        if k:
            rows[:, self._arange[:k], placed.span, :] = local.transpose(1, 0, 2)
        placed.rows = rows.reshape(3 * k, self.n_dof)

    def contact_motion(self) -> np.ndarray:
        """The deck motion handed to each wheelset, with the current state at the contacts set.

        Returns
        -------
        ndarray, shape (9, n_contacts)
            Rows ``y, roll, z, vy, vroll, vz, ay, aroll, az`` [m, rad, m, m/s, rad/s, m/s,
            m/s², rad/s², m/s²]; zero for contacts off the bridge.
        """
        out = np.zeros((3, 3, self.n_contacts))  # (q|q̇|q̈, y|roll|z, contact)
        placed = self._placed
        k = placed.on.size
        if k:
            out[:, :, placed.on] = np.matmul(self._state2, placed.rows.T).reshape(3, 3, k)
        return out.reshape(9, self.n_contacts)

    def step(self, Fy, Mx, Fz, m, J) -> None:
        """Advance ``t_n → t_{n+1}`` under the contact loads at the step end.

        Parameters
        ----------
        Fy : array_like, shape (n_contacts,)
            Lateral force of each wheelset on the rail, +y [N].
        Mx : array_like, shape (n_contacts,)
            Moment of each wheelset on the rail, +x [N·m].
        Fz : array_like, shape (n_contacts,)
            Wheel load, positive down [N].
        m : array_like, shape (n_contacts,)
            Mass riding on each contact [kg] (added to the mass matrix, Eq. 12a).
        J : array_like, shape (n_contacts,)
            Roll inertia riding on each contact [kg·m²].
        """
        load, weight = self._load, self._weight
        load[0] = Fy
        load[1] = Mx
        np.negative(Fz, out=load[2])
        weight[0] = m
        weight[1] = J
        weight[2] = m
        state = self._state2
        x_m, x_c = self._history @ state  # (a0 q + a2 q̇ + a3 q̈, a1 q + a4 q̇ + a5 q̈)
        placed = self._placed
        on, rows = placed.on, placed.rows
        w = weight.take(on, axis=1).reshape(-1)
        # Generalized load plus the contact-mass part of M' x_m (rows vanish off their span).
        g = rows @ x_m
        g *= w
        g += load.take(on, axis=1).reshape(-1)
        q_new = self.solver.solve(g @ rows, x_m, x_c, w, placed)
        work = self._work
        work[0] = q_new
        work[1:] = state
        np.dot(self._update_map, work, out=state)

    def monitors(self) -> np.ndarray:
        """Centroid motion at each span's mid-point.

        Returns
        -------
        ndarray, shape (n_spans, 5)
            Columns :data:`MONITOR_NAMES`: ``z`` [m], ``az`` [m/s²], ``y`` [m], ``ay`` [m/s²],
            ``roll`` [rad].
        """
        return (self._state2.reshape(-1) @ self._monitor_map).reshape(self.n_spans, 5)

    def reset(self) -> None:
        """Back to rest with every contact off the bridge."""
        self._state.fill(0.0)
        self._place(np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp), np.empty(0))
        self._x[:] = -np.inf

    # ------------------------------------------------------------------ state

    @property
    def contact_positions(self) -> np.ndarray:
        """Positions last given to :meth:`set_contacts` [m], shape (n_contacts,) (copy)."""
        return self._x.copy()

    def get_state(self) -> np.ndarray:
        """Copy of ``(q, q̇, q̈)``, shape (3, n_dof)."""
        return self._state.reshape(3, self.n_dof).copy()

    def set_state(self, state) -> None:
        """Restore ``(q, q̇, q̈)`` from :meth:`get_state` (contact positions are not part of it)."""
        state = np.asarray(state, dtype=float)
        if state.shape != (3, self.n_dof):
            raise ValueError(f"state must have shape (3, {self.n_dof}), got {state.shape}")
        self._state[...] = state.reshape(self._state.shape)
