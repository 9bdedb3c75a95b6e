"""Shared fixtures: the FMUs are built once per session (cached by the build key)."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from fmus.build import PACKAGE_DIR, build_fmus

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def fmu_paths() -> dict[str, Path]:
    """Name -> path of every catalog FMU, built (or found up to date) in build/fmus."""
    return {r.name: r.path for r in build_fmus(echo=lambda *_: None)}


@pytest.fixture(scope="session")
def systems(fmu_paths) -> dict[str, Path]:
    """The SSP system files (build/systems/*.ssp), packed from the built FMUs."""
    from cosim.ssp import build_systems
    from fmus.build import FMU_DIR

    return build_systems(FMU_DIR, FMU_DIR.parent / "systems", echo=lambda *_: None)


@pytest.fixture()
def package_copy(tmp_path) -> Path:
    """A private copy of the Modelica package that a test may edit."""
    target = tmp_path / "InvertedPendulum3D"
    shutil.copytree(PACKAGE_DIR, target)
    return target


def edit(path: Path, old: str, new: str) -> None:
    """Replace ``old`` (which must occur exactly once) by ``new`` in a file."""
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in {path}"
    path.write_text(text.replace(old, new))
