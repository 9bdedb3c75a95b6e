"""Writing simulation results: CSV with units in the header, a JSON summary."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

__all__ = ["write_csv", "write_json"]


def write_csv(path: Path, columns: dict[str, np.ndarray], units: dict[str, str]) -> Path:
    """Write ``columns`` (name -> 1-D array, all the same length) with ``name [unit]`` headers."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    lengths = {len(columns[n]) for n in names}
    if len(lengths) != 1:
        raise ValueError(f"columns of different lengths: { {n: len(columns[n]) for n in names} }")
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([f"{n} [{units[n]}]" if units.get(n) else n for n in names])
        for row in zip(*(columns[n] for n in names)):
            writer.writerow([f"{v:.9g}" for v in row])
    return path


def write_json(path: Path, data: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path
