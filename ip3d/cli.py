"""The ``ip3d`` command. Each package registers its own subcommands; this only dispatches."""
from __future__ import annotations

import argparse
import sys

# (module, function adding its subcommands) in data-flow order.
_REGISTRARS = ("fmus.cli", "cosim.cli", "hardware_io.virtual_rig", "hardware_io.bridge")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ip3d", description="3D inverted pendulum: Modelica models, FMUs, co-simulation")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    commands.required = True
    import importlib

    for module in _REGISTRARS:
        importlib.import_module(module).add_commands(commands)
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
