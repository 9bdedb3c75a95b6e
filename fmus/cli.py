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
    build.add_argument("--class", dest="model_class", default=None, metavar="Pkg.Model",
                       help="build this class of --package (no catalog entry needed); its experiment "
                            "annotation gives the FMU's DefaultExperiment")
    build.set_defaults(run=run_build)


def run_build(args) -> int:
    from . import build
    from .frontend import ModelicaError

    options = {}
    if args.package:
        options["package_dir"] = args.package
    if args.out:
        options["out_dir"] = args.out
    if args.model_class and args.names:
        print("error: give either FMU names of the catalog or --class, not both", file=sys.stderr)
        return 2
    print("Building FMUs:")
    try:
        if args.model_class:
            result = build.build_class(args.model_class, force=args.force, **options)
            print(f"  {result.path}  {'built' if result.rebuilt else 'up to date'}  {result.seconds:.2f} s")
        else:
            build.build_fmus(args.names or None, force=args.force, **options)
    except ModelicaError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except build.BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0
