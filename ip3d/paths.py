"""Every place the project reads from or writes to, in one module.

Sources (the Modelica package, the catalog) live beside the code: the checkout, or the
installed ``ip3d`` package (``site-packages/ip3d/modelica``, ...). What the project makes (``build/``, ``results/``) goes
to :func:`ip3d.work_root`: the checkout, or the current directory of an installed ip3d.
"""
from __future__ import annotations

from pathlib import Path

from ip3d import work_root

__all__ = ["SOURCE_ROOT", "WORK_ROOT", "PACKAGE_DIR", "CATALOG", "SCENARIO_DIR", "BUILD_DIR", "FMU_DIR",
           "SYSTEMS_BUILD_DIR", "RESULTS_DIR", "CALIBRATION_FILE"]

# the folder holding modelica/, fmus/, cosim/, hardware_io/: the checkout, or the installed ip3d/
SOURCE_ROOT = next(p for p in (Path(__file__).resolve().parent.parent, Path(__file__).resolve().parent)
                   if (p / "modelica").is_dir() and (p / "cosim").is_dir())
WORK_ROOT = work_root()
PACKAGE_DIR = SOURCE_ROOT / "modelica" / "InvertedPendulum3D"
CATALOG = SOURCE_ROOT / "modelica" / "fmus.toml"
SCENARIO_DIR = SOURCE_ROOT / "cosim" / "scenarios"  # the default scenarios of ip3d simulate (*.toml)
BUILD_DIR = WORK_ROOT / "build"
FMU_DIR = BUILD_DIR / "fmus"
SYSTEMS_BUILD_DIR = BUILD_DIR / "systems"  # the packed .ssp files (their .ssd sources: cosim/systems/)
RESULTS_DIR = WORK_ROOT / "results"
# the camera calibration: ip3d calibrate writes it, ip3d bridge reads it (relative: the current directory)
CALIBRATION_FILE = Path("calibration.json")
