"""Newmark stepping of one rail car under prescribed wheelset motion: :class:`VehicleModel`.

The stepping kernel of ``Vehicle.fmu`` (and of the vehicle in a monolithic solver's tests): the
free DOFs ``x`` (15) of the car body and bogies under the motion ``u_w`` (12) of its wheelsets,

    M ẍ + C_vv ẋ + K_vv x = −K_vw u_w − C_vw u̇_w                       (paper Eq. 2, 4)

with the matrices of :mod:`.matrices` (DOF order there) and :class:`fmus.newmark.Newmark`
(average acceleration), and what the wheelsets exert on the rail, ``F = F_s + diag(inertia_sign ·
inertia) ü_w`` (``docs/design.md``). The parameters are :mod:`.params`; the modes :mod:`.modes`.
"""

from __future__ import annotations

import logging

import numpy as np

from ..newmark import Newmark
from .matrices import N_FREE, N_WHEELSET, vehicle_matrices
from .params import VehicleParams

_log = logging.getLogger(__name__)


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
