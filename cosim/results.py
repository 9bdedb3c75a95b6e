"""Writing simulation results: CSV with units in the header (also streamed), a JSON summary."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["CsvStream", "write_csv", "write_json", "json_safe"]


class CsvStream:
    """A CSV file written block by block while a run goes on, so that what was computed is
    on disk even if the process dies; ``name [unit]`` headers, values as ``%.9g``.

    Parameters
    ----------
    path : path
        The file (its folder is created; an existing file is replaced).
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.rows = 0
        self._handle = None
        self._format = ""

    def open(self, names: list[str], units: dict[str, str]) -> None:
        """Write the header: one column per name, ``name [unit]`` where the unit is known."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._handle = self.path.open("w", newline="")
        csv.writer(self._handle).writerow([f"{n} [{units[n]}]" if units.get(n) else n for n in names])
        self._format = ",".join(["%.9g"] * len(names)) + "\r\n"
        self._columns = len(names)

    def write(self, rows: np.ndarray) -> None:
        """Append rows (shape (n, columns)) and flush them to the file."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != self._columns:
            raise ValueError(f"{self.path}: rows of shape {rows.shape}, expected (n, {self._columns})")
        fmt = self._format
        self._handle.write("".join(fmt % tuple(row) for row in rows.tolist()))
        self._handle.flush()
        self.rows += len(rows)

    def close(self) -> Path:
        if self._handle is not None:
            self._handle.close()
            self._handle = None
        return self.path

    def discard(self) -> None:
        """Close and remove the file (a run that produced no row)."""
        self.close()
        self.path.unlink(missing_ok=True)


def write_csv(path: Path, columns: dict[str, np.ndarray], units: dict[str, str]) -> Path:
    """Write ``columns`` (name -> 1-D array, all the same length) with ``name [unit]`` headers."""
    names = list(columns)
    lengths = {len(columns[n]) for n in names}
    if len(lengths) != 1:
        raise ValueError(f"columns of different lengths: { {n: len(columns[n]) for n in names} }")
    stream = CsvStream(path)
    stream.open(names, units)
    try:
        stream.write(np.column_stack([np.asarray(columns[n], dtype=float) for n in names]))
    finally:
        stream.close()
    return stream.path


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
