"""Natural modes of one rail car on a rigid track (``trainbridge modes``).

Undamped modes of the free DOFs' ``(K, M)`` of :func:`.matrices.vehicle_matrices` with the
wheelsets held (``u_w = 0``), each named by the body and motion that carry most of its kinetic
energy, with a diagonal estimate of its damping ratio. Pure NumPy (the generalized eigenproblem of
:func:`..linalg.eigh_generalized`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..linalg import eigh_generalized
from .matrices import BODY_DOF_NAMES, BODY_NAMES, vehicle_matrices
from .params import VehicleParams

_MOTION_WORDS = {"y": "lateral", "roll": "roll", "yaw": "yaw", "z": "bounce", "pitch": "pitch"}


@dataclass(frozen=True)
class Mode:
    """One natural mode of the car on a rigid track.

    Attributes
    ----------
    frequency_hz : float
        Undamped natural frequency [Hz].
    damping_ratio : float
        Modal damping ratio ``φᵀCφ / (2 ω φᵀMφ)`` (values above 1: the mode is overdamped).
    description : str
        Dominant motion, e.g. ``"body bounce"``, ``"body lateral/roll"``, ``"bogie pitch (in phase)"``.
    shape : ndarray, shape (15,)
        Mode shape, mass-normalised, largest component positive.
    energy_share : ndarray, shape (15,)
        Share of each DOF in the modal kinetic energy (sums to 1).
    """

    frequency_hz: float
    damping_ratio: float
    description: str
    shape: np.ndarray
    energy_share: np.ndarray


def _describe(shape, share):
    """Name a mode by the body and motion types that carry most of its kinetic energy."""
    motions = BODY_DOF_NAMES
    share5 = share.reshape(len(BODY_NAMES), len(motions))
    body_share = share5[0]
    bogie_share = share5[1] + share5[2]
    candidates = [("body", m, body_share[i]) for i, m in enumerate(motions)]
    candidates += [("bogie", m, bogie_share[i]) for i, m in enumerate(motions)]
    candidates.sort(key=lambda t: -t[2])
    who, motion, _ = candidates[0]
    words = [_MOTION_WORDS[motion]]
    second = candidates[1]
    if second[0] == who and second[2] > 0.2:
        words.append(_MOTION_WORDS[second[1]])
    text = f"{who} {'/'.join(words)}"
    if who == "bogie":
        i = motions.index(motion)
        a1, a2 = shape[5 + i], shape[10 + i]
        if min(abs(a1), abs(a2)) > 0.2 * max(abs(a1), abs(a2)):
            text += " (in phase)" if a1 * a2 > 0 else " (anti-phase)"
        else:
            text += " (front)" if abs(a1) > abs(a2) else " (rear)"
    return text


def eigen(params: VehicleParams) -> list[Mode]:
    """Natural frequencies and mode types of the car on a rigid track (``u_w = 0``).

    Parameters
    ----------
    params : VehicleParams

    Returns
    -------
    list of Mode
        15 modes, sorted by frequency.

    Notes
    -----
    Undamped modes of ``(K, M)``; the damping ratio is the diagonal modal estimate (the suspension
    damping is not proportional, so it is an estimate; the bogie bounce modes come out overdamped).
    """
    mats = vehicle_matrices(params)
    w2, phi = eigh_generalized(mats.K, mats.M)
    modes = []
    for i in np.argsort(w2):
        shape = phi[:, i]
        shape = shape * np.sign(shape[np.argmax(np.abs(shape))])
        omega = math.sqrt(max(w2[i], 0.0))
        zeta = float(shape @ mats.C @ shape) / (2.0 * omega) if omega > 0 else math.inf
        energy = np.diag(mats.M) * shape**2
        share = energy / energy.sum()
        modes.append(Mode(omega / (2 * math.pi), zeta, _describe(shape, share), shape, share))
    return modes
