"""Expandable connectors (signal buses): a declared signal that nothing connects is only
potentially present (MLS 9.1.3) and is left out of the model (rumoca lists it, without an
equation: MSL's BusUsage had "7 scalar equations for 8 unknowns"); the signals connected
through the bus run in CS and ME against the exact solution."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from ip3d.fmus.build import build_class

FEATURES = Path(__file__).parent / "modelica" / "Features"
T = 0.5  # the lag's time constant


@pytest.fixture(scope="module")
def bus_signals(tmp_path_factory):
    return build_class("Features.BusSignals", FEATURES, tmp_path_factory.mktemp("bus")).path


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_a_signal_bus_carries_its_connected_signals_and_leaves_out_the_unconnected(bus_signals, fmi_type):
    names = {v.name for v in read_model_description(str(bus_signals)).modelVariables}
    assert "bus.declared" in names and "bus.unused" not in names
    result = simulate_fmu(str(bus_signals), fmi_type=fmi_type, stop_time=3, output_interval=0.05,
                          relative_tolerance=1e-10, output=["twice", "bus.declared", "lag.y"])
    t = result["time"]
    assert np.max(np.abs(result["bus.declared"] - 2 * t)) < 1e-12
    assert np.max(np.abs(result["twice"] - 4 * t)) < 1e-12
    tolerance = 1e-9 if fmi_type == "CoSimulation" else 1e-6
    # T der(y) = 2 t - y, y(0) = 1
    assert np.max(np.abs(result["lag.y"] - (2 * (t - T) + (1 + 2 * T) * np.exp(-t / T)))) < tolerance
