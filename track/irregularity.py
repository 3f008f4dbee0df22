"""Stochastic harmonic function (SHF) samples of track irregularities (paper Eqs. 16–22).

A sample of one field is ``r(x) = Σ_{i=1..N} A_i cos(Ω_i x + φ_i)`` with one random
frequency ``Ω_i`` inside the i-th sub-band of ``[Ω_l, Ω_u]`` and a phase uniform on
``[0, 2π)``; the modulated irregularity the wheels see is ``Φ(x) r(x)`` (Eq. 21).

Amplitudes
----------
The process has exactly the target one-sided PSD ``G`` on the band, for any N, iff
``A_i = √(2 G(Ω_i) / p_i(Ω_i))`` with ``p_i`` the density of ``Ω_i`` in its sub-band
(``docs/pdem.md``):

* ``placement="omega"``: ``Ω_i`` uniform in the sub-band, ``A_i = √(2 G ΔΩ_i)``;
* ``placement="wavelength"`` (the paper's Eq. 19 with its sign corrected to a minus,
  so that ``1/Ω`` — the wavelength — is uniform inside the sub-band):
  ``p_i(Ω) = Ω⁻² / (1/Ω_{i-1} − 1/Ω_i)`` and ``A_i = √(2 G Ω² (1/Ω_{i-1} − 1/Ω_i))``.

The paper's ``π⁻¹`` under the square root (Eqs. 17, 20) is left out: it does not
belong to a one-sided PSD in m²/(rad/m), whose variance is ``∫ G dΩ``.

Point layout
------------
A point ``u ∈ [0,1)^(2·N·k)`` for ``k`` active fields holds, for each active field in
the canonical order (alignment y, cross-level θ, vertical z), N coordinates placing the
frequencies and then N coordinates giving the phases ``φ = 2π u``.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .psd import FIELDS, PowerSpectrum, band_from_wavelengths, psd_for

logger = logging.getLogger(__name__)

__all__ = [
    "PARTITIONS",
    "PLACEMENTS",
    "IrregularitySettings",
    "IrregularityModel",
    "TrackIrregularity",
    "HarmonicIrregularity",
    "SmoothRail",
    "Modulation",
    "sub_band_edges",
]

#: Number of time steps required per period of the highest excitation frequency.
STEPS_PER_PERIOD = 20

#: Elements of a (component, x) work array per chunk in :meth:`HarmonicIrregularity.evaluate`.
_CHUNK_ELEMENTS = 1 << 21


def _edges_equal_omega(lo, hi, n, psd):
    return np.linspace(lo, hi, n + 1)


def _edges_equal_wavelength(lo, hi, n, psd):
    lam = np.linspace(2.0 * np.pi / hi, 2.0 * np.pi / lo, n + 1)
    return np.sort(2.0 * np.pi / lam)


def _edges_log(lo, hi, n, psd):
    return np.geomspace(lo, hi, n + 1)


def _edges_equal_variance(lo, hi, n, psd):
    # Cumulative variance on a fine log grid (trapezoid in log Ω), then inverted.
    s = np.linspace(np.log(lo), np.log(hi), 20001)
    om = np.exp(s)
    integrand = psd(om) * om
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(s))])
    edges = np.exp(np.interp(np.linspace(0.0, cum[-1], n + 1), cum, s))
    edges[0], edges[-1] = lo, hi
    return edges


#: Sub-band partition name -> function (omega_min, omega_max, n, psd) -> edges (n + 1,).
PARTITIONS = {
    "equal_omega": _edges_equal_omega,
    "equal_wavelength": _edges_equal_wavelength,
    "log": _edges_log,
    "equal_variance": _edges_equal_variance,
}

#: Frequency placements inside a sub-band.
PLACEMENTS = ("omega", "wavelength")


def sub_band_edges(
    band: Sequence[float], n_components: int, partition: str, psd: PowerSpectrum
) -> NDArray[np.float64]:
    """Edges of the N sub-bands of ``band``.

    Parameters
    ----------
    band : (float, float)
        ``(omega_min, omega_max)`` [rad/m].
    n_components : int
        N, the number of sub-bands.
    partition : {"equal_omega", "equal_wavelength", "log", "equal_variance"}
    psd : PowerSpectrum
        Used by ``"equal_variance"`` only.

    Returns
    -------
    ndarray, shape (n_components + 1,)
        Ascending edges ``Ω_0 = omega_min < … < Ω_N = omega_max`` [rad/m].
    """
    try:
        fn = PARTITIONS[partition]
    except KeyError:
        raise ValueError(f"partition must be one of {sorted(PARTITIONS)}, got {partition!r}") from None
    return fn(float(band[0]), float(band[1]), int(n_components), psd)


@dataclass(frozen=True)
class Modulation:
    """Non-stationary modulation Φ(x) of the paper's Eq. 21.

    ``Φ = 1`` on the embankment, ``√c`` on the bridge ``0 ≤ x < L``, and sinusoidal
    transitions on ``[−L₀, 0)`` and ``[L, L + L₀)``:
    ``Φ = ½(1+√c) + ½(1−√c) sin(π(x + 1.5 L₀)/L₀)`` before the bridge and
    ``Φ = ½(1+√c) + ½(1−√c) sin(π(x − L − 0.5 L₀)/L₀)`` after it.

    Continuity, checked analytically (and in the tests): at ``x = −L₀`` the sine is
    ``sin(π/2) = 1`` so Φ = 1; at ``x = 0`` it is ``sin(3π/2) = −1`` so Φ = √c; at
    ``x = L`` ``sin(−π/2) = −1`` (√c) and at ``x = L + L₀`` ``sin(π/2) = 1`` (1). The
    printed Eq. 21 is therefore continuous, and so is Φ' (the cosine vanishes at all
    four points); Φ'' jumps there by ``∓½(1−√c)(π/L₀)²`` — the wheel accelerations
    ``v² d²(Φr)/dx²`` inherit that finite jump, which is harmless for Newmark.

    Parameters
    ----------
    c : float
        PSD ratio bridge/embankment, ``0 < c``; 0.7 in the paper.
    transition_length : float
        ``L₀`` [m], default 20.
    bridge_length : float
        ``L`` [m]; the bridge occupies ``0 ≤ x < L``.
    """

    c: float = 0.7
    transition_length: float = 20.0
    bridge_length: float = 96.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.c) and self.c > 0):
            raise ValueError(f"c must be positive, got {self.c!r}")
        if not (np.isfinite(self.transition_length) and self.transition_length > 0):
            raise ValueError(f"transition_length must be positive, got {self.transition_length!r} m")
        if not (np.isfinite(self.bridge_length) and self.bridge_length >= 0):
            raise ValueError(f"bridge_length must be non-negative, got {self.bridge_length!r} m")

    def evaluate(self, x: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Φ, dΦ/dx, d²Φ/dx² at ``x``.

        Parameters
        ----------
        x : array_like, any shape
            Position along the track [m] (bridge starts at 0).

        Returns
        -------
        phi, dphi_dx, d2phi_dx2 : ndarray, shape of ``x``
            [-], [1/m], [1/m²].
        """
        x = np.asarray(x, dtype=float)
        sc = np.sqrt(self.c)
        l0, big_l = self.transition_length, self.bridge_length
        k = np.pi / l0
        mid, half = 0.5 * (1.0 + sc), 0.5 * (1.0 - sc)
        phi = np.ones_like(x)
        d1 = np.zeros_like(x)
        d2 = np.zeros_like(x)
        before = (x >= -l0) & (x < 0.0)
        on = (x >= 0.0) & (x < big_l)
        after = (x >= big_l) & (x < big_l + l0)
        for mask, shift in ((before, 1.5 * l0), (after, -big_l - 0.5 * l0)):
            arg = k * (x[mask] + shift)
            s, co = np.sin(arg), np.cos(arg)
            phi[mask] = mid + half * s
            d1[mask] = half * k * co
            d2[mask] = -half * k * k * s
        phi[on] = sc
        return phi, d1, d2


class TrackIrregularity(ABC):
    """One modulated sample of the three irregularity fields.

    Rows of every returned array: alignment y [m], cross-level θ [rad], vertical z [m].
    """

    @abstractmethod
    def evaluate(self, x: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Irregularity and its x-derivatives, modulation included.

        Parameters
        ----------
        x : array_like, any shape
            Positions along the track [m].

        Returns
        -------
        r, dr_dx, d2r_dx2 : ndarray, shape (3, \\*x.shape)
            Rows (y [m], θ [rad], z [m]); derivatives per m and per m².
        """

    def evaluate_moving(self, x0: ArrayLike, dx: float,
                        n_instants: int) -> tuple[NDArray, NDArray, NDArray]:
        """The same as ``evaluate`` at points moving uniformly: ``x[n, j] = x0[j] + n·dx``.

        A train at constant speed sees its wheelsets at exactly these positions
        (``dx = v h``); subclasses may use that structure to be faster.

        Parameters
        ----------
        x0 : array_like, shape (n_positions,)
            Positions at ``n = 0`` [m].
        dx : float
            Advance per step [m].
        n_instants : int
            Number of steps ``n = 0..n_instants-1``.

        Returns
        -------
        r, dr_dx, d2r_dx2 : ndarray, shape (3, n_instants, n_positions)
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        return self.evaluate(x0[None, :] + dx * np.arange(n_instants)[:, None])


class SmoothRail(TrackIrregularity):
    """A perfectly smooth rail: every field and derivative is zero (the "none" case)."""

    def evaluate(self, x: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        x = np.asarray(x, dtype=float)
        z = np.zeros((3, *x.shape))
        return z, z.copy(), z.copy()


class HarmonicIrregularity(TrackIrregularity):
    """An SHF sample: ``Φ(x) Σ_i A_i cos(Ω_i x + φ_i)`` per field.

    Parameters
    ----------
    amplitudes, omegas, phases : ndarray, shape (3, n_components)
        ``A`` [m or rad], ``Ω`` [rad/m], ``φ`` [rad] per field row (y, θ, z); a row of
        zero amplitudes is an inactive field and costs nothing.
    modulation : Modulation or None
        None means Φ ≡ 1.

    Notes
    -----
    Cost of :meth:`evaluate`: for M positions and k active fields, ``2·k·N·M``
    transcendental evaluations (one cos and one sin per component and position) and
    three ``(N × M)`` matrix–vector products per field; memory is bounded by working
    in chunks of about two million (component, position) pairs. For the default study
    (6000 steps × 32 wheelsets, one field, N = 50) that is about 2·10⁷ trig calls,
    about 0.4 s per active field on one core (measured) — call it once per run on the whole (n_steps, n_wheelsets)
    position array, not per step.
    """

    def __init__(
        self,
        amplitudes: NDArray,
        omegas: NDArray,
        phases: NDArray,
        modulation: Modulation | None = None,
    ) -> None:
        self.amplitudes = np.asarray(amplitudes, dtype=float)
        self.omegas = np.asarray(omegas, dtype=float)
        self.phases = np.asarray(phases, dtype=float)
        if not (self.amplitudes.shape == self.omegas.shape == self.phases.shape) or (
            self.amplitudes.ndim != 2 or self.amplitudes.shape[0] != 3
        ):
            raise ValueError(
                "amplitudes, omegas and phases must share shape (3, n_components), got "
                f"{self.amplitudes.shape}, {self.omegas.shape}, {self.phases.shape}"
            )
        self.modulation = modulation
        self._active = [i for i in range(3) if np.any(self.amplitudes[i] != 0.0)]

    def evaluate(self, x: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        x = np.asarray(x, dtype=float)
        flat = x.reshape(-1)
        m = flat.size
        out = np.zeros((3, 3, m))  # (derivative order, field, position)
        n = self.omegas.shape[1]
        chunk = max(1, _CHUNK_ELEMENTS // max(n, 1))
        for start in range(0, m, chunk):
            xs = flat[start:start + chunk]
            for f in self._active:
                om, a = self.omegas[f], self.amplitudes[f]
                arg = np.multiply.outer(om, xs)
                arg += self.phases[f][:, None]
                c = np.cos(arg)
                s = np.sin(arg, out=arg)
                out[0, f, start:start + chunk] = a @ c
                out[1, f, start:start + chunk] = -(a * om) @ s
                out[2, f, start:start + chunk] = -(a * om * om) @ c
        if self.modulation is not None and self._active:
            phi, d1, d2 = self.modulation.evaluate(flat)
            r, r1, r2 = out[0].copy(), out[1].copy(), out[2].copy()
            out[0] = phi * r
            out[1] = d1 * r + phi * r1
            out[2] = d2 * r + 2.0 * d1 * r1 + phi * r2
        shape = (3, *x.shape)
        return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)

    def evaluate_moving(self, x0: ArrayLike, dx: float,
                        n_instants: int) -> tuple[NDArray, NDArray, NDArray]:
        """``evaluate`` at ``x[n, j] = x0[j] + n·dx``, without a cosine per (n, j, component).

        ``Σ_i A_i e^{i(Ω_i (x0_j + n dx) + φ_i)} = Σ_i P[n, i] Q[i, j]`` with
        ``P[n, i] = e^{i Ω_i n dx}`` and ``Q[i, j] = A_i e^{i(Ω_i x0_j + φ_i)}``: one matrix
        product per field (and its derivatives, ``iΩ Q`` and ``−Ω² Q``), ``n_instants·N`` cosines
        and sines instead of ``2·n_instants·n_positions·N`` — about ten times faster for 32
        wheelsets. Only the real part is wanted, ``Re(P Q) = [cos, sin] · [Re Q; −Im Q]``: a
        real product of half the complex one's work. The result equals :meth:`evaluate` to
        round-off (the phase ``Ω n dx`` stays below ~10⁴ rad over a run, so its rounding is
        ~10⁻¹² rad).
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        m = x0.size
        n_instants = int(n_instants)
        out = np.zeros((3, 3, n_instants, m))  # (derivative order, field, step, position)
        steps = np.arange(n_instants) * float(dx)
        chunk = max(1, _CHUNK_ELEMENTS // max(self.omegas.shape[1], 1))
        for f in self._active:
            om, a, ph = self.omegas[f], self.amplitudes[f], self.phases[f]
            q = (a * np.exp(1j * ph))[:, None] * np.exp(1j * np.multiply.outer(om, x0))
            qs = np.concatenate([q, (1j * om)[:, None] * q, (-om * om)[:, None] * q], axis=1)
            qs = np.concatenate([qs.real, -qs.imag])  # (2N, 3m)
            n = om.size
            for start in range(0, n_instants, chunk):
                angle = np.multiply.outer(steps[start:start + chunk], om)
                cs = np.empty((angle.shape[0], 2 * n))
                np.cos(angle, out=cs[:, :n])
                np.sin(angle, out=cs[:, n:])
                z = (cs @ qs).reshape(-1, 3, m)
                out[:, f, start:start + chunk] = z.transpose(1, 0, 2)
        if self.modulation is not None and self._active:
            x = x0[None, :] + steps[:, None]
            phi, d1, d2 = self.modulation.evaluate(x)
            for f in self._active:  # in place, highest derivative first (it needs r and r')
                r, r1, r2 = out[0, f], out[1, f], out[2, f]
                r2 *= phi
                r2 += d2 * r + 2.0 * d1 * r1
                r1 *= phi
                r1 += d1 * r
                r *= phi
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class IrregularitySettings:
    """Settings of an SHF irregularity model.

    Attributes
    ----------
    fields : tuple of str
        Active fields, a subset of ("alignment", "cross_level", "vertical"); default
        vertical profile only (the paper's case).
    psd_family, psd_level : str
        Spectrum family and level (:func:`track.psd.psd_for`); default German low.
    band : (float, float)
        ``(lambda_min, lambda_max)`` wavelength band [m], default 2–80 m.
    n_components : int
        N per field, default 50 (the paper).
    partition : str
        Sub-band partition, a key of :data:`PARTITIONS`; default "equal_omega".
    placement : {"omega", "wavelength"}
        Frequency placement inside a sub-band; default "wavelength" (Eq. 19, corrected).
    c, transition_length, bridge_length : float
        Modulation (Eq. 21): PSD ratio on the bridge, ``L₀`` [m], ``L`` [m].
    modulate : bool
        False gives the stationary fields (Φ ≡ 1).
    """

    fields: tuple[str, ...] = ("vertical",)
    psd_family: str = "german"
    psd_level: str = "low"
    band: tuple[float, float] = (2.0, 80.0)
    n_components: int = 50
    partition: str = "equal_omega"
    placement: str = "wavelength"
    c: float = 0.7
    transition_length: float = 20.0
    bridge_length: float = 96.0
    modulate: bool = True
    psds: dict[str, PowerSpectrum] | None = field(default=None, compare=False)


class IrregularityModel:
    """SHF irregularity model: maps a representative point to a :class:`TrackIrregularity`.

    Parameters
    ----------
    settings : IrregularitySettings or None
        Defaults when None.
    **overrides
        Fields of :class:`IrregularitySettings` to replace, e.g. ``fields=("vertical",
        "alignment")``. ``psds`` may map a field name to a custom :class:`PowerSpectrum`.

    Attributes
    ----------
    n_dim : int
        ``2 · N · (number of active fields)``.
    fields : tuple of str
        Active fields in canonical order (the order of their blocks in a point).
    """

    def __init__(self, settings: IrregularitySettings | None = None, **overrides) -> None:
        s = settings if settings is not None else IrregularitySettings()
        if overrides:
            s = dataclasses.replace(s, **overrides)
        unknown = set(s.fields) - set(FIELDS)
        if unknown or not s.fields or len(set(s.fields)) != len(s.fields):
            raise ValueError(f"fields must be a non-empty subset of {FIELDS}, got {s.fields!r}")
        if not (isinstance(s.n_components, (int, np.integer)) and s.n_components >= 1):
            raise ValueError(f"n_components must be a positive integer, got {s.n_components!r}")
        if s.partition not in PARTITIONS:
            raise ValueError(f"partition must be one of {sorted(PARTITIONS)}, got {s.partition!r}")
        if s.placement not in PLACEMENTS:
            raise ValueError(f"placement must be one of {PLACEMENTS}, got {s.placement!r}")
        self.settings = s
        self.fields = tuple(f for f in FIELDS if f in s.fields)
        self.omega_band = band_from_wavelengths(*s.band)
        self.modulation = (
            Modulation(s.c, s.transition_length, s.bridge_length) if s.modulate else None
        )
        custom = s.psds or {}
        self.psds = {f: custom.get(f) or psd_for(s.psd_family, f, s.psd_level) for f in self.fields}
        self.edges = {
            f: sub_band_edges(self.omega_band, s.n_components, s.partition, self.psds[f])
            for f in self.fields
        }
        self.n_dim = 2 * s.n_components * len(self.fields)

    def variance(self, field_name: str) -> float:
        """Target variance ``∫ G dΩ`` of an active field over the band [m² or rad²]."""
        return self.psds[field_name].variance(self.omega_band)

    def components(self, point: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Amplitudes, frequencies and phases of the sample at ``point``.

        Parameters
        ----------
        point : array_like, shape (n_dim,)
            Coordinates in [0, 1).

        Returns
        -------
        amplitudes, omegas, phases : ndarray, shape (3, n_components)
            Rows (y, θ, z); rows of inactive fields are zero.
        """
        u = np.asarray(point, dtype=float)
        if u.shape != (self.n_dim,):
            raise ValueError(f"point must have shape ({self.n_dim},), got {u.shape}")
        if np.any(u < 0) or np.any(u >= 1) or not np.all(np.isfinite(u)):
            raise ValueError("point coordinates must lie in [0, 1)")
        n = self.settings.n_components
        amp = np.zeros((3, n))
        om = np.zeros((3, n))
        ph = np.zeros((3, n))
        for k, f in enumerate(self.fields):
            row = FIELDS.index(f)
            uf, up = u[2 * n * k:2 * n * k + n], u[2 * n * k + n:2 * n * (k + 1)]
            lo, hi = self.edges[f][:-1], self.edges[f][1:]
            g = self.psds[f]
            if self.settings.placement == "omega":
                w = lo + (hi - lo) * uf
                a = np.sqrt(2.0 * g(w) * (hi - lo))
            else:
                inv_span = 1.0 / lo - 1.0 / hi
                w = 1.0 / (1.0 / lo - inv_span * uf)
                a = np.sqrt(2.0 * g(w) * w * w * inv_span)
            amp[row], om[row], ph[row] = a, w, 2.0 * np.pi * up
        return amp, om, ph

    def sample(self, point: ArrayLike) -> HarmonicIrregularity:
        """The modulated sample at a representative point.

        Parameters
        ----------
        point : array_like, shape (n_dim,)
            Coordinates in [0, 1), layout as in the module docstring.

        Returns
        -------
        HarmonicIrregularity
        """
        return HarmonicIrregularity(*self.components(point), modulation=self.modulation)

    def check_time_step(self, speed_m_s: float, h: float) -> None:
        """Reject a time step that cannot resolve the band at this speed.

        The highest excitation frequency is ``v / lambda_min``; at least
        :data:`STEPS_PER_PERIOD` (20) steps per period are required.

        Parameters
        ----------
        speed_m_s : float
            Train speed [m/s], positive.
        h : float
            Time step [s], positive.

        Raises
        ------
        ValueError
            Naming the band, the speed and the largest admissible step.
        """
        if not (np.isfinite(speed_m_s) and speed_m_s > 0):
            raise ValueError(f"speed must be positive, got {speed_m_s!r} m/s")
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"time step h must be positive, got {h!r} s")
        lam_min, lam_max = self.settings.band
        f_max = speed_m_s / lam_min
        h_max = 1.0 / (STEPS_PER_PERIOD * f_max)
        if h > h_max * (1.0 + 1e-12):
            raise ValueError(
                f"time step h = {h:g} s cannot resolve the irregularity band "
                f"{lam_min:g}-{lam_max:g} m at {speed_m_s:g} m/s: the shortest wavelength "
                f"excites {f_max:.4g} Hz, which needs h <= {h_max:.4g} s "
                f"({STEPS_PER_PERIOD} steps per period)"
            )
