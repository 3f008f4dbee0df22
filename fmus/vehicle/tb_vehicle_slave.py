"""pythonfmu adapter of the 15-DOF car: ``Vehicle.fmu`` (FMI 2.0 Co-Simulation).

A thin layer over :mod:`fmus.vehicle.kernel` (parameters in :mod:`~fmus.vehicle.params`,
matrices in :mod:`~fmus.vehicle.matrices`): every Real variable lives in one
:class:`RealTable`; ``do_step`` copies the 36 wheelset inputs in with one fancy index, steps the
kernel, and copies the 58 time-varying outputs out with one fancy index. The variable names are the
public contract of ``docs/interfaces.md``; ``fmus/vehicle/README.md`` lists them all.

Behaviour at the FMI boundary:

- Parameters (``fixed``) are read at ``fmi2ExitInitializationMode``, validated, and the kernel is
  built; an invalid value raises :class:`FmiInputError` naming the parameter (``fmi2Error`` through
  the FMU's binary guard, with the message logged). Setting a parameter after initialization, a
  non-finite input, a step size that is not positive and finite, a communication point that is not
  the FMU's time and a call in the wrong state are refused the same way.
- Every output is ``initial="calculated"``: its value at t = 0 depends on the parameters (and on
  the inputs set in initialization mode). No output depends directly on an input (the inputs act
  through the next step).
- Outputs are valid during initialization: the wheelset positions at ``t = 0`` and the wheel loads
  of the car at rest under the current inputs.
- A change of the communication step size rebuilds the Newmark constants (the state is kept), so
  the FMU can handle variable communication step sizes; sizes equal within a relative 1e-9 count as
  unchanged.
- ``_get_fmu_state``/``_set_fmu_state`` copy the whole NumPy state (variable table and kernel
  state), so a master with rollback (``--handle-state``) can iterate a step.
- The parameter ``delta0`` [m], each wheel's static compression, chooses the contact: 0 (the
  default) keeps every wheelset on the rail (rigid contact, the paper's); ``delta0 > 0`` stands
  each wheel on a Hertz spring ``P = (δ/G)^{3/2}`` with ``G = delta0 / P₀^{2/3}``
  (:mod:`fmus.vehicle.hertz`; ``G`` itself has the unit m/N^(2/3), which FMI's integer unit
  exponents cannot state): the wheelsets' roll and vertical motion
  become the car's own DOFs, the wheel forces out are the Hertz forces, and ``wheelset[k].m``
  and ``.J`` (the mass a carrier holds at the contact) are 0. Under Hertz contact a
  communication step longer than a twentieth of the period of the wheelset's contact mode, ``√(2 k_H / m_w) / 2π``, 162 Hz with the default data) is split
  into equal sub-steps, the rail motion interpolated linearly between the step's start and end.
- ``wheelset[k].Fz_left`` and ``.Fz_right`` are the wheel loads at ``y = ±b`` (under rigid
  contact ``Fz/2 ∓ Mx/(2b)``, which may be negative), ``wheelset[k].contact`` 1 while both
  wheels carry load and 0 once one has none.
"""

from __future__ import annotations

try:
    import numpy as np
except ModuleNotFoundError as exc:  # a host whose Python lacks NumPy: say what is missing
    raise ModuleNotFoundError(
        "Vehicle.fmu needs NumPy in the Python interpreter that hosts it (pip install numpy, or put "
        "a site-packages directory with NumPy on PYTHONPATH)", name="numpy") from exc
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment

try:  # inside the FMU: the bundled private copy (a name no other FMU or host uses)
    from tb_vehicle_lib.vehicle.kernel import VehicleModel
    from tb_vehicle_lib.vehicle.hertz import (HertzVehicleModel, hertz_wheelset_frequency,
                                              static_wheel_load)
    from tb_vehicle_lib.vehicle.matrices import (BODY_DOF_NAMES, BODY_NAMES, N_WHEELSET,
                                                 WHEEL_CONTACT_NAMES, WHEEL_FORCE_NAMES,
                                                 WHEELSET_MOTION_NAMES, vehicle_matrices)
    from tb_vehicle_lib.vehicle.params import TRAILER, VehicleParams
    from tb_vehicle_lib.slave_support import (FmiInputError, Lifecycle, RealTable, TableAccess,
                                              Variable, guard_entries)
except ModuleNotFoundError as exc:  # in-process, from the source tree
    if not (exc.name or "").startswith("tb_vehicle_lib"):
        raise
    from fmus.vehicle.kernel import VehicleModel
    from fmus.vehicle.hertz import (HertzVehicleModel, hertz_wheelset_frequency,
                                    static_wheel_load)
    from fmus.vehicle.matrices import (BODY_DOF_NAMES, BODY_NAMES, N_WHEELSET,
                                       WHEEL_CONTACT_NAMES, WHEEL_FORCE_NAMES,
                                       WHEELSET_MOTION_NAMES, vehicle_matrices)
    from fmus.vehicle.params import TRAILER, VehicleParams
    from fmus.slave_support import (FmiInputError, Lifecycle, RealTable, TableAccess, Variable,
                                    guard_entries)

_PARAMETER_DESCRIPTIONS = {
    "m_c": "mass of the car body [kg]",
    "J_cx": "roll mass moment of the car body [kg m2]",
    "J_cy": "pitch mass moment of the car body [kg m2]",
    "J_cz": "yaw mass moment of the car body [kg m2]",
    "m_t": "mass of one bogie [kg]",
    "J_tx": "roll mass moment of one bogie [kg m2]",
    "J_ty": "pitch mass moment of one bogie [kg m2]",
    "J_tz": "yaw mass moment of one bogie [kg m2]",
    "m_w": "mass of one wheelset [kg]",
    "J_wx": "roll mass moment of one wheelset [kg m2]",
    "k1z": "primary vertical stiffness, per side [N/m]",
    "k1y": "primary lateral stiffness, per side [N/m]",
    "c1z": "primary vertical damping, per side [N s/m]",
    "c1y": "primary lateral damping, per side [N s/m]",
    "k2z": "secondary vertical stiffness, per side [N/m]",
    "k2y": "secondary lateral stiffness, per side [N/m]",
    "c2z": "secondary vertical damping, per side [N s/m]",
    "c2y": "secondary lateral damping, per side [N s/m]",
    "s": "half-distance of the bogie pivots [m]",
    "d": "half wheelbase of a bogie [m]",
    "d1": "lateral half-span of the primary suspension [m]",
    "d2": "lateral half-span of the secondary suspension [m]",
    "b": "half-span of the wheel-rail contact points [m]",
    "h1": "height of the body's centre of gravity above the secondary suspension [m]",
    "h2": "height of the secondary suspension above the bogie centre [m]",
    "h3": "height of the bogie centre above the wheelset centre [m]",
    "L_c": "length of the car [m]",
    "g": "gravitational acceleration [m/s2]",
}

# The descriptions of the variables, keyed by the kernel's names (fmus.vehicle.matrices), whose
# order they take: a name the kernel renames fails here, not in a host.
_INPUT_TEXT = {
    "y": "lateral displacement imposed by the rail [m]",
    "roll": "roll angle imposed by the rail [rad]",
    "z": "vertical displacement imposed by the rail, positive up [m]",
    "vy": "lateral velocity imposed by the rail [m/s]",
    "vroll": "roll rate imposed by the rail [rad/s]",
    "vz": "vertical velocity imposed by the rail [m/s]",
    "ay": "lateral acceleration imposed by the rail [m/s2]",
    "aroll": "roll acceleration imposed by the rail [rad/s2]",
    "az": "vertical acceleration imposed by the rail [m/s2]",
}
#: (suffix, meaning) in the order displacement, velocity, acceleration × (y, θ, z)
_INPUTS = tuple((name, _INPUT_TEXT[name]) for name in WHEELSET_MOTION_NAMES)

_FORCE_TEXT = {  # (meaning, unit)
    "Fy": ("lateral force on the rail, along +y", "N"),
    "Mx": ("moment on the rail about +x", "N m"),
    "Fz": ("wheel load on the rail, positive down", "N"),
}
_FORCES = tuple((f, f"{_FORCE_TEXT[f][0]}, including the wheelset's inertia [{_FORCE_TEXT[f][1]}]")
                for f in WHEEL_FORCE_NAMES)
_FORCES_S = tuple((f"{f}_s", f"{_FORCE_TEXT[f][0]}, without the wheelset's inertia "
                   f"[{_FORCE_TEXT[f][1]}]") for f in WHEEL_FORCE_NAMES)

_BODY_MOTION_TEXT = {  # (displacement meaning, acceleration meaning) by DOF
    "y": ("lateral displacement [m]", "lateral acceleration [m/s2]"),
    "roll": ("roll angle [rad]", "roll acceleration [rad/s2]"),
    "yaw": ("yaw angle [rad]", "yaw acceleration [rad/s2]"),
    "z": ("vertical displacement, positive up [m]", "vertical acceleration [m/s2]"),
    "pitch": ("pitch angle (right-hand about +y) [rad]", "pitch acceleration [rad/s2]"),
}
#: (displacement, acceleration, their meanings) per body DOF, in kernel order (y, θ, ψ, z, φ)
_BODY_MOTIONS = tuple((dof, f"a{dof}", *_BODY_MOTION_TEXT[dof]) for dof in BODY_DOF_NAMES)
_BODY_LABELS = {"body": "car body", "bogie[1]": "front bogie", "bogie[2]": "rear bogie"}
_BODIES = tuple((body, _BODY_LABELS[body]) for body in BODY_NAMES)

_H_REL_TOL = 1e-9
#: Under Hertz contact, at least this many (sub-)steps per period of the wheelset's contact mode.
_HERTZ_STEPS_PER_PERIOD = 20
#: Per-wheelset contact outputs after the body motions in the output buffer.
_CONTACT_TEXT = {
    "Fz_left": "wheel load of the left wheel (contact at +b), positive down [N]",
    "Fz_right": "wheel load of the right wheel (contact at -b), positive down [N]",
    "contact": "1 while both wheels carry load, 0 once one has lifted [1]",
}
_CONTACT_OUTPUTS = tuple((name, _CONTACT_TEXT[name]) for name in WHEEL_CONTACT_NAMES)
_H_DEFAULT = 1e-3
#: FMI version of this adapter (3 in the copy that fmus/build.py derives for FMI 3.0)
FMI_VERSION = 2


def _variables(params: VehicleParams):
    """The FMI variables with their start values: ``(variables, input names, output names)``.

    The input names are in kernel order (all displacements, then velocities, then accelerations);
    the time-varying output names in the order of the slave's output buffer.
    """
    variables = [
        Variable(name, "parameter", value, _PARAMETER_DESCRIPTIONS[name])
        for name, value in params.as_dict().items()
    ]
    variables.append(Variable("speed", "parameter", 0.0, "speed of the car along +x [m/s]"))
    variables.append(
        Variable("x0", "parameter", 0.0, "position of the car's front end at t = 0 [m]")
    )
    variables.append(Variable("delta0", "parameter", 0.0,
                              "static compression of each wheel on its Hertz spring, "
                              "P = (delta/G)^1.5 with G = delta0/P0^(2/3); 0: rigid contact "
                              "(every wheelset follows the rail) [m]"))
    for k in range(1, 5):
        for suffix, meaning in _INPUTS:
            variables.append(Variable(f"wheelset[{k}].{suffix}", "input", 0.0, meaning))
    inputs = [
        f"wheelset[{k}].{suffix}"
        for group in (_INPUTS[0:3], _INPUTS[3:6], _INPUTS[6:9])
        for k in range(1, 5)
        for suffix, _ in group
    ]
    x_pos = -params.wheelset_offsets()
    m = vehicle_matrices(params)
    for k in range(1, 5):
        variables.append(Variable(f"wheelset[{k}].x", "output", x_pos[k - 1],
                                  "position along the track [m]", initial="calculated"))
        for i, (suffix, meaning) in enumerate(_FORCES + _FORCES_S):
            start = m.f_static[3 * (k - 1) + i % 3]
            variables.append(Variable(f"wheelset[{k}].{suffix}", "output", start, meaning,
                                      initial="calculated"))
        variables.append(Variable(f"wheelset[{k}].m", "output", params.m_w,
                                  "mass of the wheelset [kg]", initial="calculated"))
        variables.append(Variable(f"wheelset[{k}].J", "output", params.J_wx,
                                  "roll inertia of the wheelset [kg m2]", initial="calculated"))
        for suffix, meaning in _CONTACT_OUTPUTS:
            start = 1.0 if suffix == "contact" else 0.5 * m.f_static[3 * (k - 1) + 2]
            variables.append(Variable(f"wheelset[{k}].{suffix}", "output", start, meaning,
                                      initial="calculated"))
    for body, label in _BODIES:
        for disp, _, meaning, _ in _BODY_MOTIONS:
            variables.append(Variable(f"{body}.{disp}", "output", 0.0, f"{label}: {meaning}",
                                      initial="calculated"))
        for _, acc, _, meaning in _BODY_MOTIONS:
            variables.append(Variable(f"{body}.{acc}", "output", 0.0, f"{label}: {meaning}",
                                      initial="calculated"))
    outputs = [f"wheelset[{k}].x" for k in range(1, 5)]
    outputs += [f"wheelset[{k}].{s}" for k in range(1, 5) for s, _ in _FORCES]
    outputs += [f"wheelset[{k}].{s}" for k in range(1, 5) for s, _ in _FORCES_S]
    outputs += [f"{body}.{m[0]}" for body, _ in _BODIES for m in _BODY_MOTIONS]
    outputs += [f"{body}.{m[1]}" for body, _ in _BODIES for m in _BODY_MOTIONS]
    outputs += [f"wheelset[{k}].{s}" for k in range(1, 5) for s, _ in _CONTACT_OUTPUTS]
    return variables, inputs, outputs


@guard_entries
class Vehicle(TableAccess, Fmi2Slave):
    """One ICE-3 rail car (15 DOF) driven by the motion of its four wheelsets.

    Parameters
    ----------
    **kwargs
        Passed to :class:`pythonfmu.Fmi2Slave` (``instance_name``, ``resources``, ...).
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = "trainbridge"
        self.description = (
            "One rail car (body + 2 bogies, 15 DOF) on four wheelsets that follow the rail; "
            "outputs the wheel forces on the rail (Yu, Mao, Guo & Guo 2016). With delta0 > 0 "
            "each wheel stands on a Hertz spring (the wheelsets get roll and vertical DOFs and "
            "may lift); a communication step longer than 1/20 of the period of the wheelset's "
            "contact mode is then split into equal sub-steps, the rail motion interpolated "
            "linearly over the step"
        )
        # 1 ms: the step of every study; the Newmark step is unconditionally stable, and 1 ms
        # resolves the car's modes (the highest, bogie lateral, 15 Hz) with > 60 steps a period.
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0,
                                                    step_size=_H_DEFAULT)
        self.life = Lifecycle(start_known=FMI_VERSION == 2, fmi=FMI_VERSION)
        variables, inputs, outputs = _variables(TRAILER)
        self.table = RealTable(self, variables, fmi=FMI_VERSION)
        t = self.table
        self._param_names = VehicleParams.names()
        self._param_idx = t.slice(self._param_names)
        self._speed_i = t.index["speed"]
        self._x0_i = t.index["x0"]
        self._delta0_i = t.index["delta0"]
        self._in_idx = t.slice(inputs)
        self._out_idx = t.slice(outputs)
        self._in = np.zeros(self._in_idx.size)
        self._out = np.zeros(self._out_idx.size)
        n = N_WHEELSET
        self._u_w, self._v_w, self._a_w = self._in[:n], self._in[n:2 * n], self._in[2 * n:]
        self._x_w = self._out[0:4]  # wheelset positions, the head of the output buffer
        self._m_idx = t.slice([f"wheelset[{k}].{s}" for k in range(1, 5) for s in ("m", "J")])
        self.model = None
        self._hertz = False
        self._n_sub = 1
        self._step_size = None  # the last step size found consistent with the model's h
        self._offsets = TRAILER.wheelset_offsets()
        # parameters edited in this FMU's description (an SSP component's copy) make the outputs
        # computed from the trailer defaults stale
        self._init_outputs_stale = t.read_start_values(kwargs.get("resources"))

    def to_xml(self, model_options=None):
        """pythonfmu's model description with units, ``initial`` and the ModelStructure."""
        root = super().to_xml({} if model_options is None else model_options)
        return self.table.describe(root, dependencies=lambda name: ())

    # ---- values ---------------------------------------------------------------------------------

    def get_real(self, vrs):
        if self._init_outputs_stale:
            self._refresh_initial_outputs()
        return self.table.get(vrs)

    def set_real(self, vrs, values):
        before = self.parameters_settable()
        self.table.set(vrs, values, allow_parameters=before)
        if before:
            self._init_outputs_stale = True

    # ---- life cycle -----------------------------------------------------------------------------

    def _read_parameters(self):
        """Validated :class:`VehicleParams`, speed and x0 from the table (raises naming the parameter)."""
        values = self.table.values
        params = VehicleParams(
            **{name: float(v) for name, v in zip(self._param_names, values[self._param_idx])}
        )
        speed = float(values[self._speed_i])
        if speed < 0:
            raise FmiInputError(f"speed must be non-negative, got {speed} m/s")
        delta0 = float(values[self._delta0_i])
        if not (np.isfinite(delta0) and 0 <= delta0 < 0.01):
            raise FmiInputError(f"delta0 must be in [0, 0.01) m (0: rigid contact), got {delta0} m")
        G = delta0 / static_wheel_load(params) ** (2.0 / 3.0)
        return params, speed, float(values[self._x0_i]), G

    def _start(self):
        """Build the kernel at rest under the current inputs and write the outputs at t = 0."""
        params, speed, x0, G = self._read_parameters()
        h = self.model.h if self.model is not None else _H_DEFAULT
        self._hertz = G > 0
        self._n_sub = 1
        if self._hertz:
            self._h_max = 1.0 / (_HERTZ_STEPS_PER_PERIOD * hertz_wheelset_frequency(params, G))
            self.model = HertzVehicleModel(params, h, G)
        else:
            self.model = VehicleModel(params, h)
        self._half_span = params.b
        self._step_size = None
        self._speed, self._x0 = speed, x0
        self._offsets = params.wheelset_offsets()
        self.table.values[self._m_idx] = 0.0 if self._hertz else np.tile([params.m_w,
                                                                          params.J_wx], 4)
        self.table.values.take(self._in_idx, out=self._in)
        self.model.reset(self._u_w, self._v_w, self._a_w)
        self._write_outputs(0.0)

    def _refresh_initial_outputs(self):
        self._init_outputs_stale = False
        try:
            self._start()
        except ValueError as exc:  # a parameter not valid (yet): refused at exitInitializationMode
            raise FmiInputError(str(exc)) from exc

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):  # FMI 3: start only
        self.life.setup(start_time)

    def enter_initialization_mode(self):
        self.life.enter()

    def exit_initialization_mode(self):
        self.life.require("fmi2ExitInitializationMode", "initialization")
        self._init_outputs_stale = False
        try:
            self._start()
        except ValueError as exc:
            self.life.state = "error"
            raise FmiInputError(str(exc)) from exc
        self.life.state = "stepping"

    def terminate(self):
        self.life.terminate()

    def _write_outputs(self, t):
        m = self.model
        F, F_s = m.wheel_forces()
        np.subtract(self._x0 + self._speed * t, self._offsets, out=self._x_w)
        self._out[4:16] = F
        self._out[16:28] = F_s
        self._out[28:43] = m.displacement
        self._out[43:58] = m.acceleration
        sides = self._out[58:70].reshape(4, 3)
        if self._hertz:
            P, contact = m.wheel_loads()
            sides[:, 0:2] = P
            sides[:, 2] = contact.min(axis=1)
        else:  # the rigid wheelset's resultant split between the contacts at ±b
            half, transfer = 0.5 * F[2::3], F[1::3] / (2.0 * self._half_span)
            sides[:, 0] = half - transfer
            sides[:, 1] = half + transfer
            sides[:, 2] = (np.minimum(sides[:, 0], sides[:, 1]) > 0.0).astype(float)
        self.table.values[self._out_idx] = self._out

    def do_step(self, current_time, step_size):
        self.life.check_step(current_time, step_size)
        m = self.model
        if step_size != self._step_size:  # the common case skips the model's h lookups
            n_sub = max(1, int(np.ceil(step_size / self._h_max - 1e-9))) if self._hertz else 1
            h = step_size / n_sub
            if abs(h - m.h) > _H_REL_TOL * m.h:
                m.set_step_size(h)
            self._step_size = step_size
            self._n_sub = n_sub
        if self._hertz and self._n_sub > 1:
            start = np.concatenate([m.wheelset_displacement, m.wheelset_velocity,
                                    m.wheelset_acceleration])
            self.table.values.take(self._in_idx, out=self._in)
            for i in range(1, self._n_sub + 1):  # rail motion linear over the step
                w = i / self._n_sub
                u = (1.0 - w) * start + w * self._in
                m.step(u[:12], u[12:24], u[24:])
        else:
            self.table.values.take(self._in_idx, out=self._in)
            m.step(self._u_w, self._v_w, self._a_w)
        self._write_outputs(current_time + step_size)
        self.life.advance(current_time, step_size)
        return True

    # ---- state for rollback ---------------------------------------------------------------------

    def _get_fmu_state(self):
        return {
            "values": self.table.values.copy(),
            "kernel": self.model.get_state() if self.model is not None else None,
            "h": self.model.h if self.model is not None else None,
            "life": [self.life.state, self.life.time],
        }

    def _set_fmu_state(self, state):
        self.table.values[:] = np.asarray(state["values"], dtype=float)
        self.life.state, self.life.time = str(state["life"][0]), float(state["life"][1])
        if state["kernel"] is None:
            self.model = None
            self._init_outputs_stale = True
            return
        if self.model is None:
            self._start()
        if abs(state["h"] - self.model.h) > _H_REL_TOL * self.model.h:
            self.model.set_step_size(state["h"])
        self._step_size = None
        self.model.set_state(state["kernel"])

    @staticmethod
    def _fmu_state_to_bytes(state):
        return Fmi2Slave._fmu_state_to_bytes(
            {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in state.items()}
        )
