"""The ``ip3d`` command. Each package registers its own subcommands; this only dispatches.

The convention every subcommand follows (tests/test_cli_convention.py checks it):
exit 0 on success, 1 when a run or build failed, 2 when the input was refused before any
work (argparse's own usage errors included), 130 on Ctrl-C; messages on stderr as
``error: ...`` (never a traceback), results on stdout; every option has a help text, to
which the default is added when the text does not give it.
"""
from __future__ import annotations

import argparse
import os
import sys

from ip3d import __version__, progress

# (module, function adding its subcommands) in data-flow order.
_REGISTRARS = ("ip3d.fmus.cli", "ip3d.cosim.cli", "ip3d.hardware_io.cli")

# Set to see the traceback of an unexpected error (a bug) instead of its one-line message.
TRACEBACK_VARIABLE = "IP3D_TRACEBACK"


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, adding ``(default: X)`` to an option's help that does not say it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text.lower() or "%(default)" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            default = action.default
            if isinstance(default, list):
                if not default:
                    return text
                default = ",".join(map(str, default))
            return f"{text} (default: {str(default).replace('%', '%%')})"
        return text


class Parser(argparse.ArgumentParser):
    """The parser of ``ip3d`` and its subcommands: the common formatter."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def make_parser() -> argparse.ArgumentParser:
    """The whole command line: ``ip3d`` and every package's subcommands."""
    import importlib

    parser = Parser(prog="ip3d", description="3D inverted pendulum: Modelica models, FMUs, co-simulation, "
                                             "the bridge to the rig")
    parser.add_argument("--version", action="version", version=f"ip3d {__version__}",
                        help="print the version and exit")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    commands.required = True
    for module in _REGISTRARS:
        importlib.import_module(module).add_commands(commands)
    for subcommand in commands.choices.values():  # -q/-v everywhere (rig and bridge have their own, for their logs)
        if "--verbose" not in subcommand._option_string_actions:
            progress.add_options(subcommand)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; its exit status (see the module's docstring)."""
    parser = make_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # argparse would say it with the top level's usage: say it with the subcommand's
        subcommands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        subcommands.choices[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    progress.set_level(args)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # a bug: said in one line, the traceback on request
        if os.environ.get(TRACEBACK_VARIABLE):
            raise
        print(f"error: ip3d {args.command}: unexpected {type(error).__name__}: {error} (this is a bug; "
              f"{TRACEBACK_VARIABLE}=1 shows where it happened)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
