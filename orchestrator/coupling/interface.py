"""The wheel–rail interface: contact positions, rail irregularity, what each side is handed.

Everything that depends only on the train's position is computed once per run, before the first
step: the contact positions of every step and, for every contact and step, the irregularity ``r``,
``v r'`` and ``v² r''`` (one ``evaluate(x)`` on the ``(n_instants, n_contacts)`` position array).

Signs (docs/design.md): the wheelset follows the rail, ``u_w = u_deck + r``,
``u̇_w = u̇_deck + v r'``, ``ü_w = ü_deck + v² r''`` (deck rates at the contact point, no convective
terms). The bridge carries the wheelset mass ``m`` and roll inertia ``J`` itself, so besides the
vehicle's ``Fy_s, Mx_s, Fz_s`` it receives only the irregularity part of the wheelset inertia::

    Fy = Fy_s − m v² r_y'',   Mx = Mx_s − J v² r_θ'',   Fz = Fz_s + m v² r_z''

Array layouts used by the co-simulation (rows are the fields y, θ, z):

* motion ``(9, n)``: ``y, θ, z`` displacements, then their rates, then accelerations;
* loads ``(3, n)``: ``Fy, Mx, Fz``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .layout import TimeGrid, TrainLayout

if TYPE_CHECKING:
    from ..config.study import Study
    from track.irregularity import TrackIrregularity

logger = logging.getLogger(__name__)

__all__ = ["WheelRailInterface", "irregularity_model", "irregularity_sample",
           "carried_wheelset_inertia",
           "fixed_frequency_model"]



def carried_wheelset_inertia(study: Study) -> tuple[np.ndarray, np.ndarray]:
    """``(m, J)`` the bridge carries at each contact [kg, kg·m²], shape (n_contacts,) each.

    Under rigid contact the wheelset's mass and roll inertia ride on the deck (Eq. 12a); under
    Hertz contact they are the vehicle's own DOFs, and the bridge carries nothing (the vehicle
    FMU reports 0, and hands the bridge the Hertz forces and the lateral inertia itself).
    """
    cars = study.train.cars
    if study.contact.hertz:
        zero = np.zeros(4 * len(cars))
        return zero, zero.copy()
    return (np.repeat([c["m_w"] for c in cars], 4).astype(float),
            np.repeat([c["J_wx"] for c in cars], 4).astype(float))


def irregularity_model(study: Study):
    """The irregularity model of a study's track settings, or ``None`` for a smooth rail.

    ``[track] representation = "shf"`` gives the paper's SHF model (``n_components`` random
    frequencies per field); ``"random-function"`` the fixed-frequency representation on
    ``wavenumbers`` cells (:class:`track.random_function.RandomFunctionModel`).

    Returns
    -------
    track.irregularity.IrregularityModel or track.random_function.RandomFunctionModel or None
    """
    tk = study.track
    if not tk.fields:
        return None
    from track.irregularity import IrregularityModel

    model = IrregularityModel(
        fields=tk.fields, psd_family=tk.psd_family, psd_level=tk.psd_level,
        band=(tk.wavelength_min, tk.wavelength_max), n_components=tk.n_components,
        partition=tk.partition, placement=tk.placement, c=tk.modulation_c,
        transition_length=tk.transition_length, bridge_length=study.bridge.length)
    model.check_time_step(study.train.speed_m_s, study.run.dt)
    if tk.representation == "random-function":
        from track.random_function import RandomFunctionModel

        model = RandomFunctionModel(model, tk.wavenumbers, tk.wavenumber_spacing)
    if tk.profile:
        from track.profile import read_profile

        return ProfiledModel(model, read_profile(tk.profile))
    return model


class ProfiledModel:
    """A random irregularity model with a measured profile added to every sample.

    A measured defect on a random track: ``sample(θ)`` is the model's sample plus the profile
    (deterministic, unmodulated). Every other attribute is the model's.
    """

    def __init__(self, model, profile):
        self.model = model
        self.profile = profile

    def __getattr__(self, name):
        if name.startswith("__") or name in ("model", "profile"):  # copy and pickle: no recursion
            raise AttributeError(name)
        return getattr(self.model, name)

    def sample(self, point):
        return _SumOfIrregularities(self.model.sample(point), self.profile)


class _SumOfIrregularities:
    """``evaluate`` and ``evaluate_moving`` of two irregularities, summed."""

    def __init__(self, first, second):
        self.parts = (first, second)

    def evaluate(self, x):
        a, b = (p.evaluate(x) for p in self.parts)
        return tuple(u + w for u, w in zip(a, b))

    def evaluate_moving(self, x0, dx, n_instants):
        a, b = (p.evaluate_moving(x0, dx, n_instants) for p in self.parts)
        return tuple(u + w for u, w in zip(a, b))


def fixed_frequency_model(study: Study, n_wavenumbers: int | None = None):
    """The fixed-frequency model of a study (whatever its representation), for PEM.

    Parameters
    ----------
    n_wavenumbers : int, optional
        Default ``[track] wavenumbers``.

    Returns
    -------
    track.random_function.RandomFunctionModel or None
        ``None`` for a smooth rail.
    """
    from track.random_function import RandomFunctionModel

    model = irregularity_model(study)
    if model is None:
        return None
    if isinstance(model, ProfiledModel):  # PEM refuses a profile (pem_refusal); its random part
        model = model.model
    base = getattr(model, "base", model)
    return RandomFunctionModel(base, study.track.wavenumbers if n_wavenumbers is None
                               else int(n_wavenumbers), study.track.wavenumber_spacing)


def irregularity_sample(study: Study, seed: int | None = None,
                        point: np.ndarray | Sequence[float] | None = None
                        ) -> TrackIrregularity | None:
    """One irregularity sample of a study (``None`` for a smooth rail).

    Parameters
    ----------
    study : Study
    seed : int, optional
        Seed of the point drawn uniformly in ``[0, 1)^n_dim``; default ``study.track.seed``.
    point : array_like, shape (n_dim,), optional
        An explicit representative point (overrides ``seed``).

    Returns
    -------
    track.irregularity.TrackIrregularity or track.profile.TrackProfile or None
        The study's measured profile (``track.profile``) if it names one: deterministic, it
        takes the place of a random sample.
    """
    if study.track.profile:
        from track.profile import read_profile

        return read_profile(study.track.profile)
    model = irregularity_model(study)
    if model is None:
        return None
    if point is None:
        rng = np.random.default_rng(study.track.seed if seed is None else seed)
        point = rng.random(model.n_dim)
    return model.sample(point)


class WheelRailInterface:
    """Precomputed interface data of one run.

    Parameters
    ----------
    layout : TrainLayout
    grid : TimeGrid
    irregularity : TrackIrregularity or None
        Anything with ``evaluate(x) -> (r, dr_dx, d2r_dx2)``, each ``(3, *x.shape)``; ``None`` is a
        smooth rail.
    wheelset_mass, wheelset_inertia : ndarray, shape (n_contacts,)
        ``m`` [kg] and ``J`` [kg·m²] of the wheelset on each contact.

    Attributes
    ----------
    positions : ndarray, shape (n_instants, n_contacts)
        Contact positions ``x`` at every ``t_n`` [m].
    motion : ndarray, shape (n_instants, 9, n_contacts) or None
        Irregularity added to the wheelset motion: ``r`` (rows 0–2), ``v r'`` (3–5),
        ``v² r''`` (6–8); ``None`` on a smooth rail.
    loads : ndarray, shape (n_instants, 3, n_contacts) or None
        Irregularity inertia added to the loads handed to the bridge (``Fy, Mx, Fz``).
    """

    def __init__(self, layout: TrainLayout, grid: TimeGrid, irregularity=None,
                 wheelset_mass: np.ndarray | None = None,
                 wheelset_inertia: np.ndarray | None = None):
        self.layout = layout
        self.grid = grid
        self.positions = layout.contact_positions(grid.front_positions)
        self.smooth = irregularity is None
        self.motion = None
        self.loads = None
        if self.smooth:
            return
        n_c = layout.n_contacts
        m = np.broadcast_to(np.asarray(wheelset_mass, dtype=float), (n_c,))
        j = np.broadcast_to(np.asarray(wheelset_inertia, dtype=float), (n_c,))
        if hasattr(irregularity, "evaluate_moving"):
            # the wheelsets move uniformly, x = x0 + n v h: one complex product per field instead
            # of a cosine per (step, contact, component), as in the monolithic engine
            r, r1, r2 = irregularity.evaluate_moving(grid.x_start - layout.contact_offsets,
                                                     grid.speed * grid.h, grid.n_instants)
        else:
            r, r1, r2 = irregularity.evaluate(self.positions)
        expected = (3, *self.positions.shape)
        for name, arr in (("r", r), ("dr_dx", r1), ("d2r_dx2", r2)):
            if np.shape(arr) != expected:
                raise ValueError(f"irregularity.evaluate returned {name} of shape "
                                 f"{np.shape(arr)}, expected {expected}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"irregularity.evaluate returned non-finite {name}")
        v = grid.speed
        motion = np.empty((grid.n_instants, 9, n_c))  # written in place: no temporaries
        motion[:, 0:3] = np.moveaxis(r, 0, 1)
        np.multiply(np.moveaxis(r1, 0, 1), v, out=motion[:, 3:6])
        np.multiply(np.moveaxis(r2, 0, 1), v * v, out=motion[:, 6:9])
        self.motion = motion
        loads = np.empty((grid.n_instants, 3, n_c))
        np.multiply(motion[:, 6], -m, out=loads[:, 0])
        np.multiply(motion[:, 7], -j, out=loads[:, 1])
        np.multiply(motion[:, 8], m, out=loads[:, 2])
        self.loads = loads
        logger.debug("irregularity precomputed for %d steps x %d contacts", grid.n_instants, n_c)
