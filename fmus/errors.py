"""The error a kernel raises for a bad parameter, with the parameter as an attribute.

A caller that maps a kernel's refusal to its own setting names (the study file maps
``k1z`` to ``train.car_types.<type>.k1z``) reads :attr:`ParameterError.parameter`, never the
message. The message stays ``"<parameter> <requirement>"``.
"""

from __future__ import annotations

__all__ = ["ParameterError"]


class ParameterError(ValueError):
    """A kernel parameter is invalid.

    Parameters
    ----------
    parameter : str
        The parameter's name in the kernel (``"k1z"``, ``"n_elements"``).
    requirement : str
        What is wrong, e.g. ``"must be positive, got -3.0 N/m"``.
    """

    def __init__(self, parameter: str, requirement: str):
        super().__init__(f"{parameter} {requirement}")
        self.parameter = parameter
        self.requirement = requirement
