"""Fixed-frequency spectral representation, its random-function points, and pseudo-excitation.

A stationary field with one-sided PSD ``G`` on the band ``[Ω_l, Ω_u]`` is represented on N fixed
wavenumbers (uniform midpoints in Ω, :func:`midpoint_wavenumbers`)::

    r(x) = Σ_k a_k [X_k cos Ω_k x + Y_k sin Ω_k x],   a_k = √(G(Ω_k) ΔΩ_k)

with orthonormal (zero-mean, unit-variance, uncorrelated) coefficients ``X_k, Y_k``; the wheels see
``Φ(x) r(x)`` (the modulation of :class:`track.irregularity.Modulation`). Every second moment of a
linear response is then ``Σ_k a_k² (|y_k^c|² + |y_k^s|²)``, where ``y_k^c`` and ``y_k^s`` are the
responses to the deterministic excitations ``Φ(x) cos Ω_k x`` and ``Φ(x) sin Ω_k x``: that sum is
the pseudo-excitation method (PEM) on the same quadrature (:func:`pseudo_excitation_moments`).

Random functions (Liu, Liu & Peng, Prob. Eng. Mech. 2016). The 2·N_total coefficients of all
active fields are functions of one elementary variable Θ::

    X_k = cas(n_k Θ),  Y_k = cas(−n_k Θ),  cas = cos + sin,

with ``{n_k}`` a permutation of ``1..N_total`` over the indices of *all* fields together (one
fixed, seeded permutation: the fields then share Θ but no two coefficients share a harmonic, so
the fields stay uncorrelated). On M equally spaced Θ_j with probabilities 1/M, the products
``cas(nΘ) cas(±mΘ) = cos((n ∓ m)Θ) ± sin((n ± m)Θ)`` average to ``δ_nm`` whenever no harmonic
``0 < |n ± m| ≤ 2 N_total`` is a multiple of M, i.e. for every ``M ≥ 2 N_total + 1``: the
coefficients are exactly orthonormal on the point set, so the PDEM mean and standard deviation of
a linear response equal the PEM ones to round-off. With ``n_k = k`` the samples are far from
Gaussian (kurtosis ≈ 46 measured on the default study); a random permutation gives kurtosis ≈ 3.

Point layout
------------
A point ``u ∈ (0, 1)^(2 N_total)`` holds, per active field in canonical order (y, θ, z), N
coordinates ``Φ_N(X_k)`` and then N coordinates ``Φ_N(Y_k)``, ``Φ_N`` the standard normal CDF. So
a uniform Monte Carlo point is the Gaussian Monte Carlo of the same representation (the natural
reference for the distribution of the maximum), and :meth:`RandomFunctionModel.theta_points`
gives the random-function points in the same coordinates.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr, ndtri

from .irregularity import HarmonicIrregularity, IrregularityModel, TrackIrregularity
from .psd import FIELDS

logger = logging.getLogger(__name__)

__all__ = [
    "midpoint_wavenumbers",
    "cas",
    "RandomFunctionModel",
    "theta_grid",
    "pseudo_excitation_moments",
    "PERMUTATION_SEED",
    "SPACINGS",
]

#: Seed of the fixed permutation ``n_k`` (chosen once, not tuned: any seed gives kurtosis ≈ 3).
PERMUTATION_SEED = 20160


#: Wavenumber spacings of :func:`midpoint_wavenumbers`.
SPACINGS = ("omega", "log", "log-linear")


def midpoint_wavenumbers(band: Sequence[float], n: int,
                         spacing: str = "omega") -> tuple[NDArray, NDArray]:
    """Midpoint quadrature on a band, uniform in Ω or in ln Ω.

    Parameters
    ----------
    band : (float, float)
        ``(omega_min, omega_max)`` [rad/m]; ``omega_min > 0`` for ``"log"``.
    n : int
        Number of wavenumbers, ``n >= 1``.
    spacing : {"omega", "log", "log-linear"}
        ``"omega"``: ``Ω_k = Ω_l + (k − ½) ΔΩ``, ``ΔΩ = (Ω_u − Ω_l)/n`` (the reference rule).
        ``"log"``: cells of equal width in ``ln Ω``. ``"log-linear"``: cells of equal width in
        ``s(Ω) = ln(Ω/Ω_l)`` below ``Ω_c = √(Ω_l Ω_u)`` (the band's geometric centre) and in
        ``s = ln(Ω_c/Ω_l) + (Ω − Ω_c)/Ω_c`` above it: cell widths ∝ Ω at long wavelengths,
        constant at short ones. ``Ω_k`` are the cells' centres in ``s`` and the weights the
        cell widths ``ΔΩ_k`` (they sum to the band). Why: a resonance of damping ratio ζ at
        ``Ω_r`` is about ``2ζΩ_r`` wide, so the car body's, at the long-wavelength end, needs
        cells ∝ Ω; the deck's response to a passing train is broadened by the finite passage
        to a width that does not shrink with Ω, so wide log cells at the short end lose it
        (measured in ``docs/validation.md``).

    Returns
    -------
    omegas, weights : ndarray, shape (n,)
        [rad/m] and [rad/m].
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"the number of wavenumbers must be a positive integer, got {n!r}")
    lo, hi = float(band[0]), float(band[1])
    if not (0.0 <= lo < hi):
        raise ValueError(f"band must be (omega_min, omega_max) with 0 <= min < max, got {band!r}")
    if spacing == "omega":
        d = (hi - lo) / int(n)
        return lo + d * (np.arange(int(n)) + 0.5), np.full(int(n), d)
    if spacing == "log":
        if lo <= 0.0:
            raise ValueError("log spacing needs omega_min > 0")
        edges = np.geomspace(lo, hi, int(n) + 1)
        edges[0], edges[-1] = lo, hi
        return np.sqrt(edges[:-1] * edges[1:]), np.diff(edges)
    if spacing == "log-linear":
        if lo <= 0.0:
            raise ValueError("log-linear spacing needs omega_min > 0")
        oc = np.sqrt(lo * hi)
        s_c = np.log(oc / lo)

        def omega_of(s):
            return np.where(s <= s_c, lo * np.exp(np.minimum(s, s_c)), oc + oc * (s - s_c))

        s_edges = np.linspace(0.0, s_c + (hi - oc) / oc, int(n) + 1)
        edges = omega_of(s_edges)
        edges[0], edges[-1] = lo, hi
        return omega_of(0.5 * (s_edges[:-1] + s_edges[1:])), np.diff(edges)
    raise ValueError(f"spacing must be one of {SPACINGS}, got {spacing!r}")


def cas(x: ArrayLike) -> NDArray:
    """Hartley's ``cas x = cos x + sin x``."""
    x = np.asarray(x, dtype=float)
    return np.cos(x) + np.sin(x)


def theta_grid(m: int) -> NDArray:
    """M equally spaced values of Θ on ``(−π, π)``: ``Θ_j = −π + (j − ½) 2π/M``, shape (m,)."""
    if isinstance(m, bool) or int(m) != m or m < 1:
        raise ValueError(f"the number of points must be a positive integer, got {m!r}")
    return -np.pi + (np.arange(int(m)) + 0.5) * (2.0 * np.pi / int(m))


class RandomFunctionModel:
    """Fixed-frequency representation of the active fields, with random-function points.

    Parameters
    ----------
    base : IrregularityModel
        Supplies the fields, PSDs, band, modulation and time-step check (its SHF settings
        ``n_components``, ``partition`` and ``placement`` are not used).
    n_wavenumbers : int
        N fixed wavenumbers per field.
    spacing : {"omega", "log"}
        The quadrature of :func:`midpoint_wavenumbers`.
    permutation_seed : int
        Seed of the permutation ``n_k`` of ``1..N_total``.

    Attributes
    ----------
    n_dim : int
        ``2 · N · n_fields``.
    omegas, weights : ndarray, shape (N,)
        The quadrature (the same for every field) [rad/m].
    amplitudes : ndarray, shape (n_fields, N)
        ``a_k = √(G_f(Ω_k) ΔΩ)`` per active field.
    harmonics : ndarray of int, shape (n_fields, N)
        ``n_k``: a permutation of ``1..N_total``.
    """

    representation = "random-function"

    def __init__(self, base: IrregularityModel, n_wavenumbers: int, spacing: str = "omega",
                 permutation_seed: int = PERMUTATION_SEED) -> None:
        self.base = base
        self.fields = base.fields
        self.modulation = base.modulation
        self.omega_band = base.omega_band
        self.n_wavenumbers = int(n_wavenumbers)
        self.spacing = spacing
        self.omegas, self.weights = midpoint_wavenumbers(base.omega_band, self.n_wavenumbers,
                                                         spacing)
        self.amplitudes = np.stack([np.sqrt(base.psds[f](self.omegas) * self.weights)
                                    for f in self.fields])
        n_total = self.n_wavenumbers * len(self.fields)
        perm = np.random.default_rng(int(permutation_seed)).permutation(n_total) + 1
        self.harmonics = perm.reshape(len(self.fields), self.n_wavenumbers)
        self.n_dim = 2 * n_total

    @property
    def n_total(self) -> int:
        """``N · n_fields``: coefficients pairs over all fields."""
        return self.n_wavenumbers * len(self.fields)

    @property
    def exact_points(self) -> int:
        """Smallest M for which the Θ points reproduce every second moment: ``2 N_total + 1``."""
        return 2 * self.n_total + 1

    def variance(self, field_name: str) -> float:
        """Variance of a field in this representation, ``Σ_k a_k²`` [m² or rad²]."""
        return float(np.sum(self.amplitudes[self.fields.index(field_name)] ** 2))

    def check_time_step(self, speed_m_s: float, h: float) -> None:
        """The base model's check (the band is the same)."""
        self.base.check_time_step(speed_m_s, h)

    # ---------------------------------------------------------------- points and samples

    def coefficients(self, point: ArrayLike) -> tuple[NDArray, NDArray]:
        """``X, Y`` of a point (module docstring layout).

        Parameters
        ----------
        point : array_like, shape (n_dim,)
            Coordinates in ``(0, 1)``.

        Returns
        -------
        X, Y : ndarray, shape (n_fields, N)
        """
        u = np.asarray(point, dtype=float)
        if u.shape != (self.n_dim,):
            raise ValueError(f"point must have shape ({self.n_dim},), got {u.shape}")
        if np.any(u <= 0) or np.any(u >= 1) or not np.all(np.isfinite(u)):
            raise ValueError("point coordinates must lie in the open interval (0, 1)")
        z = ndtri(u).reshape(len(self.fields), 2, self.n_wavenumbers)
        return z[:, 0], z[:, 1]

    def sample(self, point: ArrayLike) -> HarmonicIrregularity:
        """The modulated sample of a point.

        ``a (X cos Ωx + Y sin Ωx) = a R cos(Ωx − ψ)`` with ``R = √(X² + Y²)``, ``ψ = atan2(Y, X)``,
        so the sample is a :class:`HarmonicIrregularity` (the same evaluation code as the SHF).

        Parameters
        ----------
        point : array_like, shape (n_dim,)

        Returns
        -------
        HarmonicIrregularity
        """
        x, y = self.coefficients(point)
        return self._harmonic(x, y)

    def _harmonic(self, x: NDArray, y: NDArray) -> HarmonicIrregularity:
        n = self.n_wavenumbers
        amp, om, ph = np.zeros((3, n)), np.zeros((3, n)), np.zeros((3, n))
        for i, f in enumerate(self.fields):
            row = FIELDS.index(f)
            amp[row] = self.amplitudes[i] * np.hypot(x[i], y[i])
            om[row] = self.omegas
            ph[row] = -np.arctan2(y[i], x[i])
        return HarmonicIrregularity(amp, om, ph, modulation=self.modulation)

    def theta_coefficients(self, m: int) -> tuple[NDArray, NDArray]:
        """``X_k(Θ_j) = cas(n_k Θ_j)``, ``Y_k(Θ_j) = cas(−n_k Θ_j)`` on :func:`theta_grid`.

        Returns
        -------
        X, Y : ndarray, shape (m, n_fields, N)
        """
        theta = theta_grid(m)[:, None, None]
        return cas(self.harmonics * theta), cas(-self.harmonics * theta)

    def theta_points(self, m: int | None = None) -> tuple[NDArray, NDArray]:
        """The random-function representative points, in this model's coordinates.

        Parameters
        ----------
        m : int, optional
            Number of points; default :attr:`exact_points`. Fewer than ``2 N_total + 1`` points
            do not reproduce the second moments (a warning is logged).

        Returns
        -------
        points : ndarray, shape (m, n_dim)
            ``Φ_N(X), Φ_N(Y)`` per field (module docstring).
        probabilities : ndarray, shape (m,)
            ``1/M`` each.
        """
        m = self.exact_points if m is None else int(m)
        if m < self.exact_points:
            logger.warning("%d random-function points < 2 N_total + 1 = %d: second moments are "
                           "not reproduced exactly", m, self.exact_points)
        x, y = self.theta_coefficients(m)
        pts = np.concatenate([x[:, :, None, :], y[:, :, None, :]], axis=2).reshape(m, -1)
        return ndtr(pts), np.full(m, 1.0 / m)

    def superpose(self, mean: NDArray, basis: NDArray, x: NDArray, y: NDArray) -> NDArray:
        """Samples of a model linear in the irregularity from its pseudo-excitation responses.

        Parameters
        ----------
        mean : ndarray, shape (n_steps,)
            Smooth-rail response ``y₀``.
        basis : ndarray, shape (2 N_total, n_steps)
            Responses ``y − y₀`` to :meth:`pseudo_excitations`, in their order.
        x, y : ndarray, shape (n_samples, n_fields, N)
            Coefficients ``X_k, Y_k``.

        Returns
        -------
        ndarray, shape (n_samples, n_steps)
            ``y₀ + Σ_k (X_k y^c_k + Y_k y^s_k)``.
        """
        c = np.stack([x, y], axis=-1).reshape(x.shape[0], -1)  # (field, k, cos|sin) order
        return mean + c @ basis

    # ---------------------------------------------------------------- pseudo-excitations

    def pseudo_excitations(self) -> list[tuple[int, int, HarmonicIrregularity]]:
        """The unit-coefficient excitations ``Φ(x) a_k cos Ω_k x`` and ``Φ(x) a_k sin Ω_k x``.

        Returns
        -------
        list of (field_index, k, HarmonicIrregularity)
            2 · N_total entries, cosine then sine for each (field, k).
        """
        out = []
        for i, f in enumerate(self.fields):
            row = FIELDS.index(f)
            for k in range(self.n_wavenumbers):
                for phase in (0.0, -0.5 * np.pi):  # cos(Ωx − π/2) = sin Ωx
                    amp, om, ph = np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1))
                    amp[row, 0] = self.amplitudes[i, k]
                    om[row, 0], ph[row, 0] = self.omegas[k], phase
                    irr = HarmonicIrregularity(amp, om, ph, modulation=self.modulation)
                    out.append((i, k, irr))
        return out


RunBatch = Callable[[Sequence[TrackIrregularity | None]], Mapping[str, NDArray]]


def pseudo_excitation_moments(run_batch: RunBatch, model: RandomFunctionModel,
                              batch_size: int = 400, progress: Callable[[int], None] | None = None,
                              linearity_rtol: float = 1e-7, basis: dict | None = None
                              ) -> tuple[dict[str, NDArray], dict[str, NDArray]]:
    """Exact mean and per-field variance of a model linear in the irregularity (PEM).

    The pseudo-excitation ``Φ(x) a_k e^{iΩ_k x}`` is run as its real and imaginary parts, the
    excitations ``Φ a_k cos Ω_k x`` and ``Φ a_k sin Ω_k x``, as two real columns of one batch,
    together with the smooth rail. The model is real (its engine, and anything downstream,
    stays real arithmetic, with no second code path); the smooth-rail run ``y₀`` (gravity, the
    moving loads) is subtracted from every column, which for a model linear in ``r`` leaves the
    pure response: ``|ỹ_k|² = (y_k^c − y₀)² + (y_k^s − y₀)²``. The subtraction costs a relative
    round-off of about ``10⁻¹⁶ max|y₀| / max|ỹ_k|``, far below any quadrature error.

    One extra column checks linearity where it matters, in the model itself: the excitation
    ``cos Ω_1 x + sin Ω_N x`` (first and last wavenumber of the first field) must respond with the
    sum of the two separate responses (checked after the run, which it lengthens by one column).

    Parameters
    ----------
    run_batch : callable
        ``run_batch(irregularities) -> {channel: ndarray (n, n_steps)}``; ``None`` is the smooth
        rail.
    model : RandomFunctionModel
        The quadrature and the modulation.
    batch_size : int
        Columns per call of ``run_batch``.
    progress : callable, optional
        ``progress(n_columns_done)``.
    linearity_rtol : float
        Largest superposition defect, relative to the channel's peak response.
    basis : dict, optional
        If given, filled with ``{channel: ndarray (2 N_total, n_steps)}``, the responses
        ``y − y₀`` to the excitations of :meth:`RandomFunctionModel.pseudo_excitations` in their
        order: any sample of the representation is then ``y₀ + c @ basis``
        (:meth:`RandomFunctionModel.superpose`).

    Returns
    -------
    mean : dict of str to ndarray, shape (n_steps,)
        The smooth-rail response.
    variance : dict of str to ndarray, shape (n_fields, n_steps)
        ``Σ_k (y_k^c − y₀)² + (y_k^s − y₀)²`` per active field; fields are independent, so the
        total variance is the sum over the first axis.

    Raises
    ------
    ValueError
        When the superposition check fails (the model is not linear in the irregularity, and
        the PEM moments would not be exact).
    """
    excitations = model.pseudo_excitations()
    first, last = excitations[0][2], excitations[2 * model.n_wavenumbers - 1][2]
    probe = HarmonicIrregularity(np.concatenate([first.amplitudes, last.amplitudes], axis=1),
                                 np.concatenate([first.omegas, last.omegas], axis=1),
                                 np.concatenate([first.phases, last.phases], axis=1),
                                 modulation=model.modulation)
    columns = [None, probe] + [irr for _, _, irr in excitations]
    field_of = np.array([-1, -1] + [i for i, _, _ in excitations])
    i_last = 2 + 2 * model.n_wavenumbers - 1
    n_fields = len(model.fields)
    mean: dict[str, NDArray] = {}
    variance: dict[str, NDArray] = {}
    kept: dict[str, dict[int, NDArray]] = {}
    batch_size = max(3, int(batch_size))
    for start in range(0, len(columns), batch_size):
        res = run_batch(columns[start:start + batch_size])
        for name, values in res.items():
            if start == 0:
                mean[name] = values[0].copy()
                variance[name] = np.zeros((n_fields, values.shape[1]))
                kept[name] = {}
            for j in (1, 2, i_last):
                if start <= j < start + values.shape[0]:
                    kept[name][j] = values[j - start] - mean[name]
            if basis is not None:
                if start == 0:
                    basis[name] = np.empty((len(columns) - 2, values.shape[1]))
                lo = max(start, 2)
                basis[name][lo - 2:start + values.shape[0] - 2] = values[lo - start:] - mean[name]
            sq = (values - mean[name]) ** 2
            fields = field_of[start:start + values.shape[0]]
            for i in range(n_fields):
                variance[name][i] += sq[fields == i].sum(axis=0)
        if progress is not None:
            progress(min(start + batch_size, len(columns)))
    for name, parts in kept.items():
        defect = np.max(np.abs(parts[1] - parts[2] - parts[i_last]))
        scale = max(np.max(np.abs(parts[2])), np.max(np.abs(parts[i_last])))
        if scale > 0 and defect > linearity_rtol * scale:
            raise ValueError(
                f"the model is not linear in the irregularity: channel {name} violates "
                f"superposition by {defect / scale:.2e} of its response (> {linearity_rtol:g}), "
                "so pseudo-excitation moments would not be exact")
    return mean, variance
