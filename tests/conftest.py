"""Shared fixtures: the FMUs are built once per session (cached by the build key)."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ip3d.fmus.build import PACKAGE_DIR, build_fmus
from ip3d.paths import SOURCE_ROOT as ROOT  # the checkout, for every test (README, docs, sources)


_LOGGER_THUNK = []  # a logger callback that lives as long as the process


@pytest.fixture(autouse=True)
def fmpy_logger_proxy():
    """Points FMPy's native logger proxy back at a logger that never dies, after each test.

    FMPy's ``addLoggerProxy`` keeps ONE global target: ``simulate_fmu(logger=...)`` (and a
    test's own callbacks) point it at a ctypes thunk that is freed when the call returns,
    and a later FMU with FMPy's default callbacks that logs (an fmi2Error's message) then
    calls freed memory: a segfault far from its cause.
    """
    yield
    import ctypes

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage
    from fmpy.logging import addLoggerProxy

    if not _LOGGER_THUNK:
        _LOGGER_THUNK.append(fmi2CallbackLoggerTYPE(printLogMessage))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER_THUNK[0]
    addLoggerProxy(ctypes.byref(callbacks))  # the proxy's target is now the lasting thunk


@pytest.fixture(scope="session")
def fmu_paths() -> dict[str, Path]:
    """Name -> path of every catalog FMU, built (or found up to date) in build/fmus."""
    return {r.name: r.path for r in build_fmus(echo=lambda *_: None)}


@pytest.fixture(scope="session")
def systems(fmu_paths) -> dict[str, Path]:
    """The SSP system files (build/systems/*.ssp), packed from the built FMUs."""
    from ip3d.cosim.ssp import build_systems
    from ip3d.fmus.build import FMU_DIR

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


def one_model_package(root: Path, package: str, model_body: str, name: str = "M") -> Path:
    """A package directory ``root/package`` with one model ``name`` of that body."""
    directory = root / package
    directory.mkdir()
    (directory / "package.mo").write_text(f"package {package}\nend {package};\n")
    (directory / f"{name}.mo").write_text(f"within {package};\nmodel {name}\n{model_body}end {name};\n")
    return directory


def initialized_model_exchange(fmu: Path, name: str = "test"):
    """An FMPy FMU2Model of ``fmu``, initialized at t = 0; and its value references by name."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    description = read_model_description(str(fmu))
    instance = FMU2Model(guid=description.guid, unzipDirectory=extract(str(fmu)),
                         modelIdentifier=description.modelExchange.modelIdentifier, instanceName=name)
    instance.instantiate()
    instance.setupExperiment(startTime=0)
    instance.enterInitializationMode()
    instance.exitInitializationMode()
    return instance, {v.name: v.valueReference for v in description.modelVariables}
