"""ip3d as a Python package: the wheel holds every module and data file, and installed
from it (not from this checkout) ``ip3d build`` and ``ip3d simulate`` work.

The wheel is built once without build isolation (the venv's setuptools, no download) and
installed with ``--no-deps`` into a new venv that sees this venv's packages through a
``.pth`` line, so the test needs no network; the dependencies declared in pyproject.toml
are checked against the lock file instead.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGES = ("ip3d", "fmus", "cosim", "hardware_io", "modelica")


def _clean_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    completed = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                                "--wheel-dir", str(out), str(ROOT)], capture_output=True, text=True, timeout=300,
                               env=_clean_env())
    assert completed.returncode == 0, completed.stderr
    (path,) = out.glob("ip3d-*.whl")
    return path


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """A new venv with the wheel installed; this venv's site-packages on its path (a .pth line)."""
    venv = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    purelib = Path(subprocess.run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    # only the dependencies: a plain path line, so this venv's editable ip3d finder is not loaded
    (purelib / "ip3d_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    completed = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install",
                                "--quiet", "--no-deps", "--no-index", str(wheel)], capture_output=True, text=True,
                               timeout=300, env=_clean_env())
    assert completed.returncode == 0, completed.stderr
    return venv


def test_the_wheel_holds_every_module_and_data_file(wheel):
    tracked = subprocess.run(["git", "ls-files", *PACKAGES], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    assert any(name.startswith("cosim/vision/") for name in tracked)
    names = set(zipfile.ZipFile(wheel).namelist())
    # one top-level import name: cosim/x.py of the checkout is ip3d/cosim/x.py in the wheel
    missing = [name for name in tracked if (name if name.startswith("ip3d/") else f"ip3d/{name}") not in names]
    assert not missing, f"not in the wheel: {missing}"
    outside = {n.split("/")[0] for n in names} - {"ip3d"} - {n.split("/")[0] for n in names if ".dist-info/" in n}
    assert not outside, f"top-level names besides ip3d in the wheel: {sorted(outside)}"


def test_the_declared_dependencies_are_the_locked_ones():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["requires-python"] == ">=3.11"  # tomllib
    locked = {}
    for line in (ROOT / "requirements.txt").read_text().splitlines():
        if "==" in line:
            name, version = line.split("==")
            locked[name.strip().lower().replace("_", "-")] = version.strip()
    declared = project["dependencies"] + [d for extra in project["optional-dependencies"].values() for d in extra]
    for requirement in declared:
        name = re.match(r"[A-Za-z0-9_.-]+", requirement).group(0).lower().replace("_", "-")
        assert name in locked, f"{requirement} is declared but not in requirements.txt"
    build_requirement = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["requires"][0]
    minimum = tuple(int(p) for p in build_requirement.split(">=")[1].split("."))
    assert tuple(int(p) for p in locked["setuptools"].split(".")) >= minimum >= (78, 1, 1)  # past the advisories


def test_the_installed_ip3d_builds_and_simulates_outside_the_checkout(installed, tmp_path, fmu_paths):
    import shutil

    bin_ = installed / "bin"
    # the checkout's FMUs as a head start (same sources, same key: found up to date unless the
    # checkout's pipeline changed meanwhile); one FMU is then rebuilt for real
    shutil.copytree(next(iter(fmu_paths.values())).parent, tmp_path / "build" / "fmus")
    env = _clean_env()
    where = subprocess.run([str(bin_ / "python"), "-c", "import importlib.util, ip3d.fmus, ip3d.cosim.vision; "
                            "assert [n for n in ('fmus', 'cosim', 'hardware_io', 'modelica') if importlib.util.find_spec(n)] == []; "
                            "print(ip3d.fmus.__file__)"],
                           cwd=tmp_path, capture_output=True, text=True, env=env, timeout=120)
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()).is_relative_to(installed), where.stdout  # not this checkout
    version = subprocess.run([str(bin_ / "ip3d"), "--version"], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert version.stdout.strip().startswith("ip3d ")
    scenario = tmp_path / "short.toml"
    scenario.write_text('label = "LQR short"\nsystem = "LQRLoop"\nduration = 0.3\n[sensor]\nkind = "direct"\n')
    run = subprocess.run([str(bin_ / "ip3d"), "simulate", "-v", str(scenario), "--out", "results"], cwd=tmp_path,
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    # built (or found up to date: the head start) in the current directory, not in the installation
    assert re.search(r"Rig\.fmu\s+(up to date|built)", run.stderr), run.stderr
    assert (tmp_path / "build" / "fmus" / ".Rig.key").read_text()
    assert not [p for p in installed.rglob("build") if p.is_dir() and (p / "fmus").exists()]
    assert (tmp_path / "build" / "systems" / "LQRLoop.ssp").is_file()
    assert (tmp_path / "results" / "summary.json").is_file()
    assert "Traceback" not in run.stderr
    build = subprocess.run([str(bin_ / "ip3d"), "build", "Cart", "--force"], cwd=tmp_path, capture_output=True,
                           text=True, env=env, timeout=300)
    assert build.returncode == 0, build.stderr
    assert re.search(r"Cart\.fmu\s+built", build.stdout), build.stdout
