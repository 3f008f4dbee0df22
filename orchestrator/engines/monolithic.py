"""The monolithic reference engine: Eq. (11) assembled from the kernels and integrated directly.

The co-simulation and this engine share every piece of physics (``fmus.vehicle.kernel``,
``fmus.bridge.kernel``, ``fmus.newmark``, the train layout, the wheel–rail interface); they differ
only in how the vehicle–bridge coupling is solved. Here it is solved exactly, every step.

Equations at the step end ``t_{n+1}`` (signs of ``docs/design.md``). Per car ``i``, free DOFs
``x_i`` (15), wheelset motion ``u_w = R_i q + r`` (``R_i``: the bridge's contact rows of its four
wheelsets, 12 × n_b; ``r``: the irregularity at the contacts)::

    M_v ẍ_i + C_v ẋ_i + K_v x_i + K_vw R_i q + C_vw R_i q̇ = −K_vw r − C_vw v r'

and the bridge, carrying the wheelset masses ``W = diag(m_w, J_w, m_w)`` (Eq. 12a)::

    (M_b + Σ R_iᵀ W R_i) q̈ + C_b q̇ + K_b q = Σ R_iᵀ (σ F_s,i − W v² r'')

with ``F_s = f_static + K_fv x + C_fv ẋ + K_fw u_w + C_fw u̇_w`` (the vehicle's wheel loads without
the wheelset inertia) and ``σ = (+1, +1, −1)`` per wheelset (``Fz`` is positive down, ``z`` up).
The matrices change with the contact positions but not with the sample, so one step serves a
whole batch of irregularity samples (the batch is the last axis of every state array).

Newmark average acceleration turns each step into ``S(t_{n+1}) [x; q] = rhs``. The vehicle block of
``S`` is constant and block diagonal, so it is eliminated once (Schur complement)::

    (K̂_b + Σ R_iᵀ G_i R_i) q = rhs_b − Σ R_iᵀ E_i rhs_v,i,    x_i = A_i⁻¹ (rhs_v,i − B_i R_i q)

with per-car constants ``A_i = K_v + a0 M_v + a1 C_v``, ``B_i = K_vw + a1 C_vw``,
``E_i = −σ (K_fv + a1 C_fv) A_i⁻¹`` and ``G_i = a0 W − σ (K_fw + a1 C_fw) − E_i B_i``: a step costs
one dense solve of the bridge's size.

Under ``[contact] convective = true`` (rigid contact) the wheelset's rates are the total
derivatives along the moving contact, ``u̇_w = R q̇ + v R' q + v r'`` and
``ü_w = R q̈ + 2v R' q̇ + v² R'' q + v² r''`` (``R' = ∂R/∂x``): the car sees ``−C_vw v R' q``
more, the deck ``Rᵀ W (2v R' q̇ + v² R'' q)`` and ``−Rᵀ σ C_fw v R' q`` more, all linear in
``q`` with sample-independent matrices.

Under ``[contact] model = "hertz"`` the car's matrices are those of
:func:`fmus.vehicle.hertz.hertz_car_matrices` (23 free DOFs: the wheelsets' roll and vertical
motion join the car, linear springs ``k_H`` stand for the contacts, and ``W`` keeps only the
lateral ``m_w`` that follows the rail), and each step adds the Hertz remainder ``N(δ)`` of the
eight wheels of every car to both sides: ``L N`` on the car, ``U N`` on the rail. The step
matrix does not depend on ``N``, so it is factorised once and ``N`` found by a fixed-point
(chord) iteration over the whole batch, each iteration one solve with the factors, until no wheel
force moves by more than ``CHORD_TOLERANCE · P₀`` (the iteration counts are in
:attr:`MonolithicEngine.chord_iterations`).
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from fmus.bridge.kernel import BridgeKernel, BridgeParams
from fmus.newmark import NewmarkCoefficients
from fmus.vehicle.hertz import CHORD_MAX_ITERATIONS, CHORD_TOLERANCE, hertz_car_matrices, \
    hertz_force
from fmus.vehicle.matrices import DOF_NAMES, vehicle_matrices
from fmus.vehicle.params import VehicleParams

from ..coupling.layout import time_grid, train_layout
from ..coupling.observers import channel_catalogue
from ..coupling.variables import MONITOR_NAMES, WHEEL_FORCES
from .base import Engine
from .result import RunResult

if TYPE_CHECKING:
    from ..config.study import Study

logger = logging.getLogger(__name__)

__all__ = ["MonolithicEngine"]

#: σ per wheelset component (y, roll, z): the load a wheelset puts on the deck along its DOF is σ·F.
_SIGMA = np.tile([1.0, 1.0, -1.0], 4)


class _Recording:
    """Where each selected channel comes from, and the arrays it is written into."""

    def __init__(self, channels, catalogue, n_instants, n_batch):
        self.names = list(channels)
        self.data = np.zeros((len(self.names), n_instants, n_batch))
        self.bridge, self.vehicle, self.forces = [], [], []
        dof = {name: j for j, name in enumerate(DOF_NAMES)}
        for row, name in enumerate(self.names):
            a = catalogue[name].address
            if a.subsystem == "bridge":
                self.bridge.append((row, a.index - 1, MONITOR_NAMES.index(a.suffix)))
            elif a.subsystem == "wheelset":
                self.forces.append((row, a.car - 1,
                                    len(WHEEL_FORCES) * (a.index - 1) + WHEEL_FORCES.index(a.quantity)))
            else:
                self.vehicle.append((row, a.car - 1, dof[a.dof], a.derivative == 2))
        self.need_forces = bool(self.forces)


class MonolithicEngine(Engine):
    """The ``"monolithic"`` engine: the coupled train–bridge equations solved as one system.

    Parameters
    ----------
    study : Study
    batch_size : int
        Largest number of samples integrated together by :meth:`run_batch` (memory bound:
        about ``8 · n_channels · n_instants · batch_size`` bytes of recordings).
    chunk_steps : int
        Time steps of irregularity precomputed at once per sample.
    linearised_contact : bool
        Under Hertz contact, drop the remainder ``N(δ)``: the wheels stand on the linear
        springs ``k_H`` of the static equilibrium and never lift, and the model is linear in the
        irregularity with the Hertz model's matrices and step (the linear companion of a
        Hertz study, :mod:`orchestrator.analysis.companion`). Refused without Hertz contact.
    """

    name = "monolithic"
    #: One integration serves a whole batch of samples (the matrices do not depend on them).
    supports_batch = True
    #: Wall time of one sample-step in a batch on one core [s] (``benchmarks/bench.py``, idle
    #: 2-core machine).
    STEP_S = 20e-6
    #: Every term of the equations above is linear in ``(r, v r', v² r'')`` with matrices that do
    #: not depend on the sample (wheels never leave the rail, linear suspensions and contact):
    #: what ``trainbridge pem`` relies on, and checks by superposition on every run.
    linear_in_irregularity = True

    @classmethod
    def linear_for(cls, study: Study) -> bool:
        """Linear unless the wheels stand on Hertz springs (nonlinear, and a wheel may lift)."""
        return cls.linear_in_irregularity and not study.contact.hertz

    def __init__(self, study: Study, batch_size: int = 100, chunk_steps: int = 1024,
                 linearised_contact: bool = False):
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size}")
        if linearised_contact and not study.contact.hertz:
            raise ValueError("linearised_contact needs [contact] model = 'hertz'")
        self.linearised_contact = bool(linearised_contact)
        self.study = study
        self.batch_size = int(batch_size)
        self.chunk_steps = int(chunk_steps)
        self.layout = train_layout(study.train.cars)
        self.grid = time_grid(study, self.layout)
        self.n_cars = study.train.n_cars
        self.catalogue = channel_catalogue(self.n_cars, study.bridge.n_spans)
        self.channels = study.output.select(list(self.catalogue))
        self.coefficients = NewmarkCoefficients(self.grid.h)
        self._assemble()

    def set_parameters(self, study: Study) -> None:
        """Reassemble the matrices with the parameter values of ``study`` (same layout, grid
        and channels, :meth:`Engine.set_parameters`)."""
        self.study = study
        self._assemble()

    # ------------------------------------------------------------------ matrices

    def _assemble(self):
        c = self.coefficients
        cars = [VehicleParams(**dict(car)) for car in self.study.train.cars]
        self.hertz = self.study.contact.hertz
        self.convective = self.study.contact.rigid_convective
        if self.hertz:
            G = self.study.contact.hertz_constant
            mats = [hertz_car_matrices(p, G) for p in cars]
        else:
            mats = [vehicle_matrices(p) for p in cars]
        self.vehicle = mats
        self.n_free = mats[0].M.shape[0]
        self.chord_iterations = np.zeros(0, dtype=int)
        stack = lambda name: np.stack([getattr(m, name) for m in mats])  # noqa: E731
        self.M_v, self.C_v, self.K_v = stack("M"), stack("C"), stack("K")
        self.K_vw, self.C_vw = stack("K_vw"), stack("C_vw")
        self.K_fv, self.C_fv = stack("K_fv"), stack("C_fv")
        self.K_fw, self.C_fw = stack("K_fw"), stack("C_fw")
        self.f_static = stack("f_static")  # (n_cars, 12)
        self.inertia = stack("inertia")  # (n_cars, 12): m_w, J_w, m_w per wheelset
        self.inertia_sign = stack("inertia_sign")
        sig = _SIGMA[None, :, None]

        A = self.K_v + c.a0 * self.M_v + c.a1 * self.C_v
        self.A_inv = np.linalg.inv(A)
        self.B = self.K_vw + c.a1 * self.C_vw  # (n_cars, 15, 12)
        B_bv = -sig * (self.K_fv + c.a1 * self.C_fv)  # (n_cars, 12, 15)
        self.E = B_bv @ self.A_inv
        W = np.einsum("ij,jk->ijk", self.inertia, np.eye(12))
        self.W_diag = self.inertia
        self.G = c.a0 * W - sig * (self.K_fw + c.a1 * self.C_fw) - self.E @ self.B
        self.sigma_Kfw = sig * self.K_fw
        self.sigma_Cfw = sig * self.C_fw
        self.sigma_Cfv = sig * self.C_fv
        self.sigma_fst = _SIGMA[None, :] * self.f_static
        self.sigma_Cfw_E_Cvw = self.sigma_Cfw + self.E @ self.C_vw  # convective: (n_cars, 12, 12)
        if self.hertz:
            self.e_x, self.e_u = stack("e_x"), stack("e_u")  # (n_cars, 8, 23), (n_cars, 8, 12)
            self.L_N, self.U_N, self.F_N = stack("L"), stack("U"), stack("F_N")
            self.G_h = np.array([m.G for m in mats])[:, None, None]
            self.P0 = np.array([m.P0 for m in mats])[:, None, None]
            self.delta0 = np.array([m.delta0 for m in mats])[:, None, None]
            self.k_H = np.array([m.k_H for m in mats])[:, None, None]
            self.J_N = self.U_N - self.E @ self.L_N  # (n_cars, 12, 8): bridge load per unit N
            self.AL = self.A_inv @ self.L_N  # (n_cars, 23, 8)

        params = BridgeParams(**self.study.bridge.fmu_parameters())
        self.bridge = BridgeKernel(params, n_contacts=self.layout.n_contacts, h=self.grid.h)
        self.M_b, self.C_b, self.K_b = self.bridge.matrices()
        self.K_hat_b = c.effective_matrix(self.M_b, self.C_b, self.K_b)
        self.n_b = self.M_b.shape[0]
        mon = self.bridge.monitor_rows()
        self.monitor_rows = np.stack([mon.z, mon.y, mon.roll])  # (3, n_spans, n_b)

    def _rows(self, x, derivative=0):
        """Contact rows at positions ``x`` (n_contacts,) as (n_cars, 12, n_b); None if all off.

        ``derivative`` 1 or 2: the rows of ``∂/∂x``, ``∂²/∂x²`` (the convective terms)."""
        if np.all((x < 0.0) | (x > self.study.bridge.length)):
            return None
        rows = self.bridge.contact_rows(x, derivative)
        R = np.stack([rows.y, rows.roll, rows.z], axis=1)  # (n_contacts, 3, n_b)
        return R.reshape(self.n_cars, 12, self.n_b)

    # ------------------------------------------------------------------ running

    @classmethod
    def coupling_label(cls, study: Study) -> str:
        """``"monolithic"``: the coupling is solved exactly, there is no algorithm to name."""
        return "monolithic"

    @classmethod
    def step_seconds(cls, study: Study) -> float:
        """:data:`STEP_S`."""
        return cls.STEP_S

    def run(self, irregularity=None, progress=None):
        """One run (``irregularity=None``: smooth rail); returns a ``RunResult``.

        ``progress(n_steps_done)`` every 100 steps and at the end
        (:data:`orchestrator.engines.base.Progress`)."""
        wall0 = time.perf_counter()
        histories = self.run_batch([irregularity], progress=progress)
        wall = time.perf_counter() - wall0
        return RunResult(
            time=self.grid.times, front_position=self.grid.front_positions,
            channels={name: histories[name][0] for name in self.channels},
            units={name: self.catalogue[name].unit for name in self.channels},
            descriptions={name: self.catalogue[name].description for name in self.channels},
            wall_time=wall,
            meta={"engine": self.name, "coupling": self.coupling_label(self.study),
                  "h": self.grid.h,
                  "n_steps": self.grid.n_steps})

    def run_batch(self, irregularities, progress=None, channels=None):
        """Many samples at once.

        Parameters
        ----------
        irregularities : sequence of TrackIrregularity or None
            One per sample (``None``: smooth rail).
        progress : callable, optional
            ``progress(n_sample_steps_done)`` over the whole call, every 100 steps of each batch
            and at its end (:data:`orchestrator.engines.base.Progress`).
        channels : sequence of str, optional
            Channels to record (default: the study's output selection).

        Returns
        -------
        dict of str to ndarray, each shape (n_samples, n_instants)
        """
        channels = list(self.channels if channels is None else channels)
        unknown = [c for c in channels if c not in self.catalogue]
        if unknown:
            raise ValueError(f"unknown channel {unknown[0]!r}")
        irregularities = list(irregularities)
        out = {name: np.empty((len(irregularities), self.grid.n_instants)) for name in channels}
        for start in range(0, len(irregularities), self.batch_size):
            part = irregularities[start:start + self.batch_size]
            offset = start * self.grid.n_steps

            def batch_progress(done: int, offset: int = offset) -> None:
                progress(offset + done)

            rec = self._integrate(part, channels, None if progress is None else batch_progress)
            for j, name in enumerate(channels):
                out[name][start:start + len(part)] = rec.data[j].T
        return out

    def _irregularity_block(self, irregularities, n0, n1):
        """``(r, v r', v² r'')`` at steps ``n0..n1-1``, sample-major.

        Returns
        -------
        ndarray, shape (n_batch, n1-n0, 3, n_contacts, 3)
            Sample, step, (r, v r', v² r''), contact, field (y, θ, z). Sample-major so that each
            sample is written contiguously; :meth:`_integrate` takes one step's slice and puts the
            batch last.
        """
        grid = self.grid
        x0 = grid.x_start + grid.speed * grid.h * n0 - self.layout.contact_offsets
        v = grid.speed
        block = np.zeros((len(irregularities), n1 - n0, 3, self.layout.n_contacts, 3))
        for b, irr in enumerate(irregularities):
            if irr is None:
                continue
            # each (3 fields, n_steps, n_contacts): the wheelsets move uniformly, x = x0 + n v h
            r, r1, r2 = irr.evaluate_moving(x0, v * grid.h, n1 - n0)
            for k, (arr, scale) in enumerate(((r, 1.0), (r1, v), (r2, v * v))):
                np.multiply(np.moveaxis(arr, 0, -1), scale, out=block[b, :, k])
        if not np.all(np.isfinite(block)):
            raise ValueError("the irregularity evaluated to non-finite values")
        return block

    def _block_steps(self, n_batch):
        """Steps per irregularity block: about 32 MB of block whatever the batch size."""
        per_step = 3 * self.layout.n_contacts * 3 * 8 * n_batch
        return int(max(16, min(self.chunk_steps, (32 << 20) // per_step)))

    def _integrate(self, irregularities, channels, progress=None):
        c = self.coefficients
        grid = self.grid
        n_batch = len(irregularities)
        nc, nb = self.n_cars, self.n_b
        rec = _Recording(channels, self.catalogue, grid.n_instants, n_batch)
        x = np.zeros((nc, self.n_free, n_batch))
        hertz = self.hertz
        N = np.zeros((nc, 8, n_batch)) if hertz else None
        iterations = np.zeros(grid.n_steps, dtype=int)
        conv, v = self.convective, grid.speed
        conv_rows = None
        xd = np.zeros_like(x)
        xa = np.zeros_like(x)
        q = np.zeros((nb, n_batch))
        qd = np.zeros_like(q)
        qa = np.zeros_like(q)
        positions = self.layout.contact_positions(grid.front_positions)

        chunk = self._block_steps(n_batch)
        block = self._irregularity_block(irregularities, 0, min(chunk, grid.n_instants))
        block_start = 0

        def at(k):
            """(3, n_cars, 12, n_batch): r, v r', v² r'' at step k (batch last, contiguous)."""
            part = block[:, k - block_start].reshape(n_batch, 3, nc, 12)
            return np.ascontiguousarray(np.moveaxis(part, 0, -1))

        # Initial state: vehicles at rest in static equilibrium on a smooth rigid track, the
        # bridge at rest; the acceleration satisfies the equations at t_0 (the train starts off
        # the bridge, so the bridge is unloaded).
        R0 = self._rows(positions[0])
        if R0 is not None:
            raise ValueError("the train must start off the bridge (run_in and transition_length)")
        irr = at(0)
        r, vr1 = irr[0], irr[1]
        f0 = -(self.K_vw @ r) - (self.C_vw @ vr1)
        if hertz:  # the wheelsets start on the rail (θ_k, z_k the rail's), as the kernel's reset
            x[:, 15:] = r.reshape(nc, 4, 3, n_batch)[:, :, 1:].reshape(nc, 8, n_batch)
            xd[:, 15:] = vr1.reshape(nc, 4, 3, n_batch)[:, :, 1:].reshape(nc, 8, n_batch)
            N[:] = self._remainder(self.delta0 - self.e_x @ x - self.e_u @ r)
            f0 = f0 + self.L_N @ N - self.C_v @ xd - self.K_v @ x
        xa[:] = np.linalg.solve(self.M_v, f0)
        self._record(rec, 0, x, xa, q, qa, None, irr, xd, qd, N)

        for n in range(grid.n_steps):
            k = n + 1
            if k - block_start >= block.shape[1]:
                block_start = k
                block = self._irregularity_block(
                    irregularities, k, min(k + chunk, grid.n_instants))
            irr = at(k)
            r, vr1, v2r2 = irr[0], irr[1], irr[2]
            R = self._rows(positions[k])
            if R is None:
                rhs_v = (c.history_load(self.M_v, self.C_v, x, xd, xa) - self.K_vw @ r
                         - self.C_vw @ vr1)
                q_new = np.linalg.solve(self.K_hat_b,
                                        c.history_load(self.M_b, self.C_b, q, qd, qa))
                if hertz:
                    rhs_v += self.L_N @ N
                x_new = self.A_inv @ rhs_v
                if hertz:
                    iterations[n] = self._chord_off_bridge(x_new, N, r)
            else:
                # the history vectors are needed apart here (the contact rows act on each, and
                # the wheel loads on the vehicle's), so they are summed here, once, in the
                # order history_load sums them
                hc_v = c.a1 * x + c.a4 * xd + c.a5 * xa
                rhs_v = (self.M_v @ (c.a0 * x + c.a2 * xd + c.a3 * xa) + self.C_v @ hc_v
                         - self.K_vw @ r - self.C_vw @ vr1)
                hm_b = c.a0 * q + c.a2 * qd + c.a3 * qa
                hc_b = c.a1 * q + c.a4 * qd + c.a5 * qa
                R2 = R.reshape(-1, nb)
                R_hc = (R2 @ hc_b).reshape(nc, 12, n_batch)
                R_hm = (R2 @ hm_b).reshape(nc, 12, n_batch)
                rhs_v += self.C_vw @ R_hc
                if hertz:
                    rhs_v += self.L_N @ N
                w = (self.sigma_fst[:, :, None] + self.sigma_Kfw @ r + self.sigma_Cfw @ vr1
                     - self.W_diag[:, :, None] * (v2r2 - R_hm)
                     - self.sigma_Cfv @ hc_v - self.sigma_Cfw @ R_hc
                     - self.E @ rhs_v)
                if hertz:
                    w += self.U_N @ N
                rhs_q = R2.T @ w.reshape(-1, n_batch) + self.M_b @ hm_b + self.C_b @ hc_b
                S = self.K_hat_b + R2.T @ (self.G @ R).reshape(-1, nb)
                if conv:  # the convective terms of the moving contact (rigid contact)
                    D1, D2 = self._rows(positions[k], 1), self._rows(positions[k], 2)
                    H = (self.W_diag[:, :, None] * (2.0 * v * c.a1 * D1 + v * v * D2)
                         - v * (self.sigma_Cfw_E_Cvw @ D1))
                    S += R2.T @ H.reshape(-1, nb)
                    D1_hc = (D1.reshape(-1, nb) @ hc_b).reshape(nc, 12, n_batch)
                    rhs_q += R2.T @ (2.0 * v * self.W_diag[:, :, None] * D1_hc).reshape(-1, n_batch)
                    conv_rows = (D1, D2)
                else:
                    conv_rows = None
                if hertz:
                    lu = scipy.linalg.lu_factor(S, check_finite=False)
                    q_new = scipy.linalg.lu_solve(lu, rhs_q, check_finite=False)
                else:
                    q_new = np.linalg.solve(S, rhs_q)
                x_new = self.A_inv @ (rhs_v - self.B @ (R2 @ q_new).reshape(nc, 12, n_batch))
                if conv:
                    x_new -= self.A_inv @ (v * (self.C_vw @ (D1.reshape(-1, nb) @ q_new)
                                                .reshape(nc, 12, n_batch)))
                if hertz:
                    iterations[n] = self._chord_on_bridge(x_new, q_new, N, r, R, R2, lu)
            c.update(x_new, x, xd, xa)
            c.update(q_new, q, qd, qa)
            self._record(rec, k, x, xa, q, qa, R, irr, xd, qd, N,
                         conv_rows if R is not None else None)
            if progress is not None and (k % 100 == 0 or k == grid.n_steps):
                progress(k * n_batch)
        self.chord_iterations = iterations
        return rec

    # ------------------------------------------------------------------ Hertz contact

    def _remainder(self, delta):
        """``N = P(δ) − P₀ − k_H (δ − δ0)`` per wheel, shape (n_cars, 8, n_batch); zero under
        ``linearised_contact``."""
        if self.linearised_contact:
            return np.zeros_like(delta)
        return hertz_force(delta, self.G_h) - self.P0 - self.k_H * (delta - self.delta0)

    def _chord_off_bridge(self, x_new, N, r):
        """Fixed-point iteration of ``N`` with the rail on rigid ground (``u = r``); in place."""
        tol = CHORD_TOLERANCE * self.P0.min()
        for it in range(1, CHORD_MAX_ITERATIONS + 1):
            dN = self._remainder(self.delta0 - self.e_x @ x_new - self.e_u @ r) - N
            N += dN
            x_new += self.AL @ dN
            if np.max(np.abs(dN)) <= tol:
                return it
        raise RuntimeError(f"the Hertz contact iteration did not converge in "
                           f"{CHORD_MAX_ITERATIONS} iterations")

    def _chord_on_bridge(self, x_new, q_new, N, r, R, R2, lu):
        """Fixed-point iteration of ``N`` coupled through the deck; ``x_new, q_new, N`` in place.

        A change ``ΔN`` of the remainder moves the deck by ``S⁻¹ Rᵀ J_N ΔN`` and the car by
        ``A⁻¹ (L ΔN − B R Δq)`` (the step is linear in ``N`` with the factorised matrix ``S``).
        """
        nc, nb = self.n_cars, self.n_b
        n_batch = x_new.shape[-1]
        tol = CHORD_TOLERANCE * self.P0.min()
        for it in range(1, CHORD_MAX_ITERATIONS + 1):
            u = (R2 @ q_new).reshape(nc, 12, n_batch) + r
            dN = self._remainder(self.delta0 - self.e_x @ x_new - self.e_u @ u) - N
            N += dN
            if np.max(np.abs(dN)) <= tol:
                return it
            dq = scipy.linalg.lu_solve(lu, R2.T @ (self.J_N @ dN).reshape(-1, n_batch),
                                       check_finite=False)
            q_new += dq
            x_new += self.AL @ dN - self.A_inv @ (self.B @ (R2 @ dq).reshape(nc, 12, n_batch))
        raise RuntimeError(f"the Hertz contact iteration did not converge in "
                           f"{CHORD_MAX_ITERATIONS} iterations")

    def _record(self, rec, k, x, xa, q, qa, R, irr, xd, qd, N=None, conv_rows=None):
        data = rec.data
        if rec.bridge:
            mon_q = self.monitor_rows @ q  # (3, n_spans, n_batch): z, y, roll
            mon_a = self.monitor_rows @ qa
            by_kind = {0: mon_q[0], 1: mon_a[0], 2: mon_q[1], 3: mon_a[1], 4: mon_q[2]}
            for row, span, kind in rec.bridge:
                data[row, k] = by_kind[kind][span]
        for row, car, j, accel in rec.vehicle:
            data[row, k] = (xa if accel else x)[car, j]
        if rec.need_forces:
            r, vr1, v2r2 = irr[0], irr[1], irr[2]
            if R is None:
                u, ud, ua = r, vr1, v2r2
            else:
                R2 = R.reshape(-1, self.n_b)
                shape = r.shape
                u = (R2 @ q).reshape(shape) + r
                ud = (R2 @ qd).reshape(shape) + vr1
                ua = (R2 @ qa).reshape(shape) + v2r2
                if conv_rows is not None:  # the wheelset's total rates along the moving contact
                    v = self.grid.speed
                    D1, D2 = (d.reshape(-1, self.n_b) for d in conv_rows)
                    ud = ud + v * (D1 @ q).reshape(shape)
                    ua = ua + (2.0 * v * (D1 @ qd) + v * v * (D2 @ q)).reshape(shape)
            F = (self.f_static[:, :, None] + self.K_fv @ x + self.C_fv @ xd + self.K_fw @ u
                 + self.C_fw @ ud + (self.inertia_sign * self.inertia)[:, :, None] * ua)
            if N is not None:
                F += self.F_N @ N
            for row, car, j in rec.forces:
                data[row, k] = F[car, j]
