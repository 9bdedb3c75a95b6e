"""The last bad inputs of issue 19: each is refused before any work with exit status 2 and a
message naming the option, field or file (or, for the FMU, said and survived)."""
from __future__ import annotations

import re

import pytest

from cosim.scenario import rig_travel_limit
from ip3d.cli import main
from tests.test_hostile_cosim import simulate_cli, write

LQR = 'system = "LQRLoop"\nduration = 1\n'


@pytest.mark.parametrize("text, message", [
    # the hang: one fmi2DoStep of 1e-4 s took 6 s; here the default step 1e-3 s
    (LQR + '[parameters.rig]\n"solver.fixed_step" = 1e-11\n',
     r"\[parameters\.rig\]: field 'solver\.fixed_step' = 1e-11 s would take 1e\+08 integrator steps per "
     r"communication step \(0\.001 s\); an FMU takes at most 1000000 per step"),
    (LQR + 'step = 1e-4\n[parameters.controller]\n"solver.fixed_step" = 1e-11\n',
     r"\[parameters\.controller\]: field 'solver\.fixed_step' = 1e-11 s would take 1e\+07 integrator steps"),
    (LQR + '[parameters.rig]\n"solver.fixed_step" = -1e-3\n',
     r"\[parameters\.rig\]: field 'solver\.fixed_step' must be >= 0 \(0: the adaptive integrator\), got -0\.001"),
    # the 300-digit cart offset
    (LQR + '[[setpoint]]\ntime = 0.5\nx_ref = 1e300\n',
     r"\[\[setpoint\]\] #1: field 'x_ref' = 1e\+300 m is beyond the rig's travel \(\|x_ref\| < 0\.3 m, "
     r"Plant\.RigWithEndStops\.travel_limit\)"),
    (LQR + '[[setpoint]]\ntime = 0.5\ny_ref = -0.3\n', r"\[\[setpoint\]\] #1: field 'y_ref' = -0\.3 m is beyond the rig's travel"),
    (LQR + '[initial]\nx = 2\n', r"\[initial\]: field 'x' = 2 m is beyond the rig's travel"),
])
def test_scenarios_that_would_hang_or_leave_the_rig_are_refused(capsys, tmp_path, text, message):
    status, out, err, _ = simulate_cli(capsys, tmp_path, write(tmp_path, text))
    assert status == 2
    assert re.search(r"^error: .*s\.toml " + message, err, re.M), err
    assert "Building FMUs" not in out + err  # nothing was done


def test_the_travel_is_the_models():
    from ip3d.paths import PACKAGE_DIR

    text = (PACKAGE_DIR / "Plant" / "RigWithEndStops.mo").read_text()
    assert "parameter Units.Position travel_limit = 0.3 " in text and rig_travel_limit() == 0.3
