"""``ip3d build``: build the FMUs from the Modelica package."""
from __future__ import annotations

import sys
from pathlib import Path

from ip3d import progress


def add_commands(commands) -> None:
    build = commands.add_parser("build", help="build FMUs from the Modelica package (all, or those named)",
                                description="Compile the Modelica classes listed in modelica/fmus.toml to "
                                            "FMI 2.0 FMUs (Model Exchange and Co-Simulation) in build/fmus/.")
    build.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all in the catalog but those built on demand)")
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
    if args.out is not None:
        problem = _output_folder_problem(args.out)
        if problem:
            return f"--out {args.out}: {problem}"
    if args.model_class:
        package_dir = (args.package or build.PACKAGE_DIR).resolve()
        if args.model_class.split(".")[0] != package_dir.name:
            return f"--class {args.model_class}: it must start with the package's name {package_dir.name}"
        return _class_problem(package_dir, args.model_class)
    try:
        catalog = build.load_catalog()
    except build.BuildError as error:
        return str(error)
    unknown = [n for n in args.names if n not in catalog]
    if unknown:
        return f"unknown FMU {', '.join(unknown)}; {build.CATALOG} lists {', '.join(catalog)}"
    return None


def _output_folder_problem(path: Path) -> str | None:
    """Why FMUs cannot be written into the folder ``path`` (made if missing), or None:
    checked before compiling, which takes minutes."""
    import os

    if path.exists() and not path.is_dir():
        return "exists and is not a folder"
    existing = path
    while not existing.exists():  # the folder is made at the end: its nearest existing parent must let it
        existing = existing.parent
    if not existing.is_dir():
        return f"{existing} is not a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable"
    return None


def _class_problem(package_dir: Path, model_class: str) -> str | None:
    """Why ``--class`` cannot be built, before any work, or None: a name that is a package,
    not a model, or a class file without the ``within`` clause naming its package."""
    import re

    parts = model_class.split(".")
    folder = package_dir.joinpath(*parts[1:])
    if (folder / "package.mo").is_file():
        return (f"--class {model_class} names a package ({folder / 'package.mo'}), not a model: give one of its "
                "classes, e.g. --class " + model_class + ".<Model>")
    file = folder.with_suffix(".mo") if len(parts) > 1 else None
    if file is None or not file.is_file():
        return None  # a class inside a package.mo: the front end checks it
    text = file.read_text(encoding="utf-8", errors="replace")
    # the first thing after comments must be `within <the enclosing package>;`
    code = re.sub(r"//[^\n]*|/\*.*?\*/", " ", text, flags=re.S).lstrip()
    enclosing = ".".join(parts[:-1])
    match = re.match(r"within\s+([\w.]*)\s*;", code)
    if match is None:
        return (f"{file}:1: no 'within {enclosing};' clause: a class file in a package's folder starts with it "
                f"(--class {model_class})")
    if match.group(1) != enclosing:
        return f"{file}:1: 'within {match.group(1)};' but the file is in {enclosing} (--class {model_class})"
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
