"""The bridge's cycle log: one CSV row per control cycle, streamed to disk.

Rows are written through a line-buffered file and flushed every ``flush_every`` cycles
(default 10, i.e. 10 ms at 1 kHz), so a crash loses at most the last few cycles; a
torn last line is skipped when reading. The header gives each column's unit.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

__all__ = ["CycleLog", "LogData", "LogError", "read_log", "require"]


class LogError(ValueError):
    """A log file that cannot be read (names the file and what is wrong)."""


class CycleLog:
    """CSV writer of cycle records with fixed columns.

    Parameters
    ----------
    path : path
    columns : dict
        Column name -> unit, in order.
    flush_every : int
        Cycles between flushes to the operating system.
    """

    def __init__(self, path: Path, columns: dict, flush_every: int = 10):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        self._file = open(self.path, "w", buffering=1 << 16, newline="")
        self._writer = csv.writer(self._file)
        self._writer.writerow([f"{n} [{u}]" if u else n for n, u in columns.items()])
        self._file.flush()
        self.flush_every = max(1, int(flush_every))
        self._pending = 0
        self.rows = 0

    def write(self, values) -> None:
        """Append one row (a sequence in column order)."""
        if len(values) != len(self.columns):  # a row that does not match would make the log unreadable
            raise ValueError(f"{self.path}: a row of {len(values)} values for {len(self.columns)} columns "
                             f"({', '.join(self.columns)})")
        self._writer.writerow([("" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.9g}")
                               if isinstance(v, float) else v for v in values])
        self.rows += 1
        self._pending += 1
        if self._pending >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        self._file.flush()  # to the operating system: survives a crash of this process
        self._pending = 0

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()


class LogData(dict):
    """The columns of a log (name -> float array; ``"units"`` maps names to units), with
    the file's ``path`` and the file ``lines`` (int array) the rows came from."""

    def __init__(self, columns: dict, units: dict, path: Path, lines: np.ndarray):
        super().__init__(columns)
        self["units"] = units
        self.path = path
        self.lines = lines


MAX_LINE = 1 << 20  # [bytes] a longer line is not a log's (a row of the bridge is about 250)
ROWS_PER_BLOCK = 4096  # rows parsed into floats before they go into an array (bounds the memory)


def read_log(path: Path) -> LogData:
    """Columns of a cycle log as float arrays (``units`` maps names to units).

    The file is read line by line (an hour's log at 1 kHz is about 1 GB of text). A last
    line without its line end (torn by a crash) is dropped; anything else that is not a
    log (not a regular file, not UTF-8 text, no header, a repeated column, a malformed
    line, a cell that is not a number) is a :class:`LogError` naming the file and the line
    (and column). Empty cells are NaN. A header-only log gives arrays of length 0
    (`require` refuses it).
    """
    path = Path(path)
    with _open(path) as handle:
        reader = csv.reader(_text_lines(path, handle))
        try:
            header = next(reader, None)
            if header is None:
                raise LogError(f"{path}: the header has no line end: no complete line, not a bridge log")
            names, units = _header(path, header)
            blocks, rows, numbers = [], [], []
            number = reader.line_num + 1  # the line a row starts on
            for row in reader:
                if len(row) != len(names):
                    what = "is empty" if not row else f"has {len(row)} field{'s' * (len(row) != 1)}, the header {len(names)}"
                    if reader.line_num > number:
                        what += f" (a quoted field runs from there to line {reader.line_num})"
                    raise LogError(f"{path}: line {number} {what}")
                try:
                    rows.append([float(cell) if cell != "" else math.nan for cell in row])
                except ValueError:
                    raise LogError(_not_a_number(path, number, names, row)) from None
                numbers.append(number)
                number = reader.line_num + 1
                if len(rows) == ROWS_PER_BLOCK:
                    blocks.append(np.array(rows, dtype=float))
                    rows = []
        except csv.Error as error:
            raise LogError(f"{path}: line {reader.line_num}: {error}, not a bridge log") from None
    data = np.concatenate([*blocks, np.array(rows, dtype=float).reshape(-1, len(names))])
    return LogData({name: data[:, k] for k, name in enumerate(names)}, units, path, np.array(numbers, dtype=int))


def _open(path: Path):
    if path.is_dir():
        raise LogError(f"{path}: is a directory, not a bridge log")
    if path.exists() and not path.is_file():  # a device or a pipe could be endless
        raise LogError(f"{path}: not a regular file, not a bridge log")
    try:
        handle = path.open("rb")
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except OSError as error:
        raise LogError(f"{path}: cannot read the log ({error.strerror or error})") from None
    if path.stat().st_size == 0:
        handle.close()
        raise LogError(f"{path}: empty file, not a bridge log")
    return handle


def _text_lines(path: Path, handle):
    """The file's lines as text, checked (UTF-8, no NUL, not longer than MAX_LINE); a last
    line without its line end is the torn line of a crash (its last value may be cut
    short) and is left out."""
    for number, raw in enumerate(iter(lambda: handle.readline(MAX_LINE + 1), b""), start=1):
        if len(raw) > MAX_LINE:
            raise LogError(f"{path}: line {number} is longer than {MAX_LINE} bytes, not a bridge log")
        if not raw.endswith((b"\n", b"\r")):
            return
        try:
            line = raw.decode("utf-8-sig" if number == 1 else "utf-8")  # a byte order mark: a spreadsheet's export
        except UnicodeDecodeError as error:
            raise LogError(f"{path}: line {number} is not UTF-8 text (byte 0x{raw[error.start]:02x}), "
                           "not a bridge log") from None
        if "\0" in line:  # the csv module refuses NUL too, without saying where
            raise LogError(f"{path}: line {number} holds a NUL byte (binary data), not a bridge log")
        yield line


def _header(path: Path, header: list) -> tuple[list, dict]:
    """Column names and units of the header's cells ``name [unit]``."""
    if not any(cell.strip() for cell in header):
        raise LogError(f"{path}: line 1 is empty: no header, not a bridge log")
    names, units = [], {}
    for column, cell in enumerate(header, start=1):
        name, _, unit = cell.strip().partition(" [")
        if not name:
            raise LogError(f"{path}: line 1, column {column} of the header has no name")
        if name in units:
            raise LogError(f"{path}: line 1: column {name!r} appears twice in the header")
        if name == "units":  # the key of the units in the columns read
            raise LogError(f"{path}: line 1, column {column}: 'units' is not a column of a bridge log")
        names.append(name)
        units[name] = unit.rstrip("]")
    if "time" not in names:
        raise LogError(f"{path}: line 1: no 'time' column in the header, not a bridge log")
    return names, units


def _not_a_number(path: Path, line: int, names: list, row: list) -> str:
    """The message for the first cell of ``row`` that is not a number (empty cells are NaN)."""
    for name, cell in zip(names, row):
        try:
            float(cell or "nan")
        except ValueError:
            return f"{path}: line {line}, column {name!r}: {cell[:40]!r} is not a number"
    raise AssertionError("called for a row of numbers")


def require(log: LogData, columns, purpose: str) -> None:
    """Refuse a log without the rows or ``columns`` (names, each in the unit the bridge
    logs it in: ``LOG_COLUMNS``) that ``purpose`` needs, naming the file and the column."""
    from .bridge import LOG_COLUMNS

    units = log.get("units") or {name: LOG_COLUMNS.get(name) for name in log}  # a log made in Python
    path = getattr(log, "path", "the log")
    for name in columns:
        if name not in units:
            raise LogError(f"{path}: no column {name!r} in the header ({purpose} needs "
                           f"{', '.join(columns)})")
        if units[name] != LOG_COLUMNS[name]:
            found, expected = (f"[{unit}]" if unit else "no unit" for unit in (units[name], LOG_COLUMNS[name]))
            raise LogError(f"{path}: line 1: column {name!r} has {found}, expected {expected}")
    if not len(log["time"]):
        raise LogError(f"{path}: no cycles in the log (only its header): nothing for {purpose}")
