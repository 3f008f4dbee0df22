"""Static loads between the nodes of a span, against closed forms and the known FE error.

A simply supported span of length ``L`` under a point load ``P`` at ``a`` (``b = L − a``),
Euler–Bernoulli (any strength-of-materials text, e.g. Roark's *Formulas for Stress and Strain*,
Table 8.1 case 1e):

- deflection under the load ``P a² b² / (3 EI L)``;
- deflection at mid-span, for ``a ≤ L/2``, ``P a (3L² − 4a²) / (48 EI)``.

A torque ``T`` at ``a`` on a bar with both ends held against twist (Saint-Venant) twists it by
``T a b / (GI_t L)`` under the load and ``T a / (2 GI_t)`` at mid-span (``a ≤ L/2``).

What the finite elements reproduce (the load enters through the same shape functions that
interpolate the motion, i.e. the contact rows the coupling uses, so it is the consistent load):

- cubic Hermite bending elements and linear torsion elements give **exact nodal values** for
  these loads (the exact solution between the nodes is a homogeneous solution, which the shape
  functions contain). Mid-span is a node (20 elements of 1.6 m): exact to round-off.
- Inside the loaded element the FE motion is the interpolation of exact nodal values, so it
  misses the element's own clamped–clamped response to the load: with ``α = ξ l_e`` and
  ``β = (1 − ξ) l_e`` the distances to the element's nodes, bending misses
  ``P α³ β³ / (3 EI l_e³)`` (clamped–clamped beam, deflection under a point load) and torsion
  misses ``T α β / (GI_t l_e)`` (bar held at both ends). The tests add these terms, so what
  remains is round-off; the size of each term is asserted, so the reader sees what a test
  against the bare closed form would have had to allow.
"""

import numpy as np
import pytest

from fmus.bridge.kernel import BridgeKernel, BridgeParams

P0 = BridgeParams()  # Table 1 of the paper, 20 elements per 32 m span
L = P0.span_length
LE = L / P0.n_elements  # 1.6 m

#: Off-node load positions [m]: local coordinates ξ = 0.25 in element 7 and 0.3125 in element 14
#: (both halves of the span, so the mid-span formula is used with a and with b = L − a).
POSITIONS = [10.0, 21.3]


@pytest.fixture(scope="module")
def full_fe():
    return BridgeKernel(BridgeParams(n_spans=1, n_modes=0), n_contacts=1)


def static(kernel, x, Fy=0.0, Mx=0.0, Fz=0.0):
    """``K q = R_yᵀ Fy + R_rollᵀ Mx − R_zᵀ Fz`` with the contact rows at ``x`` (the coupling's loads)."""
    _, _, K = kernel.matrices()
    r = kernel.contact_rows([x])
    q = np.linalg.solve(K, Fy * r.y[0] + Mx * r.roll[0] - Fz * r.z[0])
    return q, r


def local(x):
    """Distances ``(α, β)`` of ``x`` to the nodes of its element [m]."""
    xi = x / LE - np.floor(x / LE)
    assert 0.1 < xi < 0.9  # really between the nodes
    return xi * LE, (1 - xi) * LE


def bending_under_load(P, a, EI):
    """FE deflection under the load: exact minus the element's clamped–clamped part [m]."""
    alpha, beta = local(a)
    exact = P * a**2 * (L - a) ** 2 / (3 * EI * L)
    missed = P * alpha**3 * beta**3 / (3 * EI * LE**3)
    return exact, missed


def bending_midspan(P, a, EI):
    c = min(a, L - a)
    return P * c * (3 * L**2 - 4 * c**2) / (48 * EI)


def twist_under_load(T, a):
    """FE twist under the torque: exact minus the element's part held at both ends [rad]."""
    alpha, beta = local(a)
    exact = T * a * (L - a) / (P0.GI_t * L)
    missed = T * alpha * beta / (P0.GI_t * LE)
    return exact, missed


def twist_midspan(T, a):
    return T * min(a, L - a) / (2 * P0.GI_t)


@pytest.mark.parametrize("a", POSITIONS)
def test_vertical_point_load_between_nodes(full_fe, a):
    P = 1.0e5  # wheel load, positive down
    q, r = static(full_fe, a, Fz=P)
    mon = full_fe.monitor_rows()
    # mid-span is a node: exact
    assert mon.z[0] @ q == pytest.approx(-bending_midspan(P, a, P0.EI_y), rel=1e-9)
    # under the load, on the centroid: the interpolation of exact nodal values
    exact, missed = bending_under_load(P, a, P0.EI_y)
    assert 1e-6 < missed / exact < 1e-4  # what a bare closed-form check would have to allow
    centroid_z = r.z[0] @ q - P0.e * (r.roll[0] @ q)  # z_w = Z + e θ
    assert centroid_z == pytest.approx(-(exact - missed), rel=1e-9)
    # the eccentric load (lever e) twists the deck: T = −e P
    t_exact, t_missed = twist_under_load(-P0.e * P, a)
    assert 0.01 < t_missed / t_exact < 0.1  # linear twist elements miss several per cent here
    assert r.roll[0] @ q == pytest.approx(t_exact - t_missed, rel=1e-9)
    assert mon.roll[0] @ q == pytest.approx(twist_midspan(-P0.e * P, a), rel=1e-9)
    # and the wheelset sees Z + e θ at the rail
    assert r.z[0] @ q == pytest.approx(-(exact - missed) + P0.e * (t_exact - t_missed), rel=1e-9)


@pytest.mark.parametrize("a", POSITIONS)
def test_lateral_point_load_between_nodes(full_fe, a):
    P = 5.0e4  # lateral force on the rail, +y, at the wheelset centre h4 above the centroid
    q, r = static(full_fe, a, Fy=P)
    mon = full_fe.monitor_rows()
    assert mon.y[0] @ q == pytest.approx(bending_midspan(P, a, P0.EI_z), rel=1e-9)
    exact, missed = bending_under_load(P, a, P0.EI_z)
    assert 1e-6 < missed / exact < 1e-4
    theta = r.roll[0] @ q
    centroid_y = r.y[0] @ q + P0.h4 * theta  # y_w = Y − h4 θ
    assert centroid_y == pytest.approx(exact - missed, rel=1e-9)
    # the lever h4 twists the deck: T = −h4 P
    t_exact, t_missed = twist_under_load(-P0.h4 * P, a)
    assert theta == pytest.approx(t_exact - t_missed, rel=1e-9)
    assert mon.roll[0] @ q == pytest.approx(twist_midspan(-P0.h4 * P, a), rel=1e-9)
    assert r.y[0] @ q == pytest.approx(exact - missed - P0.h4 * (t_exact - t_missed), rel=1e-9)


@pytest.mark.parametrize("a", POSITIONS)
def test_torque_between_nodes(full_fe, a):
    T = 2.0e5  # moment of the wheelset on the rail about +x [N m]
    q, r = static(full_fe, a, Mx=T)
    t_exact, t_missed = twist_under_load(T, a)
    assert r.roll[0] @ q == pytest.approx(t_exact - t_missed, rel=1e-9)
    assert full_fe.monitor_rows().roll[0] @ q == pytest.approx(twist_midspan(T, a), rel=1e-9)
    # a pure torque about the centroid bends nothing; the wheelset sees only the lever arms
    assert abs(full_fe.monitor_rows().z[0] @ q) < 1e-15
    assert r.z[0] @ q == pytest.approx(P0.e * (t_exact - t_missed), rel=1e-9)
    assert r.y[0] @ q == pytest.approx(-P0.h4 * (t_exact - t_missed), rel=1e-9)


@pytest.mark.parametrize("n_modes", [0, 32])
@pytest.mark.parametrize("a", POSITIONS)
def test_stepping_path_holds_the_static_solution_between_nodes(a, n_modes):
    """The stepping path (``set_contacts``, ``step``, ``contact_motion``) at an off-node point.

    Started at the static solution of the load (from the contact rows checked above against the
    closed forms) at rest, a Newmark step under the same constant load stays there: the effective
    system's right-hand side is ``K q`` exactly, so the state may move only by round-off. A
    contact placed in the wrong element, or at the wrong local coordinate, loads other
    coordinates and moves it.
    """
    kernel = BridgeKernel(BridgeParams(n_spans=2, n_modes=n_modes), n_contacts=2, h=1e-3)
    x = np.array([a, L + a])  # one contact on each span
    Fy, Mx, Fz = np.array([3e4, -2e4]), np.array([1e5, 5e4]), np.array([1e5, 1.2e5])
    _, _, K = kernel.matrices()
    r = kernel.contact_rows(x)
    q_static = np.linalg.solve(K, Fy @ r.y + Mx @ r.roll - Fz @ r.z)
    state = np.zeros((3, kernel.n_dof))
    state[0] = q_static
    kernel.set_state(state)
    kernel.set_contacts(x)
    motion = kernel.contact_motion()
    np.testing.assert_allclose(motion[0:3], np.array([r.y @ q_static, r.roll @ q_static,
                                                      r.z @ q_static]), rtol=1e-12)
    kernel.step(Fy, Mx, Fz, np.zeros(2), np.zeros(2))
    after = kernel.get_state()
    scale = np.abs(q_static).max()
    assert np.abs(after[0] - q_static).max() < 1e-9 * scale
