"""The error every layer raises for bad input: the CLI maps it to exit code 2 in one place.

It sits below every subpackage so that the study, the engines, the FMU checks and the result
files raise the same type without importing each other.
"""

from __future__ import annotations

__all__ = ["StudyError"]


class StudyError(ValueError):
    """A setting is invalid.

    Parameters
    ----------
    setting : str
        A study setting by its dotted name (``"train.speed_kmh"``) or a library parameter by
        its name (``"points"``, ``"out"``), never a command-line flag: the CLI translates
        parameter names to its flags in one place (:func:`orchestrator.cli.main.as_flags`).
    message : str
        What is wrong; other parameters it mentions are written in backticks (```overwrite```),
        so that the CLI can name their flags too.
    """

    def __init__(self, setting: str, message: str):
        super().__init__(f"{setting} {message}")
        self.setting = setting
        self.message = message
