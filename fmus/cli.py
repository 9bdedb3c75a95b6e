"""``ip3d build``: build the FMUs from the Modelica package."""
from __future__ import annotations

import sys
from pathlib import Path


def add_commands(commands) -> None:
    build = commands.add_parser("build", help="build FMUs from the Modelica package (all, or those named)",
                                description="Compile the Modelica classes listed in modelica/fmus.toml to "
                                            "FMI 2.0 FMUs (Model Exchange and Co-Simulation) in build/fmus/.")
    build.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all in the catalog)")
    build.add_argument("--force", action="store_true", help="rebuild even when nothing changed")
    build.add_argument("--package", type=Path, default=None, help="Modelica package directory")
    build.add_argument("--out", type=Path, default=None, help="output directory (default build/fmus)")
    build.set_defaults(run=run_build)


def run_build(args) -> int:
    from . import build
    from .frontend import ModelicaError

    options = {}
    if args.package:
        options["package_dir"] = args.package
    if args.out:
        options["out_dir"] = args.out
    print("Building FMUs:")
    try:
        build.build_fmus(args.names or None, force=args.force, **options)
    except ModelicaError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except build.BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0
