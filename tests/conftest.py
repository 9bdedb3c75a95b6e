"""Shared fixtures: the FMUs are built once per session (cached by the build key)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from ip3d.fmus.build import PACKAGE_DIR, build_fmus, load_catalog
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


def recording_callbacks(messages: list):
    """FMI 2.0 callbacks whose logger appends ``(status, message)`` to ``messages``, for an
    FMPy ``instantiate(callbacks=...)``; FMPy's logger proxy formats the variadic message.
    Keep them while the instance lives (they hold the logger's thunk)."""
    import ctypes

    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    def logger(env, instance_name, status, category, message):
        messages.append((status, message.decode("utf-8", "replace")))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(callbacks))  # formats the "%s", text variadic call
    return callbacks


@pytest.fixture(scope="session")
def fmu_paths() -> dict[str, Path]:
    """Name -> path of every catalog FMU, built (or found up to date) in build/fmus.

    Test workers (pytest-xdist) start at different places of the catalog: in a fresh clone
    they build different FMUs at once instead of waiting on each other's build locks."""
    names = [name for name, spec in load_catalog().items() if not spec.on_demand]
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw") or 0)
    workers = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    first = worker * len(names) // workers
    names = names[first:] + names[:first]
    return {r.name: r.path for r in build_fmus(names, echo=lambda *_: None)}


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


def copy_of_the_checkout(target: Path, with_build: bool = True) -> Path:
    """The checkout's files (tracked and untracked, not ignored) copied to ``target`` as a
    git repository with one commit, so that ``git status --porcelain`` in it says what a
    command changed; with the built FMUs and systems (``build/``) and the numba cache of
    the vision kernels, so that nothing is rebuilt or compiled again (copies keep their
    modification times: the cache is keyed on them).

    Run ip3d in it with :func:`copy_environment` (its own sources first on the path).
    """
    import subprocess

    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file():  # not a file deleted in the work tree
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    for cache in (ROOT / "cosim" / "vision" / "__pycache__").glob("*.nb[ic]"):
        (target / "cosim" / "vision" / "__pycache__").mkdir(parents=True, exist_ok=True)
        shutil.copy2(cache, target / "cosim" / "vision" / "__pycache__" / cache.name)
    if with_build:
        for folder in ("fmus", "systems"):
            if (ROOT / "build" / folder).is_dir():
                shutil.copytree(ROOT / "build" / folder, target / "build" / folder, copy_function=shutil.copy2)
    git = ["git", "-c", "user.name=test", "-c", "user.email=test@localhost", "-c", "commit.gpgsign=false"]
    for command in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "copy"]):
        subprocess.run(git + command, cwd=target, check=True, capture_output=True)
    return target


def copy_environment(copy: Path) -> dict:
    """The environment that runs ``copy``'s ip3d with the checkout's ``.venv``: the copy's
    packages ahead of the editable install (which points at the checkout), its bin on PATH."""
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "IP3D_TRACEBACK")}
    env["PYTHONPATH"] = str(copy)
    env["PATH"] = f"{ROOT / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return env


def git_status(copy: Path) -> str:
    """``git status --porcelain`` of a copy: empty when nothing tracked changed and nothing new is unignored."""
    import subprocess

    return subprocess.run(["git", "status", "--porcelain"], cwd=copy, capture_output=True, text=True,
                          check=True).stdout


def run_script(script: str, cwd: Path, env: dict, timeout: float):
    """``bash -c script`` in a session of its own (a subprocess.CompletedProcess). Its output goes to
    files, not pipes: a command it left running in the background (a virtual rig) would hold a pipe
    open after bash ended. When bash ends, or on a timeout, the whole session is killed, so that
    nothing outlives the test holding its ports."""
    import os
    import signal
    import subprocess
    import tempfile

    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        process = subprocess.Popen(["bash", "-c", script], cwd=cwd, env=env, stdout=out, stderr=err, text=True,
                                   start_new_session=True)
        try:
            process.wait(timeout=timeout)
            timed_out = False
        except subprocess.TimeoutExpired:
            timed_out = True
        finally:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.wait()
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if timed_out:
        raise AssertionError(f"timed out after {timeout:g} s:\n{script}\n{stdout}{stderr}")
    return subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr)


# The longest files first: a file goes to one worker (--dist loadfile), and a long file that
# starts late is the suite's tail (test_hardware.py is 2.5 min of a 5 min suite on 3 workers).
# The others keep their order.
LONGEST_FIRST = ("test_hardware.py", "test_msl.py", "test_sweep.py", "test_rig_sessions.py", "test_doc_commands.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))

