"""The error every layer raises for bad input: the CLI maps it to exit code 2 in one place.

It sits below every subpackage so that the study, the engines, the FMU checks and the result
files raise the same type without importing each other.
"""

from __future__ import annotations

__all__ = ["StudyError"]


class StudyError(ValueError):
    """A study setting is invalid; ``setting`` is its dotted name (``"train.speed_kmh"``)."""

    def __init__(self, setting: str, message: str):
        super().__init__(f"{setting} {message}")
        self.setting = setting
