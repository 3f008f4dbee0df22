"""Probability density evolution method: point sets, the generic study driver, streaming
statistics, the GPDEE solver and extreme values. A general library: it takes a model (a point →
histories), points and probabilities, and knows nothing of trains, tracks or FMUs.
"""

from .gpdee import DensityResult, ExtremeValueResult, extreme_value, solve, weighted_kde
from .points import POINT_SETS, point_set

__all__ = [
    "DensityResult",
    "ExtremeValueResult",
    "POINT_SETS",
    "extreme_value",
    "point_set",
    "solve",
    "weighted_kde",
]
