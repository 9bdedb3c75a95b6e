"""States whose derivative a structural zero removes (fmus/vanished_states.py): a junction
capacitance ``c = C0*(1 + v^2)`` with ``C0 = 0`` evaluated (``annotation(Evaluate = true)``,
as MSL's HeatingNPN_NORGate sets its capacitances) leaves ``i = c*der(v) + v/R`` without
``der(v)``: v is an algebraic variable, run in CS and ME against the exact solution."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from ip3d.fmus.build import build_class
from tests.test_index_reduction import variant

FEATURES = Path(__file__).parent / "modelica" / "Features"
BOTH = ["CoSimulation", "ModelExchange"]
R, A, W = 2.0, 1.5, 3.0


@pytest.fixture(scope="module")
def zero_capacitance(tmp_path_factory):
    return build_class("Features.ZeroCapacitance", FEATURES, tmp_path_factory.mktemp("vanished")).path


def states_of(path) -> set[str]:
    return {v.name[4:-1] for v in read_model_description(str(path)).modelVariables if v.name.startswith("der(")}


@pytest.mark.parametrize("fmi_type", BOTH)
def test_a_capacitance_evaluated_to_zero_leaves_its_voltage_algebraic(zero_capacitance, fmi_type):
    assert states_of(zero_capacitance) == {"x"}  # v is no state: c*der(v) is 0*der(v)
    result = simulate_fmu(str(zero_capacitance), fmi_type=fmi_type, stop_time=3, output_interval=0.05,
                          relative_tolerance=1e-10, output=["v", "x", "c"])
    t = result["time"]
    assert np.max(np.abs(result["c"])) == 0.0
    assert np.max(np.abs(result["v"] - R * A * np.sin(W * t))) < 1e-12  # all the current through R
    lag = R * A * (np.sin(W * t) - W * np.cos(W * t)) / (1 + W ** 2)  # der(x) = v - x, x(0) = 1
    tolerance = 1e-9 if fmi_type == "CoSimulation" else 1e-6
    assert np.max(np.abs(result["x"] - (lag + (1 + R * A * W / (1 + W ** 2)) * np.exp(-t)))) < tolerance


def test_a_capacitance_that_can_be_set_keeps_its_voltage_a_state(tmp_path):
    # C0 without Evaluate = true can be set (to 1e-3 here): v stays a state, its start 0
    package = variant(tmp_path, "ZeroCapacitance", {
        'parameter Real C0 = 0 "zero-bias capacitance" annotation(Evaluate = true);':
            'parameter Real C0 = 1e-3 "zero-bias capacitance";',
        "Real v(start = 0)": "Real v(start = 0, fixed = true)"})
    path = build_class("Variant.ZeroCapacitance", package, tmp_path / "out").path
    assert states_of(path) == {"x", "v"}
    result = simulate_fmu(str(path), stop_time=0.01, output_interval=0.001, relative_tolerance=1e-10, output=["v"])
    assert result["v"][0] == 0.0
