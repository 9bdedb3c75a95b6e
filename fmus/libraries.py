"""Modelica libraries beside the user's package: ``--library DIR`` and ``MODELICAPATH``.

A library is a directory with a ``package.mo`` (``Modelica``, ``ModelicaServices``) or a
single ``.mo`` file (``Complex.mo``). ``ip3d build --library DIR`` names one, or a folder
holding several (as an OpenModelica ``MODELICAPATH`` entry does: ``.../MSL-4.0.0`` with
``Modelica/``, ``ModelicaServices/`` and ``Complex.mo`` in it); ``MODELICAPATH`` lists such
folders separated by ``:``. The front end gives rumoca every library as a source root;
rumoca resolves the names the model uses (``Modelica.Electrical.Machines...``) in them.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["LibraryError", "library_roots", "library_name", "MODELICAPATH"]

MODELICAPATH = "MODELICAPATH"


class LibraryError(ValueError):
    """A library option or MODELICAPATH entry that is not a Modelica library (names which)."""


def library_name(root: Path) -> str:
    """The top-level name a library root defines (``Modelica``, ``Complex``)."""
    root = Path(root)
    return root.stem if root.is_file() else root.name


def _is_library(path: Path) -> bool:
    return (path.is_dir() and (path / "package.mo").is_file()) or (path.is_file() and path.suffix == ".mo")


def _libraries_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if _is_library(p) and not p.name.startswith("."))


def library_roots(libraries=(), environ=None, package_dir: Path | None = None) -> list[Path]:
    """The library roots of a build: each ``--library`` then each ``MODELICAPATH`` entry.

    Parameters
    ----------
    libraries : iterable of path
        ``--library`` arguments: a library or a folder of libraries.
    environ : mapping, optional
        Where to read ``MODELICAPATH`` (default ``os.environ``).
    package_dir : path, optional
        The package being built: left out of the roots (it is loaded by its own path).

    Raises
    ------
    LibraryError
        For a ``--library`` that is neither, or two libraries of the same name (the first
        one given wins in OpenModelica; here that ambiguity is refused).
    """
    environ = os.environ if environ is None else environ
    found: list[tuple[Path, str]] = []
    for item in libraries:
        path = Path(item).expanduser()
        if _is_library(path):
            found.append((path.resolve(), f"--library {item}"))
        elif path.is_dir() and _libraries_in(path):
            found.extend((p.resolve(), f"--library {item}") for p in _libraries_in(path))
        else:
            raise LibraryError(f"--library {item}: not a Modelica library (a folder with package.mo or a .mo "
                               f"file) nor a folder of libraries")
    for entry in (environ.get(MODELICAPATH) or "").split(os.pathsep):
        if not entry.strip():
            continue
        path = Path(entry).expanduser()
        if _is_library(path):
            found.append((path.resolve(), f"{MODELICAPATH} entry {entry}"))
        elif path.is_dir():
            found.extend((p.resolve(), f"{MODELICAPATH} entry {entry}") for p in _libraries_in(path))
        # a missing MODELICAPATH entry is skipped, as OpenModelica does
    own = Path(package_dir).resolve() if package_dir is not None else None
    roots, names = [], {}
    for path, origin in found:
        if path == own or path in roots:
            continue
        name = library_name(path)
        if own is not None and name == own.name:
            continue  # the package itself, found again on the path
        if name in names:
            raise LibraryError(f"two libraries named {name}: {names[name][0]} ({names[name][1]}) and {path} "
                               f"({origin}); give one")
        names[name] = (path, origin)
        roots.append(path)
    return roots
