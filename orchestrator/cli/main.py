"""The ``trainbridge`` command line.

Subcommands are registered by modules listed in :data:`COMMAND_MODULES`; each module has a
``register(subparsers)`` function that adds its subcommands and sets ``func`` on them, a callable
``func(args) -> int`` (a thin layer over a library function). Add a subcommand group by writing a
module with ``register`` and appending its name here.

Exit codes: 0 success; 2 bad input (:class:`~orchestrator.config.study.StudyError` and other input
errors: the message names the setting); 1 a failure during the run.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
from collections.abc import Mapping, Sequence

from ..config.study import REPRESENTATIONS, load_study

from ..errors import StudyError

__all__ = ["main", "build_parser", "COMMAND_MODULES", "add_study_arguments", "study_from_args",
           "InputError"]

#: Modules that register subcommands (in ``--help`` order).
COMMAND_MODULES: list[str] = ["orchestrator.cli.core", "orchestrator.cli.stochastic",
                              "orchestrator.cli.sweep", "orchestrator.cli.export",
                              "orchestrator.cli.tails"]

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class InputError(ValueError):
    """Bad command-line input other than a study setting (exit code 2)."""


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Examples kept as written; each default shown once: appended only when the help text
    does not state it already and there is one (not ``None``, not a switch's ``False``)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or action.default in (None, False, argparse.SUPPRESS) \
                or action.option_strings == [] or isinstance(action, argparse._VersionAction):
            return text
        return super()._get_help_string(action)


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("trainbridge")
    except metadata.PackageNotFoundError:
        return "unknown"


def add_study_arguments(parser: argparse.ArgumentParser) -> None:
    """``--config`` and the logging switch, shared by every study-driven subcommand."""
    parser.add_argument("--config", metavar="STUDY.toml",
                        help="study file (only the keys it changes); default: the paper's case")
    parser.add_argument("--representation", choices=list(REPRESENTATIONS), default=None,
                        help="irregularity representation ([track] representation): "
                             "random-function (default; exact second moments on its Θ points) "
                             "or shf (the paper's stochastic harmonic functions, GP points)")


def study_from_args(args: argparse.Namespace, overrides: dict | None = None):
    """Load the study of ``--config`` with flag overrides (dotted keys, ``None`` = not given)."""
    overrides = dict(overrides or {})
    overrides.setdefault("track.representation", getattr(args, "representation", None))
    return load_study(getattr(args, "config", None), overrides)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="trainbridge",
        description="Random vibration of high-speed trains on bridges: vehicle and bridge FMUs, "
                    "a co-simulation master and the probability density evolution method.",
        epilog="Example:\n  trainbridge run --speed 300 --out run.h5 --plot figs/\n"
               "Every subcommand has --help with an example.",
        formatter_class=_Formatter)
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    parser.add_argument("--version", action="version", version=f"trainbridge {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _flag_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Parameter name → flag, read from the parser itself (``fmu_dir`` → ``--fmu-dir``): every
    option's ``dest`` in every subcommand, with its long option string."""
    flags: dict[str, str] = {}
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.option_strings:
                flags.setdefault(action.dest, max(action.option_strings, key=len))
    return flags


def as_flags(exc: StudyError, flags: Mapping[str, str]) -> str:
    """The message of ``exc`` for a command-line user: the library names parameters (the
    setting, and other parameters in backticks, e.g. ``pass `overwrite```), the command line
    names the flags that set them (``--overwrite``). Study settings (``train.speed_kmh``) are
    kept: they are the study file's keys."""
    return f"{flags.get(exc.setting, exc.setting)} {_with_flags(exc.message, flags)}"


def _with_flags(text: str, flags: Mapping[str, str]) -> str:
    """``text`` with every backticked parameter name that is a flag's replaced by the flag."""
    return re.sub(r"`(\w+)`", lambda m: flags.get(m.group(1), m.group(0)), text)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (``sys.exit(main())``)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: 0 for --help, 2 for bad usage
        return int(exc.code or 0)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except StudyError as exc:
        print(f"trainbridge {args.command}: error: {as_flags(exc, _flag_names(parser))}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except InputError as exc:  # may wrap a library message that names parameters
        print(f"trainbridge {args.command}: error: {_with_flags(str(exc), _flag_names(parser))}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"trainbridge {args.command}: interrupted", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as exc:  # a failure during the run: report it, exit 1
        logging.getLogger("trainbridge").debug("failure", exc_info=True)
        print(f"trainbridge {args.command}: failed: {type(exc).__name__}: {exc}",
              file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
