"""One-sided power spectral densities of track irregularities.

Every spectrum here is a callable ``S(omega)`` of the spatial circular frequency
``omega`` [rad/m] returning a one-sided PSD in m²/(rad/m) (rad²/(rad/m) for the
cross-level angle), so that the variance of the field over a band is
``∫ S(Ω) dΩ`` (:meth:`PowerSpectrum.variance`).

Which constants ship, and why
-----------------------------
* German high-speed spectra (low and high interference): the constants are the ones
  fixed by the project's model description (``docs/model.md``, section
  "Track and the wheel–rail interface"). Their primary source, the ORE B176 /
  Deutsche Bundesbahn report, is not publicly retrievable; the values agree with
  every independent secondary implementation consulted (Chinese and European
  research codes, several hits on the same digits). They are the project default.
* US FRA classes 1–6 and the Chinese TB/T 3352-2014 ballastless spectrum are NOT
  shipped: neither the FRA report nor the TB/T standard text could be consulted, and
  an unverified constant must not be shipped. :class:`RationalPSD` and
  :class:`PiecewisePowerLawPSD` let a user supply those constants from the primary
  document (TB/T 3352 is a piecewise ``A/fⁿ`` law in mm²/(1/m) of cyclic frequency
  ``f`` [1/m]; :class:`PiecewisePowerLawPSD` converts with ``S_Ω = S_f·10⁻⁶/(2π)``).
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import integrate

logger = logging.getLogger(__name__)

__all__ = [
    "FIELDS",
    "PowerSpectrum",
    "GermanHighSpeedPSD",
    "RationalPSD",
    "PiecewisePowerLawPSD",
    "band_from_wavelengths",
    "psd_for",
    "PSD_FAMILIES",
]

#: Irregularity fields in their canonical order (rows of every irregularity array).
FIELDS: tuple[str, str, str] = ("alignment", "cross_level", "vertical")

#: Half the lateral distance between the wheel–rail contact points [m] (docs/model.md).
HALF_GAUGE_B_M = 0.75


def band_from_wavelengths(lambda_min: float, lambda_max: float) -> tuple[float, float]:
    """Spatial circular-frequency band of a wavelength band.

    Parameters
    ----------
    lambda_min, lambda_max : float
        Shortest and longest wavelength [m], ``0 < lambda_min < lambda_max``.

    Returns
    -------
    tuple of float
        ``(omega_min, omega_max) = (2π/lambda_max, 2π/lambda_min)`` [rad/m].
    """
    if not (np.isfinite(lambda_min) and lambda_min > 0):
        raise ValueError(f"lambda_min must be positive, got {lambda_min!r} m")
    if not (np.isfinite(lambda_max) and lambda_max > lambda_min):
        raise ValueError(
            f"lambda_max must exceed lambda_min = {lambda_min} m, got {lambda_max!r} m"
        )
    return 2.0 * np.pi / lambda_max, 2.0 * np.pi / lambda_min


def _check_band(band: Sequence[float]) -> tuple[float, float]:
    lo, hi = (float(v) for v in band)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
        raise ValueError(f"band must be (omega_min, omega_max) with 0 <= min < max rad/m, got {band!r}")
    return lo, hi


class PowerSpectrum(ABC):
    """Base class of a one-sided spatial PSD ``S(Ω)`` [m²/(rad/m)].

    Subclasses implement :meth:`_evaluate` on a float array of Ω [rad/m].
    """

    #: Unit of the spectrum, for labels and docs.
    unit: str = "m^2/(rad/m)"

    def __call__(self, omega: ArrayLike) -> NDArray[np.float64]:
        """Evaluate the spectrum.

        Parameters
        ----------
        omega : array_like, any shape
            Spatial circular frequency [rad/m], non-negative.

        Returns
        -------
        ndarray, same shape as ``omega``
            One-sided PSD [m²/(rad/m)] (rad²/(rad/m) for an angle).
        """
        om = np.asarray(omega, dtype=float)
        if np.any(om < 0) or not np.all(np.isfinite(om)):
            raise ValueError("omega must be finite and non-negative [rad/m]")
        return self._evaluate(om)

    @abstractmethod
    def _evaluate(self, omega: NDArray[np.float64]) -> NDArray[np.float64]:
        """The spectrum at validated, non-negative frequencies (the subclass's formula)."""

    def _breakpoints(self) -> tuple[float, ...]:
        return ()

    def variance(self, band: Sequence[float]) -> float:
        """Variance ``∫ S(Ω) dΩ`` over a band, by adaptive quadrature.

        Parameters
        ----------
        band : (float, float)
            ``(omega_min, omega_max)`` [rad/m]; see :func:`band_from_wavelengths`.

        Returns
        -------
        float
            Variance [m²] (rad² for an angle).
        """
        lo, hi = _check_band(band)
        # Integrate in log Ω where the band allows: the spectra span decades.
        edges = [lo, *[b for b in self._breakpoints() if lo < b < hi], hi]
        total = 0.0
        for a, b in zip(edges[:-1], edges[1:]):
            if a > 0:
                val, _ = integrate.quad(
                    lambda s: float(self._evaluate(np.asarray(np.exp(s)))) * np.exp(s),
                    np.log(a), np.log(b), epsabs=0.0, epsrel=1e-10, limit=200,
                )
            else:
                val, _ = integrate.quad(
                    lambda w: float(self._evaluate(np.asarray(w))), a, b,
                    epsabs=0.0, epsrel=1e-10, limit=200,
                )
            total += val
        return total


@dataclass(frozen=True)
class RationalPSD(PowerSpectrum):
    """``S(Ω) = scale · Ω^(2·m) / Π_k (Ω² + w_k²)`` — the rational family (German, FRA).

    Parameters
    ----------
    scale : float
        Numerator constant [m²·(rad/m)^(2·len(poles) − 2m − 1)] so that S is in
        m²/(rad/m).
    poles : tuple of float
        Corner frequencies ``w_k`` [rad/m] (``w_k = 0`` gives a ``1/Ω²`` factor).
    numerator_power : int
        ``m``: the numerator is ``Ω^(2m)`` (1 for the German cross-level).
    """

    scale: float
    poles: tuple[float, ...]
    numerator_power: int = 0

    def _evaluate(self, omega: NDArray[np.float64]) -> NDArray[np.float64]:
        om2 = omega * omega
        den = np.ones_like(om2)
        for w in self.poles:
            den = den * (om2 + w * w)
        with np.errstate(divide="ignore"):
            return self.scale * om2**self.numerator_power / den

    def _breakpoints(self) -> tuple[float, ...]:
        return tuple(w for w in self.poles if w > 0)


class GermanHighSpeedPSD(RationalPSD):
    """German high-speed track spectra (low or high interference).

    ``S_v = A_v Ωc² / ((Ω²+Ωr²)(Ω²+Ωc²))`` (vertical profile) [m²/(rad/m)],
    ``S_a = A_a Ωc² / ((Ω²+Ωr²)(Ω²+Ωc²))`` (alignment) [m²/(rad/m)],
    ``S_c = (A_v/b²) Ωc² Ω² / ((Ω²+Ωr²)(Ω²+Ωc²)(Ω²+Ωs²))`` (cross-level ANGLE)
    [rad²/(rad/m)], i.e. the height-difference spectrum divided by ``b²``,
    ``b = 0.75`` m.

    Constants (source: ``docs/model.md``; ORE B176 not retrievable, values
    agree with independent secondary implementations):
    ``Ωc = 0.8246``, ``Ωr = 0.0206``, ``Ωs = 0.4380`` rad/m;
    low interference ``A_v = 4.032e-7``, ``A_a = 2.119e-7`` m²·rad/m;
    high interference ``A_v = 1.080e-6``, ``A_a = 6.125e-7`` m²·rad/m.

    Parameters
    ----------
    field : {"alignment", "cross_level", "vertical"}
    level : {"low", "high"}
        Interference level, default ``"low"``.
    """

    OMEGA_C = 0.8246  # rad/m, docs/model.md
    OMEGA_R = 0.0206  # rad/m, docs/model.md
    OMEGA_S = 0.4380  # rad/m, docs/model.md
    A_V = {"low": 4.032e-7, "high": 1.080e-6}  # m²·rad/m, docs/model.md
    A_A = {"low": 2.119e-7, "high": 6.125e-7}  # m²·rad/m, docs/model.md

    def __init__(self, field: str = "vertical", level: str = "low") -> None:
        if field not in FIELDS:
            raise ValueError(f"field must be one of {FIELDS}, got {field!r}")
        if level not in self.A_V:
            raise ValueError(f"level must be 'low' or 'high', got {level!r}")
        wc, wr, ws = self.OMEGA_C, self.OMEGA_R, self.OMEGA_S
        if field == "vertical":
            args = (self.A_V[level] * wc**2, (wr, wc), 0)
        elif field == "alignment":
            args = (self.A_A[level] * wc**2, (wr, wc), 0)
        else:
            args = (self.A_V[level] / HALF_GAUGE_B_M**2 * wc**2, (wr, wc, ws), 1)
        super().__init__(*args)
        object.__setattr__(self, "field", field)
        object.__setattr__(self, "level", level)
        if field == "cross_level":
            object.__setattr__(self, "unit", "rad^2/(rad/m)")

    def __repr__(self) -> str:
        return f"GermanHighSpeedPSD(field={self.field!r}, level={self.level!r})"


@dataclass(frozen=True)
class PiecewisePowerLawPSD(PowerSpectrum):
    """Piecewise ``S_f(f) = A_k / f^(n_k)`` in mm²/(1/m), returned as S_Ω in m²/(rad/m).

    The form of TB/T 3352-2014. ``S_Ω(Ω) = S_f(Ω/2π) · 10⁻⁶ / (2π)`` (mm² → m², and
    ``S_Ω dΩ = S_f df``). For a cross-level given as a height difference, pass
    ``angle_base_m = 2b`` to obtain the angle spectrum ``S / (2b)²``.

    Parameters
    ----------
    breakpoints : tuple of float, shape (n_pieces - 1,)
        Cyclic spatial frequencies [1/m] where the law changes, ascending.
    coefficients : tuple of float, shape (n_pieces,)
        ``A_k`` [mm²·(1/m)^(n_k − 1)].
    exponents : tuple of float, shape (n_pieces,)
        ``n_k``.
    angle_base_m : float or None
        Divide by ``angle_base_m²`` (height difference → angle); None keeps lengths.
    """

    breakpoints: tuple[float, ...]
    coefficients: tuple[float, ...]
    exponents: tuple[float, ...]
    angle_base_m: float | None = None

    def __post_init__(self) -> None:
        if len(self.coefficients) != len(self.breakpoints) + 1 or len(self.exponents) != len(
            self.coefficients
        ):
            raise ValueError("coefficients and exponents need len(breakpoints) + 1 entries")
        if np.any(np.diff(self.breakpoints) <= 0) or any(b <= 0 for b in self.breakpoints):
            raise ValueError(f"breakpoints must be positive and ascending, got {self.breakpoints}")
        if self.angle_base_m is not None and not self.angle_base_m > 0:
            raise ValueError(f"angle_base_m must be positive, got {self.angle_base_m}")

    def _evaluate(self, omega: NDArray[np.float64]) -> NDArray[np.float64]:
        f = omega / (2.0 * np.pi)
        k = np.searchsorted(np.asarray(self.breakpoints), f, side="right")
        a = np.asarray(self.coefficients)[k]
        n = np.asarray(self.exponents)[k]
        with np.errstate(divide="ignore"):
            s = a / f**n * 1e-6 / (2.0 * np.pi)
        if self.angle_base_m is not None:
            s = s / self.angle_base_m**2
        return s

    def _breakpoints(self) -> tuple[float, ...]:
        return tuple(2.0 * np.pi * b for b in self.breakpoints)


#: Registry: family name -> factory(field, level) -> PowerSpectrum.
PSD_FAMILIES: dict[str, Callable[[str, str], PowerSpectrum]] = {
    "german": lambda field, level: GermanHighSpeedPSD(field, level),
}


def psd_for(family: str, field: str, level: str = "low") -> PowerSpectrum:
    """Spectrum of one field from a registered family.

    Parameters
    ----------
    family : str
        A key of :data:`PSD_FAMILIES` (``"german"``).
    field : {"alignment", "cross_level", "vertical"}
    level : str
        Family-specific quality level (German: ``"low"`` or ``"high"``).

    Returns
    -------
    PowerSpectrum
    """
    try:
        factory = PSD_FAMILIES[family]
    except KeyError:
        raise ValueError(
            f"psd family must be one of {sorted(PSD_FAMILIES)}, got {family!r} "
            "(FRA and TB/T 3352 constants are not shipped: supply them through "
            "RationalPSD / PiecewisePowerLawPSD)"
        ) from None
    return factory(field, level)
