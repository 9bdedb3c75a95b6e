"""Progress messages of the batch subcommands (``build``, ``simulate``, ``sweep``, ``design``, ...).

Progress goes to standard error (standard output holds the results), at the level that
``-q``/``-v`` ask for; every subcommand has both (ip3d/cli.py adds them where a subcommand
does not define its own, as ``rig`` and ``bridge`` do for their logs):

- default: what was done (an FMU built, a file written), the stages, and one line for
  what was already up to date (``11 FMUs up to date``) rather than a line each;
- ``-v``: also a line for every item up to date or repeated (each FMU, each system);
- ``-q``: no progress at all, only errors and warnings (stderr) and results (stdout).
"""
from __future__ import annotations

import sys

__all__ = ["QUIET", "NORMAL", "VERBOSE", "add_options", "set_level", "level", "say", "items"]

QUIET, NORMAL, VERBOSE = 0, 1, 2
_level = NORMAL


def add_options(parser, verbose_help: str = "also list every item that was up to date; default: what was done, "
                                            "one line for the rest",
                quiet_help: str = "no progress messages, only errors, warnings and results; default: what was done"
                ) -> None:
    """``-v/--verbose`` and ``-q/--quiet`` on a subcommand's parser (mutually exclusive); the
    help texts say what each changes for that command."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="store_true", help=verbose_help)
    group.add_argument("-q", "--quiet", action="store_true", help=quiet_help)


def set_level(args_or_level) -> None:
    """The level from parsed arguments (their ``verbose``/``quiet``) or a level constant."""
    global _level
    if isinstance(args_or_level, int):
        _level = args_or_level
    else:
        _level = VERBOSE if getattr(args_or_level, "verbose", False) else (
            QUIET if getattr(args_or_level, "quiet", False) else NORMAL)


def level() -> int:
    return _level


def say(line: str) -> None:
    """A progress line (default and ``-v``)."""
    if _level >= NORMAL:
        print(line, file=sys.stderr)


def _nothing(line: str) -> None:
    pass


def items():
    """The ``detail`` argument of the functions that report many items (``ip3d.fmus.build.build_fmus``,
    ``ip3d.cosim.ssp.build_systems``): None with ``-v`` (every item's line, through their ``echo``),
    else a sink, so that they say one line for the items up to date."""
    return None if _level >= VERBOSE else _nothing
