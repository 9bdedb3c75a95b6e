"""Forced build time of the catalog's FMUs."""
from __future__ import annotations

from pathlib import Path

__all__ = ["time_builds"]


def time_builds(out_dir: Path, echo=print) -> dict[str, float]:
    """Build every FMU of the catalog from scratch into ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        Directory for the FMUs (``build_fmu`` also uses ``out_dir.parent / "work"``), so it
        should lie inside a temporary directory.
    echo : callable
        Receives one progress line per FMU.

    Returns
    -------
    dict
        Build time [s] by FMU name, in catalog order; the FMUs are ``out_dir/<name>.fmu``.
    """
    from ip3d.fmus.build import build_fmu, load_catalog

    seconds = {}
    for name, spec in load_catalog().items():
        if spec.on_demand:  # needs a library (MSL) the machine may not have: not in the figures
            continue
        result = build_fmu(spec, force=True, out_dir=out_dir)
        seconds[name] = result.seconds
        echo(f"  built {name + '.fmu':<16} {result.seconds:6.2f} s")
    return seconds
