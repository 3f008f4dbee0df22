"""The track as a random field: irregularity spectra (:mod:`track.psd`), the SHF samples of the
irregularity fields and their modulation at the bridge ends (:mod:`track.irregularity`), and the
fixed-frequency random-function representation with its points and the pseudo-excitation
moments (:mod:`track.random_function`), and measured track geometry (:mod:`track.profile`).
Track physics on NumPy and SciPy: it imports neither
the orchestrator nor the PDEM library (a model built here maps a point to a sample; PDEM only
sees the point).
"""

from .irregularity import (
    IrregularityModel,
    IrregularitySettings,
    Modulation,
    SmoothRail,
    TrackIrregularity,
)
from .psd import GermanHighSpeedPSD, PiecewisePowerLawPSD, RationalPSD, psd_for

__all__ = [
    "GermanHighSpeedPSD",
    "IrregularityModel",
    "IrregularitySettings",
    "Modulation",
    "PiecewisePowerLawPSD",
    "RationalPSD",
    "SmoothRail",
    "TrackIrregularity",
    "psd_for",
]
