"""The bridge's cycle log: one CSV row per control cycle, streamed to disk.

The log is a CSV of the project's one dialect (:mod:`ip3d.cosim.results`): a header of the
column names (:data:`LOG_COLUMNS`), their units in ``NAME.units.json``
beside it, so that pandas and FMPy read it as it is. Rows are flushed every
``flush_every`` cycles (default 10, i.e. 10 ms at 1 kHz), each flush whole, so a crash
loses at most the last few cycles; a torn last line is skipped when reading. Older logs
with ``name [unit]`` headers are still read.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ip3d.cosim.results import CsvStream, ResultsError, read_results, units_path

__all__ = ["LOG_COLUMNS", "CycleLog", "LogData", "LogError", "partial_path", "read_log", "require"]

# the bridge's log: a column per quantity of a control cycle, and its unit
LOG_COLUMNS = {
    "time": "s", "cycle": "", "period": "s", "deadline_miss": "", "psi_m": "rad", "theta_m": "rad", "x_m": "m",
    "y_m": "m", "vision_ok": "", "frame_age": "s", "psi_hat": "rad", "theta_hat": "rad", "x_hat": "m", "y_hat": "m",
    "Vx_cmd": "V", "Vy_cmd": "V", "Vx_applied": "V", "Vy_applied": "V", "status": "", "faults": "",
    "sensor_to_command": "s", "rig_time": "s", "rig_seq": "",
}


class LogError(ValueError):
    """A log file that cannot be read (names the file and what is wrong)."""


def partial_path(path: Path) -> Path:
    """Where the log of ``path`` is written while the run goes on: ``run.csv`` -> ``run.partial.csv``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.partial{path.suffix or '.csv'}")


class CycleLog:
    """Writer of cycle records with fixed columns (a :class:`ip3d.cosim.results.CsvStream`).

    The rows go to :func:`partial_path` beside ``path`` (and its units file), renamed over
    ``path`` by :meth:`close` only when the run logged a row: a run that never got to its
    first cycle (a start refused) leaves an earlier log of the same name as it was. After
    a crash the rows are in the partial file, a log like any other.

    Parameters
    ----------
    path : path
    columns : dict
        Column name -> unit, in order (``time`` first).
    flush_every : int
        Cycles between flushes to the operating system.
    """

    def __init__(self, path: Path, columns: dict, flush_every: int = 10):
        path = Path(path)
        for target in (path, units_path(path)):  # what the rename at the end would replace: refused now
            if target.exists() and not target.is_file():
                raise OSError(f"{target} is not a regular file")
        self._stream = CsvStream(partial_path(path), flush_every=flush_every)
        self._stream.open(list(columns), columns)
        self.path = path
        self.columns = list(columns)
        self.kept = False

    @property
    def rows(self) -> int:
        return self._stream.rows

    def write(self, values) -> None:
        """Append one row (a sequence in column order; NaN or None is ``nan``)."""
        self._stream.write_row(values)

    def flush(self) -> None:
        self._stream.flush()  # to the operating system: survives a crash of this process

    def close(self) -> bool:
        """Close; the log replaces ``path`` when it has a row (True), else it is removed."""
        if self._stream.rows == 0:
            self._stream.discard()
            return False
        self._stream.close()
        units_path(self._stream.path).replace(units_path(self.path))
        self._stream.path.replace(self.path)
        self.kept = True
        return True


class LogData(dict):
    """The columns of a log (name -> float array; ``"units"`` maps names to units), with
    the file's ``path``, the file ``lines`` (int array) the rows came from and where the
    units were read (``units_from``: the units file, or the header of an older log)."""

    def __init__(self, columns: dict, units: dict, path: Path, lines: np.ndarray, units_from: str = ""):
        super().__init__(columns)
        self["units"] = units
        self.path = path
        self.lines = lines
        self.units_from = units_from or f"{path}: line 1"


def read_log(path: Path) -> LogData:
    """Columns of a cycle log as float arrays (``units`` maps names to units).

    Read by :func:`ip3d.cosim.results.read_results`: a last line without its line end (torn by
    a crash) is dropped; anything else that is not a log is a :class:`LogError` naming the
    file and the line (and column). Empty cells are NaN. A header-only log gives arrays
    of length 0 (`require` refuses it).
    """
    try:
        table = read_results(path, what="a bridge log")
    except ResultsError as error:
        raise LogError(str(error)) from None
    if "units" in table.columns:  # the key of the units in the columns read
        column = list(table.columns).index("units") + 1
        raise LogError(f"{table.path}: line 1, column {column}: 'units' is not a column of a bridge log")
    return LogData(table.columns, table.units, table.path, table.lines, table.units_from)


def require(log: LogData, columns, purpose: str) -> None:
    """Refuse a log without the rows or ``columns`` (names, each in the unit the bridge
    logs it in: ``LOG_COLUMNS``) that ``purpose`` needs, naming the file and the column."""
    units = log.get("units") or {name: LOG_COLUMNS.get(name) for name in log}  # a log made in Python
    path = getattr(log, "path", "the log")
    for name in columns:
        if name not in units:
            raise LogError(f"{path}: no column {name!r} in the header ({purpose} needs "
                           f"{', '.join(columns)})")
        if units[name] != LOG_COLUMNS[name]:
            found, expected = (f"[{unit}]" if unit else "no unit" for unit in (units[name], LOG_COLUMNS[name]))
            raise LogError(f"{getattr(log, 'units_from', path)}: column {name!r} has {found}, expected {expected}")
    if not len(log["time"]):
        raise LogError(f"{path}: no cycles in the log (only its header): nothing for {purpose}")
