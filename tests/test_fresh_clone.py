"""A fresh clone stays clean: ``make simulate`` and ``make update-references`` change nothing git tracks.

Run in a copy of the checkout (tests/conftest.py ``copy_of_the_checkout``: its files as a git
repository, with the checkout's built FMUs so that nothing is rebuilt, and the checkout's
``.venv``). The issue's fresh clone rewrote Controllers/Design.mo (noise in its numbers),
rebuilt every controller and stamped every sweep ``<rev>-dirty``.
"""
from __future__ import annotations

from tests.conftest import ROOT, copy_environment, copy_of_the_checkout, git_status, run_script


def _make(copy, target: str):
    venv = ROOT / ".venv"  # the checkout's, taken as installed (-o): a copy has newer requirement files
    return run_script(f"make VENV={venv} -o {venv}/.installed {target}", copy, copy_environment(copy), timeout=1800)


def test_make_simulate_and_update_references_leave_a_copy_of_the_checkout_clean(tmp_path, fmu_paths, systems):
    copy = copy_of_the_checkout(tmp_path / "repo")
    simulate = _make(copy, "simulate")
    said = simulate.stdout + simulate.stderr
    assert simulate.returncode == 0, said
    assert "Traceback" not in said
    assert "Design.mo: up to date" in said and "built" not in said  # the design and the FMUs as committed
    assert (copy / "results" / "summary.json").is_file()
    assert git_status(copy) == "", said
    # the golden trajectories regenerated from the same models: the same files
    update = _make(copy, "update-references")
    said = update.stdout + update.stderr
    assert update.returncode == 0, said
    assert git_status(copy) == "", said
