"""``ip3d design --fmu PATH``: the design for any plant FMU with the Rig's interface, and
``--report`` failing (exit 1) when one of its checks disagrees (issue 20).

A user who changes the plant (here: a 0.6 m rod instead of the paper's 0.5 m) gets the
design of the changed plant, and the report says where it no longer reproduces the paper.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from ip3d.fmus.build import PACKAGE_DIR, build_class

RIG = "InvertedPendulum3D.Plant.Rig"


@pytest.fixture(scope="module")
def plants(tmp_path_factory):
    root = tmp_path_factory.mktemp("plants")
    paper = build_class(RIG, PACKAGE_DIR, root / "paper").path
    package = root / "changed" / PACKAGE_DIR.name
    shutil.copytree(PACKAGE_DIR, package)
    constants = package / "Plant" / "package.mo"
    text = constants.read_text()
    assert "rod_length = 0.5" in text
    constants.write_text(text.replace("rod_length = 0.5", "rod_length = 0.6", 1))
    changed = build_class(RIG, package, root / "changed_out").path
    return {"paper": paper, "changed": changed}


def design(*arguments, cwd=None):
    return subprocess.run([sys.executable, "-m", "ip3d.cli", "design", *map(str, arguments)],
                          capture_output=True, text=True, cwd=cwd)


def test_design_of_a_changed_plant_from_its_fmu(plants, tmp_path):
    paper = design("--fmu", plants["paper"], "--json", "--report", tmp_path / "paper.md")
    assert paper.returncode == 0, paper.stderr
    assert "DISAGREES" not in (tmp_path / "paper.md").read_text()
    changed = design("--fmu", plants["changed"], "--json", "--report", tmp_path / "changed.md")
    # the design is the changed plant's: psi'' = (g/l) psi - x''/l with l = 0.6
    A = np.array(json.loads(changed.stdout)["A"])
    assert abs(A[1, 0] - 9.81 / 0.6) < 1e-6
    assert np.abs(np.array(json.loads(changed.stdout)["K"]) - np.array(json.loads(paper.stdout)["K"])).max() > 1e-3
    # ... and the report, kept, says that it no longer reproduces the paper: exit 1
    assert changed.returncode == 1
    assert "check(s) of the report disagree" in changed.stderr and "Section" not in changed.stderr
    assert "DISAGREES" in (tmp_path / "changed.md").read_text()


def test_fmu_option_refusals(tmp_path):
    missing = design("--fmu", tmp_path / "none.fmu")
    assert missing.returncode == 2 and "--fmu" in missing.stderr and "no such file" in missing.stderr
    (tmp_path / "x.fmu").write_bytes(b"")
    both = design("--fmu", tmp_path / "x.fmu", "--write-modelica")
    assert both.returncode == 2 and "--write-modelica" in both.stderr
    empty = design("--fmu", tmp_path / "x.fmu")
    assert empty.returncode == 1 and "not a plant FMU with the Rig's interface" in empty.stderr
    assert "Traceback" not in missing.stderr + both.stderr + empty.stderr
