"""Output files that are written whole or not at all, and checked before the work.

A command that makes files checks each output with :func:`check_output` before it starts
(so that an unwritable ``--overlay`` is refused before ``calibration.json`` is written),
then writes each through :func:`atomic_write`: into a temporary file beside the output,
renamed over it only when complete. An interrupted or failed write leaves the previous
file (if any) as it was and no partial file behind.
"""
from __future__ import annotations

import os
import tomllib
from contextlib import contextmanager
from pathlib import Path

__all__ = ["OutputError", "atomic_write", "check_output", "read_toml", "same_file"]


class OutputError(Exception):
    """An output file that cannot be written (names the file, what it is and why)."""


def _partial(path: Path) -> Path:
    """The temporary file beside ``path``: in the same directory, so that the rename is
    atomic; hidden and named by the process so that two writers do not collide."""
    return path.with_name(f".{path.name}.{os.getpid()}.partial")


def _reserve(path, what: str) -> Path:
    """Create the temporary file of ``path`` (empty) and return it; refuse a path that is
    a directory or whose directory is missing or not writable."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a directory; give a file name for the {what}")
    parent = path.parent
    if not parent.exists():
        raise OutputError(f"{path}: cannot write the {what}: directory {parent} does not exist")
    if not parent.is_dir():
        raise OutputError(f"{path}: cannot write the {what}: {parent} is not a directory")
    partial = _partial(path)
    try:
        partial.open("wb").close()
    except OSError as error:
        raise OutputError(f"{path}: cannot write the {what} in {parent} ({error.strerror or error})") from None
    return partial


def check_output(path, what: str, suffix: str | None = None) -> Path:
    """Refuse (:class:`OutputError`) an output that could not be written, before the work
    that makes it: the temporary file it would be written through is created and removed.
    With ``suffix`` (e.g. ``".png"``, the format written), a file name not ending with it is
    refused too, rather than a PNG written under another format's name."""
    path = Path(path)
    if suffix is not None and path.suffix.lower() != suffix and not path.is_dir():
        raise OutputError(f"{path}: the {what} is written as {suffix[1:].upper()}: give a file name ending with {suffix}")
    _reserve(path, what).unlink()
    return path


@contextmanager
def atomic_write(path, what: str):
    """Context manager giving the temporary path to write ``path``'s content to; on leaving
    it without an error the temporary file replaces ``path``, otherwise it is removed.

    Parameters
    ----------
    path : path
        The output file.
    what : str
        What the file is, for the error messages ("calibration", "overlay", ...).

    Raises
    ------
    OutputError
        The file cannot be created, or writing it failed with an ``OSError`` (disk full...).
    """
    path = Path(path)
    partial = _reserve(path, what)
    try:
        yield partial
        os.replace(partial, path)
    except OSError as error:
        partial.unlink(missing_ok=True)
        raise OutputError(f"{path}: cannot write the {what} ({error.strerror or error})") from None
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name the same file (existing or not), so that an output
    is never written over an input."""
    a, b = Path(a), Path(b)
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def read_toml(path: Path, error: type[Exception]) -> tuple[str, dict]:
    """The text of the TOML file ``path`` and its tables; raises ``error`` (a message naming the
    file and what is wrong) when it cannot be read, is not UTF-8 or is not TOML."""
    try:
        text = Path(path).read_text(encoding="utf-8")
        return text, tomllib.loads(text)
    except OSError as failure:
        raise error(f"{path}: {failure.strerror or failure}") from None
    except UnicodeDecodeError as failure:
        raise error(f"{path}: not UTF-8 text (byte at offset {failure.start})") from None
    except tomllib.TOMLDecodeError as failure:
        raise error(f"{path}: {failure}") from None
