"""Probability density evolution method: irregularity spectra and SHF samples, point sets,
the GPDEE solver and extreme values. A general library: it knows nothing of trains or FMUs.
"""

from .gpdee import DensityResult, ExtremeValueResult, extreme_value, solve, weighted_kde
from .irregularity import (
    IrregularityModel,
    IrregularitySettings,
    Modulation,
    SmoothRail,
    TrackIrregularity,
)
from .points import POINT_SETS, point_set
from .psd import GermanHighSpeedPSD, PiecewisePowerLawPSD, RationalPSD, psd_for

__all__ = [
    "DensityResult",
    "ExtremeValueResult",
    "GermanHighSpeedPSD",
    "IrregularityModel",
    "IrregularitySettings",
    "Modulation",
    "POINT_SETS",
    "PiecewisePowerLawPSD",
    "RationalPSD",
    "SmoothRail",
    "TrackIrregularity",
    "extreme_value",
    "point_set",
    "psd_for",
    "solve",
    "weighted_kde",
]
