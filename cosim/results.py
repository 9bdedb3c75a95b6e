"""Result files: one CSV dialect for ``ip3d simulate``, the references and the bridge log.

The dialect
-----------
``NAME.csv``
    A header line of the column names, exactly the variable names (``time``, ``rig.psi``,
    ``observer.X_hat[1]``), ``time`` first; then one line per sample: numbers only
    (``%.9g`` unless a writer asks for fewer digits; ``nan``, ``inf``, ``-inf`` for the
    non-finite values, never an empty cell), separated by commas, ``\\n`` line ends, no
    quoting. FMPy's ``fmpy.util.read_csv`` and ``pandas.read_csv`` read it as it is, with
    these names and float columns (numpy's ``genfromtxt(names=True)`` would mangle
    ``rig.psi`` into ``rigpsi``: use either of the two). A name with a comma, a quote, a
    line break or white space at either end is refused when writing.
``NAME.units.json``
    Beside it (:func:`units_path`), written before the first row: a JSON object mapping
    every column, in order, to its unit (``""`` for none): ``{"time": "s", "rig.psi":
    "rad", ...}``. A second header row of units would make FMPy's reader fail and pandas
    read every column as text; units inside the names (``rig.psi [rad]``, the old header)
    made the names differ from the variables'.

Rows are written whole (one system call per block of rows), so a crash cannot tear a line
on its own; a last line without its line end (a power cut, a full disk) is dropped when
reading, unless the reader is told a file must be complete (the references).

Older files have a header of ``name [unit]`` cells and no units file; :func:`read_results`
still reads them (their units from the header), so that logs recorded on the rig and runs
kept before stay usable. Nothing writes them any more.
"""
from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["CsvStream", "Table", "ResultsError", "read_results", "write_csv", "units_path", "write_json",
           "json_safe", "UNITS_SUFFIX"]

UNITS_SUFFIX = ".units.json"
MAX_LINE = 1 << 20  # [bytes] a longer line is not a result file's (a row of the bridge log is about 250)
MAX_UNITS_FILE = 1 << 24  # [bytes] a units file is a few kB; a larger one is not one
ROWS_PER_BLOCK = 4096  # rows parsed into floats before they go into an array (bounds the memory)
_FORBIDDEN = re.compile(r'[,"\r\n]')
_LEGACY_CELL = re.compile(r"^(.*\S) \[([^\[\]]*)\]$")  # 'rig.psi [rad]'


class ResultsError(ValueError):
    """A result file that cannot be read (names the file, the line and what is wrong)."""


def units_path(path) -> Path:
    """The units file of the CSV ``path``: ``run.csv`` -> ``run.units.json``."""
    path = Path(path)
    return path.with_name(path.stem + UNITS_SUFFIX)


def _check_names(path: Path, names: list) -> None:
    """Refuse column names the dialect cannot carry (a programming error of the writer)."""
    if not names or names[0] != "time":
        raise ValueError(f"{path}: the first column must be 'time', got {names[:1]}")
    seen = set()
    for name in names:
        if not isinstance(name, str) or not name or name != name.strip() or _FORBIDDEN.search(name):
            raise ValueError(f"{path}: column name {name!r} cannot be written (empty, white space at an end, "
                             "a comma, a quote or a line break)")
        if name in seen:
            raise ValueError(f"{path}: column {name!r} given twice")
        seen.add(name)


class CsvStream:
    """A CSV file written while a run goes on, so that what was computed is on disk even
    if the process dies (the dialect of this module).

    Parameters
    ----------
    path : path
        The file (its folder is created; an existing file and its units file are replaced).
    digits : int
        Significant digits of the values (9 keeps a float32 exactly, 17 a float64).
    flush_every : int
        Rows between writes to the operating system (1: every :meth:`write` goes to disk
        when it returns); :meth:`flush` and :meth:`close` write what is pending.
    """

    def __init__(self, path: Path, digits: int = 9, flush_every: int = 1):
        self.path = Path(path)
        self.units_path = units_path(self.path)
        self.rows = 0
        self.columns: list[str] = []
        self.flush_every = max(1, int(flush_every))
        self._number = f"%.{int(digits)}g"
        self._file = None
        self._pending: list[str] = []
        self._pending_rows = 0
        self._format = ""

    def open(self, names: list[str], units: dict[str, str]) -> None:
        """Create the file with its header line, and its units file (``units``: name ->
        unit; a name without one gets ``""``).

        Raises
        ------
        OSError
            The CSV or its units file cannot be written, or ``path`` is there and is not
            a regular file (a device or a pipe has no place for the units beside it).
        """
        from ip3d.cosim.files import OutputError, atomic_write

        names = list(names)
        _check_names(self.path, names)
        if self.path.exists() and not self.path.is_file():
            raise OSError(f"{self.path} is not a regular file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb", buffering=0)
        self.columns = names
        self._format = ",".join([self._number] * len(names)) + "\n"
        try:  # replaces an older run's units file, which would pose as this one's
            with atomic_write(self.units_path, "units file") as partial:
                partial.write_text(json.dumps({n: str(units.get(n) or "") for n in names}, indent=1) + "\n")
            self._write_all(",".join(names) + "\n")
        except BaseException as error:  # no CSV without its units
            self.discard()
            if isinstance(error, OutputError):
                raise OSError(str(error)) from None
            raise

    def write(self, rows: np.ndarray) -> None:
        """Append rows (an array of shape (n, columns))."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != len(self.columns):
            raise ValueError(f"{self.path}: rows of shape {rows.shape}, expected (n, {len(self.columns)})")
        fmt = self._format
        self._pending.append("".join(fmt % tuple(row) for row in rows.tolist()))
        self._added(len(rows))

    def write_row(self, values) -> None:
        """Append one row: a sequence in column order of floats (NaN or None: ``nan``) and
        integers (written exactly)."""
        if len(values) != len(self.columns):  # a row that does not match would make the file unreadable
            raise ValueError(f"{self.path}: a row of {len(values)} values for {len(self.columns)} columns "
                             f"({', '.join(self.columns)})")
        number, cells = self._number, []
        for name, value in zip(self.columns, values):
            kind = type(value)  # the bridge's types first: this runs every cycle
            if kind is float:
                cells.append(number % value)
            elif kind is int:
                cells.append(str(value))
            elif value is None:
                cells.append("nan")
            elif isinstance(value, np.integer):
                cells.append(str(int(value)))
            elif isinstance(value, (float, bool, np.floating)):
                cells.append(number % value)
            else:
                raise ValueError(f"{self.path}: column {name!r}: {value!r} is not a number")
        self._pending.append(",".join(cells) + "\n")
        self._added(1)

    def _added(self, count: int) -> None:
        self.rows += count
        self._pending_rows += count
        if self._pending_rows >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Write the pending rows to the operating system (survives a crash of this process)."""
        if self._pending and self._file is not None:
            text, self._pending, self._pending_rows = "".join(self._pending), [], 0
            self._write_all(text)

    def _write_all(self, text: str) -> None:
        data = memoryview(text.encode())
        while data:  # one call unless the system writes less (whole lines: a kill cannot tear one)
            data = data[self._file.write(data):]

    def close(self) -> Path:
        if self._file is not None:
            try:
                self.flush()
            finally:
                self._file.close()
                self._file = None
        return self.path

    def discard(self) -> None:
        """Close and remove the file and its units file (a run that produced no row)."""
        self._pending, self._pending_rows = [], 0
        self.close()
        for path in (self.path, self.units_path):
            if path.is_file():  # not what stood in the way (a directory named so)
                path.unlink()


def write_csv(path: Path, columns: dict[str, np.ndarray], units: dict[str, str], digits: int = 9) -> Path:
    """Write ``columns`` (name -> 1-D array, all the same length, ``time`` first) and the
    units file; returns the CSV's path."""
    names = list(columns)
    lengths = {len(columns[n]) for n in names}
    if len(lengths) != 1:
        raise ValueError(f"columns of different lengths: { {n: len(columns[n]) for n in names} }")
    stream = CsvStream(path, digits=digits)
    stream.open(names, units)
    try:
        stream.write(np.column_stack([np.asarray(columns[n], dtype=float) for n in names]))
    finally:
        stream.close()
    return stream.path


@dataclass
class Table:
    """A result file read by :func:`read_results`.

    Attributes
    ----------
    path : Path
    columns : dict
        Name -> float array, in the file's order.
    units : dict
        Name -> unit (``""`` for none).
    lines : ndarray of int
        The file line each row was read from (the header is line 1).
    units_from : str
        Where the units were read, for messages: the units file, or ``FILE: line 1`` for
        an older file with ``name [unit]`` headers.
    """

    path: Path
    columns: dict
    units: dict
    lines: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    units_from: str = ""


def read_results(path, what: str = "a result file", complete: bool = False) -> Table:
    """Read a CSV of this dialect with its units file (or an older one, ``name [unit]``).

    The file is read line by line (an hour's bridge log at 1 kHz is about 1 GB of text).
    Anything that is not such a file (not a regular file, not UTF-8 text, no header, a
    repeated column, no ``time`` column, a malformed line, a cell that is not a number, a
    missing or mismatched units file) is a :class:`ResultsError` naming the file and the
    line (and column). Empty cells (older logs) are NaN. A header-only file gives arrays
    of length 0.

    Parameters
    ----------
    path : path
    what : str
        What the file should be, for the messages ("a bridge log").
    complete : bool
        Refuse a last line without its line end; by default it is dropped as the torn
        line of a crash (its last value may be cut short).
    """
    path = Path(path)
    with _open(path, what) as handle:
        reader = csv.reader(_text_lines(path, handle, what, complete))
        try:
            header = next(reader, None)
            if header is None:
                raise ResultsError(f"{path}: the header has no line end: no complete line, not {what}")
            names, units, units_from = _header(path, header, what)
            blocks, rows, numbers = [], [], []
            number = reader.line_num + 1  # the line a row starts on
            for row in reader:
                if len(row) != len(names):
                    what_is = ("is empty" if not row else
                               f"has {len(row)} field{'s' * (len(row) != 1)}, the header {len(names)}")
                    if reader.line_num > number:
                        what_is += f" (a quoted field runs from there to line {reader.line_num})"
                    raise ResultsError(f"{path}: line {number} {what_is}")
                try:
                    rows.append([float(cell) if cell != "" else math.nan for cell in row])
                except ValueError:
                    raise ResultsError(_not_a_number(path, number, names, row)) from None
                numbers.append(number)
                number = reader.line_num + 1
                if len(rows) == ROWS_PER_BLOCK:
                    blocks.append(np.array(rows, dtype=float))
                    rows = []
        except csv.Error as error:
            raise ResultsError(f"{path}: line {reader.line_num}: {error}, not {what}") from None
    data = np.concatenate([*blocks, np.array(rows, dtype=float).reshape(-1, len(names))])
    return Table(path, {name: data[:, k] for k, name in enumerate(names)}, units, np.array(numbers, dtype=int),
                 units_from)


def _open(path: Path, what: str):
    if path.is_dir():
        raise ResultsError(f"{path}: is a directory, not {what}")
    if path.exists() and not path.is_file():  # a device or a pipe could be endless
        raise ResultsError(f"{path}: not a regular file, not {what}")
    try:
        handle = path.open("rb")
    except FileNotFoundError:
        raise ResultsError(f"{path}: no such file") from None
    except OSError as error:
        raise ResultsError(f"{path}: cannot read it ({error.strerror or error})") from None
    if path.stat().st_size == 0:
        handle.close()
        raise ResultsError(f"{path}: empty file, not {what}")
    return handle


def _text_lines(path: Path, handle, what: str, complete: bool):
    """The file's lines as text, checked (UTF-8, no NUL, not longer than MAX_LINE); a last
    line without its line end is left out (or refused when the file must be complete)."""
    for number, raw in enumerate(iter(lambda: handle.readline(MAX_LINE + 1), b""), start=1):
        if len(raw) > MAX_LINE:
            raise ResultsError(f"{path}: line {number} is longer than {MAX_LINE} bytes, not {what}")
        if not raw.endswith((b"\n", b"\r")):
            if complete and number > 1:
                raise ResultsError(f"{path}: line {number} has no line end: the file was cut short")
            return
        try:
            line = raw.decode("utf-8-sig" if number == 1 else "utf-8")  # a byte order mark: a spreadsheet's export
        except UnicodeDecodeError as error:
            raise ResultsError(f"{path}: line {number} is not UTF-8 text (byte 0x{raw[error.start]:02x}), "
                               f"not {what}") from None
        if "\0" in line:  # the csv module refuses NUL too, without saying where
            raise ResultsError(f"{path}: line {number} holds a NUL byte (binary data), not {what}")
        yield line


def _header(path: Path, header: list, what: str) -> tuple[list, dict, str]:
    """Column names, their units and where the units come from (the units file, or the
    ``name [unit]`` cells of an older header)."""
    if not any(cell.strip() for cell in header):
        raise ResultsError(f"{path}: line 1 is empty: no header, not {what}")
    cells = [cell.strip() for cell in header]
    sidecar = units_path(path)
    legacy = not sidecar.exists() and any(_LEGACY_CELL.match(cell) for cell in cells)
    names, units = [], {}
    for column, cell in enumerate(cells, start=1):
        match = _LEGACY_CELL.match(cell) if legacy else None
        name, unit = (match.group(1), match.group(2)) if match else (cell, "")
        if not name:
            raise ResultsError(f"{path}: line 1, column {column} of the header has no name")
        if name in units:
            raise ResultsError(f"{path}: line 1: column {name!r} appears twice in the header")
        names.append(name)
        units[name] = unit
    if "time" not in names:
        raise ResultsError(f"{path}: line 1: no 'time' column in the header, not {what}")
    if legacy:
        return names, units, f"{path}: line 1"
    return names, _read_units(path, sidecar, names), str(sidecar)


def _read_units(path: Path, sidecar: Path, names: list) -> dict:
    """The units file of ``path``, checked against its header's ``names``."""
    if not sidecar.is_file():
        raise ResultsError(f"{path}: no units file {sidecar} beside it (every CSV is written with one: "
                           "copy both)" if not sidecar.exists() else f"{path}: {sidecar} is not a regular file")
    try:
        if sidecar.stat().st_size > MAX_UNITS_FILE:
            raise ResultsError(f"{sidecar}: larger than {MAX_UNITS_FILE} bytes, not the units file of {path}")
        units = json.loads(sidecar.read_bytes().decode("utf-8"))
    except OSError as error:
        raise ResultsError(f"{sidecar}: cannot read it ({error.strerror or error})") from None
    except UnicodeDecodeError as error:
        raise ResultsError(f"{sidecar}: not UTF-8 text (byte {error.start}), not the units file of {path}") from None
    except json.JSONDecodeError as error:
        raise ResultsError(f"{sidecar}: line {error.lineno}: not JSON ({error.msg}), not the units file of {path}") from None
    if not isinstance(units, dict):
        raise ResultsError(f"{sidecar}: expected a JSON object of column -> unit, got {type(units).__name__}")
    for name, unit in units.items():
        if not isinstance(unit, str):
            raise ResultsError(f"{sidecar}: the unit of {name!r} is {unit!r}, not a string")
    missing = [n for n in names if n not in units]
    if missing:
        raise ResultsError(f"{sidecar}: no unit for the column{'s' * (len(missing) > 1)} "
                           f"{', '.join(map(repr, missing))} of {path}")
    extra = [n for n in units if n not in names]
    if extra:
        raise ResultsError(f"{sidecar}: unit{'s' * (len(extra) > 1)} for {', '.join(map(repr, extra))}, "
                           f"not column{'s' * (len(extra) > 1)} of {path}")
    return {n: units[n] for n in names}


def _not_a_number(path: Path, line: int, names: list, row: list) -> str:
    """The message for the first cell of ``row`` that is not a number (empty cells are NaN)."""
    for name, cell in zip(names, row):
        try:
            float(cell or "nan")
        except ValueError:
            return f"{path}: line {line}, column {name!r}: {cell[:40]!r} is not a number"
    raise AssertionError("called for a row of numbers")


def json_safe(data):
    """``data`` with every non-finite float (NaN, inf) replaced by None (JSON ``null``)."""
    if isinstance(data, dict):
        return {k: json_safe(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_safe(v) for v in data]
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


def write_json(path: Path, data: dict) -> Path:
    """Write ``data`` as strict JSON (NaN and inf become ``null``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")
    return path
