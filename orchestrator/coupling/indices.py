"""Running-safety and ride-comfort indices, derived channels computed from recorded histories.

A derived channel is computed after a run from the response channels it needs (its *inputs*) and
is then stored, analysed (moments, extreme value, exceedance probabilities) and plotted like any
other channel. Names, per car ``i`` and wheelset ``k``:

``car{i}.wheelset{k}.Q_over_P`` [-]
    derailment quotient, the larger over the two wheels of ``|Q_j| / P_j``;
``car{i}.wheelset{k}.unloading`` [-]
    wheel unloading ratio ``ΔP/P = (P_0 − P_j) / P_0``, the larger over the two wheels
    (positive when a wheel is unloaded; its extreme value is one-sided, ``max_t``);
``car{i}.wheelset{k}.lateral_force`` [N]
    wheelset lateral force ``|ΣY| = |Fy|``;
``car{i}.wheelset{k}.Fz_left``, ``car{i}.wheelset{k}.Fz_right`` [N]
    the left (``+b``) and right wheel load ``P_L``, ``P_R`` (positive down);
``car{i}.wheelset{k}.contact_loss`` [-]
    the fraction of the passage, up to each time, in which a wheel of the wheelset has no load
    (``P_j ≤`` :data:`LIFT_TOLERANCE` ``· P_0``): under Hertz contact a lifted wheel, under rigid
    contact a wheel the model pulls down; its extreme value (one-sided, the final value) is the
    fraction of the whole passage;
``car{i}.body.sperling_z``, ``car{i}.body.sperling_y`` [-]
    Sperling ride index ``W_z`` of the vertical and lateral car-body acceleration;
``car{i}.body.comfort`` [-]
    EN 12299 simplified comfort index ``N = 6 √(a_y,Wd² + a_z,Wb²)`` from running RMS values.

Wheel forces (the model gives only the wheelset resultant at the wheelset centre: lateral force
``Fy``, vertical load ``Fz`` positive down, moment ``Mx`` about ``+x``; ``docs/design.md``): the
contact forces act at the rail heads, ``y = ±b`` (left ``+b``) and ``r_0`` below the wheelset
centre. Moments of the two contact forces about the wheelset centre equal ``Mx``::

    b (P_R − P_L) + r_0 (Q_L + Q_R) = Mx,     P_L + P_R = Fz,     Q_L + Q_R = Fy

hence ``P_{L,R} = Fz/2 ∓ (Mx − r_0 Fy) / (2b)``. Under Hertz contact a lifted wheel takes no
lateral force (the loaded one takes all of ``Fy``; ``Q/P = 0`` on the lifted one). Under Hertz contact the model's own wheel
forces are at ``±b`` with the lateral force at the wheelset centre, ``Mx = b (P_R − P_L)``
exactly, so its context has ``r_0 = 0`` and clips the round-off of a lifted wheel's ``P = 0``
(``IndexContext.from_study``): ``ΔP/P`` is then exactly 1 where a wheel lifts. How ``Fy`` is shared between the wheels is not
determined by statics (the model has no creep law): each wheel is given half, ``Q_L = Q_R = Fy/2``.
``P_0 = g (m_c/4 + m_t/2 + m_w) / 2`` is the static wheel load of the car's parameters.

Sperling (Sperling & Betzhold 1956, as tabulated in Garg & Dukkipati, *Dynamics of Railway
Vehicle Systems*, 1984, ch. 12): a harmonic acceleration of amplitude ``A`` [cm/s²] and
frequency ``f`` [Hz] has ``W_z = 0.896 (A³ F(f) / f)^{1/10}`` with the weighting

* vertical: ``F = 0.325 f²`` (0.5–5.9 Hz), ``400 / f²`` (5.9–20 Hz), ``1`` (above 20 Hz);
* lateral: ``F = 0.8 f²`` (0.5–5.4 Hz), ``650 / f²`` (5.4–26 Hz), ``1`` (above 26 Hz).

Writing ``B(f) = (F(f)/f)^{1/3}``, ``W_z = 0.896 (A B)^{0.3} = 0.896 (√2 a_B)^{0.3}`` where
``a_B`` is the RMS of the acceleration weighted by ``B``. For a record, the weighting is applied
exactly in the frequency domain (zero outside 0.5–30 Hz) and ``a_B`` is a running RMS over
:data:`WINDOW_S`; components combine by energy (for a pure sine this is Sperling's formula).

EN 12299 (2009, Annex A; the same filters as ISO 2631-1 and ISO 2631-4) weights with products
of second-order sections, ``ω_i = 2π f_i``:

* band limit ``H_h = s² / (s² + ω_1 s/Q_1 + ω_1²)``, ``H_l = ω_2² / (s² + ω_2 s/Q_1 + ω_2²)``,
  ``Q_1 = 1/√2``;
* transition ``H_t = (1 + s/ω_3) / (1 + s/(Q_4 ω_4) + s²/ω_4²)``;
* upward step ``H_s = (1 + s/(Q_5 ω_5) + s²/ω_5²) / (1 + s/(Q_6 ω_6) + s²/ω_6²) · (ω_5/ω_6)²``;

with the standard's constants (:data:`WEIGHTINGS`): ``W_b`` (vertical) f₁ = 0.4, f₂ = 100,
f₃ = f₄ = 16 Hz, Q₄ = 0.55, f₅ = 2.5, Q₅ = 0.9, f₆ = 4 Hz, Q₆ = 0.95, K = 1.024; ``W_d``
(horizontal) f₁ = 0.4, f₂ = 100, f₃ = f₄ = 2 Hz, Q₄ = 0.63, no step, K = 1. They are realised
digitally with ``scipy.signal`` (bilinear transform at the run's sampling rate, second-order
sections). The standard's simplified method takes the 95th percentile of 5-s RMS values over
5 min; a bridge passage lasts seconds, so here the running RMS over :data:`WINDOW_S` is the
channel, and its maximum over the passage (more severe than a percentile) is the extreme value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .layout import time_grid
from .observers import ChannelSpec

__all__ = [
    "INDEX_SUFFIXES", "WEIGHTINGS", "WHEEL_RADIUS_M", "WINDOW_S", "IndexContext",
    "index_catalogue", "is_index", "index_inputs", "engine_channels", "compute_indices",
    "wheelset_index",
    "index_limits", "peak_over_passage", "wheel_loads", "derailment_quotient",
    "unloading_ratio", "sperling_gain", "sperling_index", "sperling_of_sine",
    "sperling_weighted", "sperling_of_weighted", "weighting_zpk", "weighting_sos", "weighted",
    "running_rms", "comfort_index", "comfort_of_weighted",
]

#: Nominal rolling radius of the wheels [m]: ICE 3 wheels of 920 mm diameter (new).
WHEEL_RADIUS_M: float = 0.46

#: Running window of the Sperling and EN 12299 RMS values [s] (EN 12299 uses 5 s over a
#: 5-min record; a passage here lasts about 6 s).
WINDOW_S: float = 2.0

_WHEELSET_INDICES = (
    ("Q_over_P", "1", "derailment quotient max_j |Q_j|/P_j over the two wheels"),
    ("unloading", "1", "wheel unloading ratio max_j (P_0 - P_j)/P_0 over the two wheels"),
    ("lateral_force", "N", "wheelset lateral force |Fy| (sum over both wheels)"),
    ("Fz_left", "N", "left wheel load P_L (contact at +b), positive down"),
    ("Fz_right", "N", "right wheel load P_R (contact at -b), positive down"),
    ("contact_loss", "1", "fraction of the passage so far with a wheel unloaded (P_j <= 0)"),
)
#: A wheel counts as lifted when its load is at most this fraction of ``P_0`` (the round-off of
#: a Hertz wheel's ``P = 0`` recovered from ``Fz`` and ``Mx``).
LIFT_TOLERANCE = 1e-9
_BODY_INDICES = (
    ("sperling_z", "1", "Sperling ride index W_z of the vertical acceleration (running window)"),
    ("sperling_y", "1", "Sperling ride index W_z of the lateral acceleration (running window)"),
    ("comfort", "1", "EN 12299 simplified comfort index 6 sqrt(a_y,Wd^2 + a_z,Wb^2) "
                     "(running RMS)"),
)

#: Suffixes of the derived channels.
INDEX_SUFFIXES: tuple[str, ...] = tuple(s for s, _, _ in _WHEELSET_INDICES + _BODY_INDICES)

#: EN 12299 / ISO 2631 weightings: f1, f2, f3, f4, Q4, f5, Q5, f6, Q6 [Hz or -], K.
#: ``W_k`` (ISO 2631-1 vertical, seated) is not used by an index; it shares the form of ``W_b``
#: and has a published table, so it checks the four-stage construction.
WEIGHTINGS: dict[str, dict[str, float | None]] = {
    "Wb": {"f1": 0.4, "f2": 100.0, "f3": 16.0, "f4": 16.0, "Q4": 0.55, "f5": 2.5, "Q5": 0.9,
           "f6": 4.0, "Q6": 0.95, "K": 1.024},
    "Wd": {"f1": 0.4, "f2": 100.0, "f3": 2.0, "f4": 2.0, "Q4": 0.63, "f5": None, "Q5": None,
           "f6": None, "Q6": None, "K": 1.0},
    "Wk": {"f1": 0.4, "f2": 100.0, "f3": 12.5, "f4": 12.5, "Q4": 0.63, "f5": 2.37, "Q5": 0.91,
           "f6": 3.35, "Q6": 0.91, "K": 1.0},
}

#: Limits per index suffix: ((label, value), ...); the lateral force's depends on the car.
_FIXED_LIMITS: dict[str, tuple[tuple[str, float], ...]] = {
    "Q_over_P": (("EN 14363 / TB 10621 derailment quotient", 0.8),),
    "unloading": (("TB 10621 / GB 5599 wheel unloading", 0.6),),
    "sperling_z": (("GB 5599 Sperling excellent", 2.5), ("GB 5599 Sperling good", 2.75),
                   ("GB 5599 Sperling acceptable", 3.0)),
    "sperling_y": (("GB 5599 Sperling excellent", 2.5), ("GB 5599 Sperling good", 2.75),
                   ("GB 5599 Sperling acceptable", 3.0)),
    "comfort": (("EN 12299 N very comfortable", 1.0), ("EN 12299 N comfortable", 2.0),
                ("EN 12299 N medium", 4.0)),
}

#: Indices whose extreme value is the one-sided ``max_t X`` (the others: ``max_t |X|``).
_ONE_SIDED = ("unloading", "contact_loss")


def _split(name: str) -> tuple[int, str, int | None, str] | None:
    """``"car3.wheelset2.Q_over_P"`` → (3, "wheelset", 2, "Q_over_P"); None if not an index."""
    parts = name.split(".")
    if len(parts) != 3 or not parts[0].startswith("car") or parts[2] not in INDEX_SUFFIXES:
        return None
    try:
        car = int(parts[0][3:])
    except ValueError:
        return None
    if parts[1] == "body" and parts[2] in (s for s, _, _ in _BODY_INDICES):
        return car, "body", None, parts[2]
    if parts[1].startswith("wheelset") and parts[2] in (s for s, _, _ in _WHEELSET_INDICES):
        try:
            return car, "wheelset", int(parts[1][8:]), parts[2]
        except ValueError:
            return None
    return None


def is_index(name: str) -> bool:
    """Whether ``name`` is a derived index channel."""
    return _split(name) is not None


def index_catalogue(n_cars: int) -> dict[str, ChannelSpec]:
    """Every derived channel of a train of ``n_cars``, by name (stable order).

    Returns
    -------
    dict of str to ChannelSpec
        ``source`` is ``"derived"`` and ``variable`` the function that computes it.
    """
    out: dict[str, ChannelSpec] = {}
    for i in range(1, n_cars + 1):
        for k in range(1, 5):
            for suffix, unit, text in _WHEELSET_INDICES:
                name = f"car{i}.wheelset{k}.{suffix}"
                out[name] = ChannelSpec(name, unit, f"car {i}, wheelset {k}: {text} [{unit}]",
                                        "derived", f"orchestrator.coupling.indices:{suffix}")
        for suffix, unit, text in _BODY_INDICES:
            name = f"car{i}.body.{suffix}"
            out[name] = ChannelSpec(name, unit, f"car {i}, car body: {text} [{unit}]",
                                    "derived", f"orchestrator.coupling.indices:{suffix}")
    return out


def index_inputs(name: str) -> tuple[str, ...]:
    """The recorded channels a derived channel is computed from."""
    parsed = _split(name)
    if parsed is None:
        raise KeyError(f"{name!r} is not a derived index channel")
    car, part, k, suffix = parsed
    if part == "wheelset":
        base = f"car{car}.wheelset{k}"
        if suffix == "lateral_force":
            return (f"{base}.Fy",)
        return (f"{base}.Fz", f"{base}.Fy", f"{base}.Mx")
    body = f"car{car}.body"
    return {"sperling_z": (f"{body}.az",), "sperling_y": (f"{body}.ay",),
            "comfort": (f"{body}.ay", f"{body}.az")}[suffix]


def engine_channels(names: Sequence[str]) -> list[str]:
    """What an engine must record for ``names``: the plain channels and every index's inputs."""
    out: list[str] = []
    for name in names:
        for c in (index_inputs(name) if is_index(name) else (name,)):
            if c not in out:
                out.append(c)
    return out


@dataclass(frozen=True)
class IndexContext:
    """What the indices need beyond the histories.

    Parameters
    ----------
    dt : float
        Time step of the histories [s].
    half_span : tuple of float, shape (n_cars,)
        ``b`` of every car: half the lateral distance of the wheel–rail contacts [m].
    static_wheel_load : tuple of float, shape (n_cars,)
        ``P_0`` of every car [N].
    wheel_radius : float
        ``r_0`` [m], the height of the wheelset centre above the contacts (0 under Hertz
        contact, whose lateral force acts at the wheelset centre).
    window : float
        Running RMS window [s].
    no_pull : bool
        The wheel loads cannot be negative (Hertz contact): clip the round-off at 0.
    """

    dt: float
    half_span: tuple[float, ...]
    static_wheel_load: tuple[float, ...]
    wheel_radius: float = WHEEL_RADIUS_M
    window: float = WINDOW_S
    no_pull: bool = False

    def wheel_loads(self, car: int, Fz, Fy, Mx):
        """``(P_L, P_R)`` of a wheelset of car ``car`` (1-based) from its resultant."""
        p_l, p_r = wheel_loads(Fz, Fy, Mx, self.half_span[car - 1], self.wheel_radius)
        if self.no_pull:
            p_l, p_r = np.maximum(p_l, 0.0), np.maximum(p_r, 0.0)
        return p_l, p_r

    @classmethod
    def from_study(cls, study) -> "IndexContext":
        """The context of a :class:`~orchestrator.config.study.Study` (its time grid and cars)."""
        cars = study.train.cars
        return cls(dt=float(time_grid(study).h),
                   half_span=tuple(float(c["b"]) for c in cars),
                   static_wheel_load=tuple(
                       0.5 * float(c["g"]) * (float(c["m_c"]) / 4 + float(c["m_t"]) / 2
                                              + float(c["m_w"])) for c in cars),
                   **({"wheel_radius": 0.0, "no_pull": True} if study.contact.hertz else {}))


# --------------------------------------------------------------------------------------------
# running safety
# --------------------------------------------------------------------------------------------


def wheel_loads(Fz: np.ndarray, Fy: np.ndarray, Mx: np.ndarray, half_span: float,
                wheel_radius: float = WHEEL_RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
    """Left and right wheel loads from the wheelset resultant.

    Parameters
    ----------
    Fz, Fy, Mx : ndarray, shape (..., n_steps)
        Wheel load (positive down) [N], lateral force on the rail (+y, to the left) [N] and
        moment on the rail about +x at the wheelset centre [N·m].
    half_span : float
        ``b`` [m]; the left contact is at ``y = +b``.
    wheel_radius : float
        ``r_0`` [m].

    Returns
    -------
    P_left, P_right : ndarray, shape (..., n_steps)
        ``Fz/2 ∓ (Mx − r_0 Fy) / (2b)`` [N].
    """
    if not half_span > 0:
        raise ValueError(f"half_span must be positive, got {half_span} m")
    transfer = (np.asarray(Mx) - wheel_radius * np.asarray(Fy)) / (2.0 * half_span)
    half = 0.5 * np.asarray(Fz)
    return half - transfer, half + transfer


def derailment_quotient(Fz, Fy, Mx, half_span: float,
                        wheel_radius: float = WHEEL_RADIUS_M) -> np.ndarray:
    """``max_j |Q_j| / P_j`` over the two wheels, ``Q_j = Fy/2``; shape of ``Fz``."""
    p_l, p_r = wheel_loads(Fz, Fy, Mx, half_span, wheel_radius)
    q = 0.5 * np.abs(np.asarray(Fy))
    return np.maximum(q / p_l, q / p_r)


def unloading_ratio(Fz, Fy, Mx, half_span: float, static_wheel_load: float,
                    wheel_radius: float = WHEEL_RADIUS_M) -> np.ndarray:
    """``max_j (P_0 − P_j) / P_0`` over the two wheels; shape of ``Fz``."""
    p_l, p_r = wheel_loads(Fz, Fy, Mx, half_span, wheel_radius)
    return (static_wheel_load - np.minimum(p_l, p_r)) / static_wheel_load


# --------------------------------------------------------------------------------------------
# ride comfort
# --------------------------------------------------------------------------------------------


def sperling_gain(f: np.ndarray, direction: str) -> np.ndarray:
    """``B(f) = (F(f)/f)^{1/3}`` of Sperling's weighting, zero outside 0.5–30 Hz.

    Parameters
    ----------
    f : ndarray
        Frequencies [Hz].
    direction : {"z", "y"}
        Vertical or lateral.
    """
    f = np.asarray(f, dtype=float)
    if direction == "z":
        knee, high, c_low, c_high = 5.9, 20.0, 0.325, 400.0
    elif direction == "y":
        knee, high, c_low, c_high = 5.4, 26.0, 0.8, 650.0
    else:
        raise ValueError(f"direction must be 'z' or 'y', got {direction!r}")
    band = (f >= 0.5) & (f <= 30.0)
    fs = np.where(band, f, 1.0)
    F = np.where(fs < knee, c_low * fs ** 2, np.where(fs < high, c_high / fs ** 2, 1.0))
    return np.where(band, np.cbrt(F / fs), 0.0)


def sperling_of_sine(amplitude: float, frequency: float, direction: str) -> float:
    """Sperling's closed form ``0.896 (A³ F(f)/f)^{1/10}``, ``A`` in m/s² (converted to cm/s²)."""
    b = float(sperling_gain(np.array([frequency]), direction)[0])
    return 0.896 * (100.0 * amplitude * b) ** 0.3


def running_rms(x: np.ndarray, dt: float, window: float = WINDOW_S) -> np.ndarray:
    """Trailing running RMS over ``window`` seconds, zero before the first sample.

    Parameters
    ----------
    x : ndarray, shape (..., n_steps)
    dt, window : float
        Step and window [s] (the window spans ``max(1, round(window/dt))`` samples).

    Returns
    -------
    ndarray, shape (..., n_steps)
        ``sqrt(Σ_{m=n−M+1}^{n} x_m² / M)``.
    """
    m = max(1, int(round(window / dt)))
    sq = np.cumsum(np.asarray(x, dtype=float) ** 2, axis=-1)
    lagged = np.zeros_like(sq)
    lagged[..., m:] = sq[..., :-m]
    return np.sqrt(np.maximum(sq - lagged, 0.0) / m)


def sperling_index(acc: np.ndarray, dt: float, direction: str,
                   window: float = WINDOW_S) -> np.ndarray:
    """Running Sperling index of an acceleration history.

    Parameters
    ----------
    acc : ndarray, shape (..., n_steps)
        Car-body acceleration [m/s²].
    dt : float
        Step [s].
    direction : {"z", "y"}
    window : float
        Running RMS window [s].

    Returns
    -------
    ndarray, shape (..., n_steps)
        ``0.896 (√2 · 100 a_B(t))^{0.3}`` with ``a_B`` the running RMS of the B-weighted
        acceleration in m/s².
    """
    return sperling_of_weighted(sperling_weighted(acc, dt, direction), dt, window)


def sperling_weighted(acc: np.ndarray, dt: float, direction: str) -> np.ndarray:
    """The acceleration ``(..., n_steps)`` weighted by Sperling's ``B(f)`` (exactly, in the
    frequency domain, zero-padded to twice the length): the linear part of
    :func:`sperling_index`."""
    from scipy import fft

    acc = np.asarray(acc, dtype=float)
    n = acc.shape[-1]
    nfft = fft.next_fast_len(2 * n)
    gain = sperling_gain(fft.rfftfreq(nfft, dt), direction)
    return fft.irfft(fft.rfft(acc, nfft, axis=-1) * gain, nfft, axis=-1)[..., :n]


def sperling_of_weighted(weighted_acc: np.ndarray, dt: float,
                         window: float = WINDOW_S) -> np.ndarray:
    """``0.896 (√2 · 100 a_B(t))^{0.3}`` from the B-weighted acceleration
    (:func:`sperling_weighted`): the nonlinear part of :func:`sperling_index`."""
    rms = running_rms(weighted_acc, dt, window)
    return 0.896 * (np.sqrt(2.0) * 100.0 * rms) ** 0.3


def weighting_zpk(name: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Analogue zeros, poles and gain of an EN 12299 / ISO 2631 weighting (:data:`WEIGHTINGS`).

    Returns
    -------
    z, p : ndarray
        Zeros and poles [rad/s].
    k : float
        Gain, including the factor ``K``.
    """
    from scipy import signal

    try:
        c = WEIGHTINGS[name]
    except KeyError:
        raise ValueError(f"weighting must be one of {sorted(WEIGHTINGS)}, got {name!r}") from None
    w = {key: 2 * np.pi * v for key, v in c.items() if key.startswith("f") and v is not None}
    q1 = 1.0 / np.sqrt(2.0)
    num = np.polymul([1.0, 0.0, 0.0], [w["f2"] ** 2])                     # H_h · H_l numerators
    den = np.polymul([1.0, w["f1"] / q1, w["f1"] ** 2], [1.0, w["f2"] / q1, w["f2"] ** 2])
    num = np.polymul(num, [1.0 / w["f3"], 1.0])                             # H_t
    den = np.polymul(den, [1.0 / w["f4"] ** 2, 1.0 / (c["Q4"] * w["f4"]), 1.0])
    if c["f5"] is not None:                                                 # H_s
        num = np.polymul(num, np.array([1.0 / w["f5"] ** 2, 1.0 / (c["Q5"] * w["f5"]), 1.0])
                         * (w["f5"] / w["f6"]) ** 2)
        den = np.polymul(den, [1.0 / w["f6"] ** 2, 1.0 / (c["Q6"] * w["f6"]), 1.0])
    z, p, k = signal.tf2zpk(np.asarray(num) * c["K"], den)
    return z, p, float(k)


def weighting_sos(name: str, dt: float) -> np.ndarray:
    """Digital second-order sections of a weighting at the sampling step ``dt`` [s] (bilinear)."""
    from scipy import signal

    z, p, k = weighting_zpk(name)
    zd, pd, kd = signal.bilinear_zpk(z, p, k, fs=1.0 / dt)
    return signal.zpk2sos(zd, pd, kd)


def weighted(acc: np.ndarray, name: str, dt: float) -> np.ndarray:
    """An acceleration history ``(..., n_steps)`` filtered by a weighting (zero initial state)."""
    from scipy import signal

    return signal.sosfilt(weighting_sos(name, dt), np.asarray(acc, dtype=float), axis=-1)


def comfort_index(ay: np.ndarray, az: np.ndarray, dt: float,
                  window: float = WINDOW_S) -> np.ndarray:
    """EN 12299 simplified comfort index ``6 √(a_y,Wd² + a_z,Wb²)`` from running RMS values.

    Parameters
    ----------
    ay, az : ndarray, shape (..., n_steps)
        Lateral and vertical car-body acceleration [m/s²].
    dt, window : float
        Step and running window [s].

    Returns
    -------
    ndarray, shape (..., n_steps)
    """
    return comfort_of_weighted(weighted(ay, "Wd", dt), weighted(az, "Wb", dt), dt, window)


def comfort_of_weighted(ay_wd: np.ndarray, az_wb: np.ndarray, dt: float,
                        window: float = WINDOW_S) -> np.ndarray:
    """``6 √(a_y,Wd² + a_z,Wb²)`` of running RMS values from the ``W_d``-weighted lateral and
    ``W_b``-weighted vertical accelerations (:func:`weighted`): the nonlinear part of
    :func:`comfort_index`."""
    ry = running_rms(ay_wd, dt, window)
    rz = running_rms(az_wb, dt, window)
    return 6.0 * np.sqrt(ry ** 2 + rz ** 2)


# --------------------------------------------------------------------------------------------
# the derived channels
# --------------------------------------------------------------------------------------------


def compute_indices(names: Sequence[str], histories: Mapping[str, np.ndarray],
                    context: IndexContext) -> dict[str, np.ndarray]:
    """The derived channels ``names`` from recorded histories.

    Parameters
    ----------
    names : sequence of str
        Derived channel names (others are ignored).
    histories : mapping of str to ndarray, each shape (..., n_steps)
        Must hold :func:`index_inputs` of every name.
    context : IndexContext

    Returns
    -------
    dict of str to ndarray, each shape (..., n_steps)
    """
    out: dict[str, np.ndarray] = {}
    for name in names:
        parsed = _split(name)
        if parsed is None:
            continue
        car, _, _, suffix = parsed
        if car > len(context.half_span):
            raise KeyError(f"{name}: the train has {len(context.half_span)} cars")
        b = context.half_span[car - 1]
        inputs = [np.asarray(histories[c], dtype=float) for c in index_inputs(name)]
        if suffix in ("Q_over_P", "unloading", "Fz_left", "Fz_right", "contact_loss"):
            p_l, p_r = context.wheel_loads(car, *inputs)
            out[name] = wheelset_index(suffix, p_l, p_r, inputs[1],
                                       context.static_wheel_load[car - 1], context.no_pull)
        elif suffix == "lateral_force":
            out[name] = np.abs(inputs[0])
        elif suffix == "sperling_z":
            out[name] = sperling_index(inputs[0], context.dt, "z", context.window)
        elif suffix == "sperling_y":
            out[name] = sperling_index(inputs[0], context.dt, "y", context.window)
        else:
            out[name] = comfort_index(inputs[0], inputs[1], context.dt, context.window)
    return out


def wheelset_index(suffix: str, p_l: np.ndarray, p_r: np.ndarray, Fy: np.ndarray,
                   static_wheel_load: float, no_pull: bool = False) -> np.ndarray:
    """A wheelset index from its wheel loads and lateral force (:func:`compute_indices`).

    Parameters
    ----------
    suffix : {"Q_over_P", "unloading", "Fz_left", "Fz_right", "contact_loss"}
    p_l, p_r : ndarray, shape (..., n_steps)
        Left and right wheel loads [N] (:meth:`IndexContext.wheel_loads`).
    Fy : ndarray, shape (..., n_steps)
        Wheelset lateral force [N].
    static_wheel_load : float
        ``P_0`` [N].
    no_pull : bool
        Hertz contact: a lifted wheel takes no lateral force, the other takes all of ``Fy``.
    """
    p0 = static_wheel_load
    if suffix == "Q_over_P":
        q = 0.5 * np.abs(Fy)
        if no_pull:  # a lifted wheel takes no lateral force: the other takes Fy
            off_l, off_r = p_l <= 0.0, p_r <= 0.0
            q_l = np.where(off_l, 0.0, np.where(off_r, 2.0 * q, q))
            q_r = np.where(off_r, 0.0, np.where(off_l, 2.0 * q, q))
            return np.maximum(np.divide(q_l, p_l, out=np.zeros_like(q_l), where=~off_l),
                              np.divide(q_r, p_r, out=np.zeros_like(q_r), where=~off_r))
        return np.maximum(q / p_l, q / p_r)
    if suffix == "unloading":
        return (p0 - np.minimum(p_l, p_r)) / p0
    if suffix == "Fz_left":
        return p_l
    if suffix == "Fz_right":
        return p_r
    if suffix == "contact_loss":
        lifted = np.minimum(p_l, p_r) <= LIFT_TOLERANCE * p0
        return np.cumsum(lifted, axis=-1) / lifted.shape[-1]
    raise ValueError(f"suffix must be a wheelset index of the wheel loads, got {suffix!r}")


def index_limits(name: str, context: IndexContext | None = None
                 ) -> tuple[tuple[str, float], ...]:
    """Limits of a derived channel: ((label, value), ...) in its unit (empty for other names).

    The wheelset lateral force limit is EN 14363's ``(ΣY)_lim = 10 + P/3`` [kN] with ``P`` the
    static axle load ``2 P_0`` [kN]; it needs ``context`` (without it: no limit).
    """
    parsed = _split(name)
    if parsed is None:
        return ()
    car, _, _, suffix = parsed
    if suffix == "lateral_force":
        if context is None or car > len(context.static_wheel_load):
            return ()
        axle_kn = 2.0 * context.static_wheel_load[car - 1] / 1e3
        return (("EN 14363 lateral force 10 + P/3 kN", 1e3 * (10.0 + axle_kn / 3.0)),)
    return _FIXED_LIMITS.get(suffix, ())


def peak_over_passage(name: str, values: np.ndarray) -> np.ndarray:
    """The extreme value of each sample: ``max_t X`` for one-sided indices, else ``max_t |X|``.

    Parameters
    ----------
    values : ndarray, shape (n_samples, n_steps)

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    parsed = _split(name)
    if parsed is not None and parsed[3] in _ONE_SIDED:
        return values.max(axis=1)
    return np.abs(values).max(axis=1)
