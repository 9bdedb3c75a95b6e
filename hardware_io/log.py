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

__all__ = ["CycleLog", "read_log", "LogError"]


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


def read_log(path: Path) -> dict:
    """Columns of a cycle log as float arrays (``units`` maps names to units).

    A last line torn by a crash is dropped; any other malformed line is an error naming
    its line number.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as error:
        raise LogError(f"{path}: {error.strerror}") from None
    if not lines:
        raise LogError(f"{path}: empty file, not a bridge log")
    header = next(csv.reader([lines[0]]))
    names, units = [], {}
    for cell in header:
        name, _, unit = cell.partition(" [")
        names.append(name)
        units[name] = unit.rstrip("]")
    if "time" not in names:
        raise LogError(f"{path}: no 'time' column in the header, not a bridge log")
    rows = []
    for number, row in enumerate(csv.reader(lines[1:]), start=2):
        if len(row) != len(names):
            if number == len(lines):  # the torn last line of a crash
                break
            raise LogError(f"{path}: line {number} has {len(row)} fields, the header {len(names)}")
        try:
            rows.append([float(v) if v != "" else math.nan for v in row])
        except ValueError:
            if number == len(lines):
                break
            raise LogError(f"{path}: line {number} holds a value that is not a number") from None
    data = np.array(rows, dtype=float).reshape(-1, len(names))
    result = {name: data[:, k] for k, name in enumerate(names)}
    result["units"] = units
    return result
