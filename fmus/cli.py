"""``ip3d build``: build the FMUs from the Modelica package."""
from __future__ import annotations

import sys
from pathlib import Path

from ip3d import progress


def add_commands(commands) -> None:
    build = commands.add_parser("build", help="build FMUs from the Modelica package (all, or those named)",
                                description="Compile the Modelica classes listed in modelica/fmus.toml to "
                                            "FMI 2.0 FMUs (Model Exchange and Co-Simulation) in build/fmus/.")
    build.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all in the catalog)")
    build.add_argument("--force", action="store_true", help="rebuild even when nothing changed")
    build.add_argument("--package", type=Path, default=None, metavar="DIR",
                       help="Modelica package directory (default modelica/InvertedPendulum3D)")
    build.add_argument("--out", type=Path, default=None, metavar="DIR", help="output directory (default build/fmus)")
    build.add_argument("--class", dest="model_class", default=None, metavar="Pkg.Model",
                       help="build this class of --package (no catalog entry needed); its experiment "
                            "annotation gives the FMU's DefaultExperiment")
    build.add_argument("--library", dest="libraries", action="append", type=Path, default=[], metavar="DIR",
                       help="a Modelica library the package uses (a folder with package.mo, a .mo file, or a "
                            "folder of libraries such as an MSL checkout); repeatable; the folders of the "
                            "MODELICAPATH variable are searched too")
    build.set_defaults(run=run_build)


def _refusal(args) -> str | None:
    """Why the arguments cannot be built, checked before any work (exit 2), or None."""
    from ip3d.fmus import build

    if args.model_class and args.names:
        return "give either FMU names of the catalog or --class, not both"
    if args.package is not None and not (args.package / "package.mo").is_file():
        return f"--package {args.package}: no package.mo there"
    from ip3d.fmus.libraries import LibraryError, library_roots

    try:
        args.library_roots = library_roots(args.libraries, package_dir=args.package or build.PACKAGE_DIR)
    except LibraryError as error:
        return str(error)
    if args.model_class:
        package = (args.package or build.PACKAGE_DIR).resolve().name
        if args.model_class.split(".")[0] != package:
            return f"--class {args.model_class}: it must start with the package's name {package}"
        return None
    try:
        catalog = build.load_catalog()
    except build.BuildError as error:
        return str(error)
    unknown = [n for n in args.names if n not in catalog]
    if unknown:
        return f"unknown FMU {', '.join(unknown)}; {build.CATALOG} lists {', '.join(catalog)}"
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        return f"--out {args.out}: exists and is not a folder"
    return None


def run_build(args) -> int:
    """Build; 0 when every FMU is built or up to date, 1 when a build failed, 2 for refused arguments."""
    from ip3d.fmus import build
    from ip3d.fmus.frontend import ModelicaError

    problem = _refusal(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    options = {"libraries": getattr(args, "library_roots", [])}
    if args.package:
        options["package_dir"] = args.package
    if args.out:
        options["out_dir"] = args.out
    progress.say("Building FMUs:")
    # the FMUs built are the results (stdout); those up to date one line, each with -v; -q: none
    echo = print if progress.level() >= progress.NORMAL else (lambda line: None)
    try:
        if args.model_class:
            result = build.build_class(args.model_class, force=args.force, echo=echo, **options)
            echo(f"  {result.path}  {'built' if result.rebuilt else 'up to date'}  {result.seconds:.2f} s")
        else:
            build.build_fmus(args.names or None, force=args.force, echo=echo, detail=progress.items(), **options)
    except ModelicaError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except build.BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0
