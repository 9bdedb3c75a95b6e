"""Hybrid models whose events an importer lands exactly on the threshold (issue 20).

FMPy's CVODE often locates a crossing exactly on the threshold (``T > 22`` at T = 22.0) and
reports no root for an indicator that starts a stretch at zero: before fmus/events.py's rule
(a relation on its threshold at an event takes the value of the side its indicator moves
to; relations of ``time`` are time events) each model below was silently wrong in ME.
Every model runs in Co-Simulation (our integrator) and in Model Exchange with CVODE at its
defaults and at the tolerances at which it lands on the thresholds (all of these did);
event times are compared to 1e-6 s where they are known exactly.
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from ip3d.fmus import events
from ip3d.fmus.build import build_class
from tests.conftest import one_model_package

EVENT_TIME_TOLERANCE = 1e-6  # s

RUNS = [
    pytest.param("CoSimulation", {}, id="CS"),
    pytest.param("ModelExchange", {}, id="ME-CVODE-default"),
    pytest.param("ModelExchange", {"relative_tolerance": 1e-4}, id="ME-CVODE-1e-4"),
    pytest.param("ModelExchange", {"relative_tolerance": 1e-10}, id="ME-CVODE-1e-10"),
]

MODELS = {
    "Thermostat": """
  Real T(start = 20, fixed = true);
  Boolean heating(start = true);
  discrete Real t_off(start = -1), t_on(start = -1);
equation
  der(T) = if heating then 2 else -1;
  when T > 22 then
    heating = false;
    t_off = time;
    t_on = pre(t_on);
  elsewhen T < 18 then
    heating = true;
    t_off = pre(t_off);
    t_on = time;
  end when;
""",
    "Chain": """
  Real x(start = 0, fixed = true);
  Boolean b1, b2(start = false), b3(start = false);
  discrete Real t1(start = -1), t3(start = -1), t4(start = -1);
equation
  der(x) = 1;
  b1 = x > 0.5;
  when b1 then
    b2 = true;
    t1 = time;
  end when;
  when b2 and x > 1.25 then
    b3 = true;
    t3 = time;
  end when;
  when time >= t1 + 2 and b3 then
    t4 = time;
  end when;
""",
    "Phases": """
  type Phase = enumeration(Idle, Run, Stop);
  Phase phase(start = Phase.Idle);
  Real x(start = 0, fixed = true);
equation
  der(x) = if phase == Phase.Run then 2 elseif phase == Phase.Stop then 0 else 1;
  when pre(phase) == Phase.Idle and x > 1 then
    phase = Phase.Run;
  elsewhen pre(phase) == Phase.Run and x > 3 then
    phase = Phase.Stop;
  end when;
""",
    "Mode": """
  Integer mode(start = 0);
  Real x(start = 0, fixed = true);
  Real y(start = 0, fixed = true);
equation
  der(x) = 1;
  der(y) = mode;
  when x > 1 then
    mode = 2;
  end when;
""",
    "StepAfterSteady": """
  Real x;
  Real u;
initial equation
  der(x) = 0;
equation
  u = if time > 0.5 then 1 else 0;
  der(x) = u - x;
""",
    "VectorWhen": """
  Real x(start = 0, fixed = true);
  Real y(start = 0, fixed = true);
  Integer n(start = 0);
  discrete Real t1(start = -1), t2(start = -1);
equation
  der(x) = 1;
  der(y) = 0.5;
  when {x > 1, y > 1} then
    n = pre(n) + 1;
  end when;
  when n == 1 then
    t1 = time;
  end when;
  when n == 2 then
    t2 = time;
  end when;
""",
    "AtZero": """
  Real x(start = 0, fixed = true);
  Boolean b;
  Real z(start = 0, fixed = true);
  discrete Real t_fired(start = -1);
equation
  der(x) = 1;
  b = x > 0;
  der(z) = if b then 1 else 0;
  when x > 0 then
    t_fired = time;
  end when;
""",
    "Falling": """
  Real x(start = 1, fixed = true);
  Boolean above;
  discrete Real t_below(start = -1);
equation
  der(x) = -1;
  above = x >= 0.5;
  when not above then
    t_below = time;
  end when;
""",
}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("thresholds")

    @functools.cache  # each model built once per module
    def fmu(name):
        directory = root / name
        directory.mkdir()
        package = one_model_package(directory, "P", MODELS[name], name)
        return build_class(f"P.{name}", package, directory / "out").path

    return fmu


def run(path, fmi_type, options, stop_time, output):
    return simulate_fmu(str(path), fmi_type=fmi_type, stop_time=stop_time, output_interval=0.01, output=output,
                        **options)


def change_times(result, name):
    """The times at which ``name`` changes: in ME, where FMPy records both sides of an
    event; in CS the communication point after the event."""
    values = result[name]
    return result["time"][1:][np.diff(values) != 0]


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_thermostat_switches_off_and_on_again(built, fmi_type, options):
    result = run(built("Thermostat"), fmi_type, options, 12.0, ["T", "heating", "t_off", "t_on"])
    # 20 -> 22 at 2 K/s (t = 1), 22 -> 18 at 1 K/s (t = 5), 18 -> 22 (t = 7), -> 18 (t = 11)
    if fmi_type == "ModelExchange":
        assert np.allclose(change_times(result, "heating"), [1, 5, 7, 11], atol=EVENT_TIME_TOLERANCE)
    assert abs(result["t_off"][-1] - 7) < EVENT_TIME_TOLERANCE and abs(result["t_on"][-1] - 11) < EVENT_TIME_TOLERANCE
    t = result["time"]
    phase = np.interp(t, [0, 1, 5, 7, 11, 12], [20, 22, 18, 22, 18, 20])
    assert np.abs(result["T"] - phase).max() < 3 * EVENT_TIME_TOLERANCE


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_when_chain_fires_each_link(built, fmi_type, options):
    result = run(built("Chain"), fmi_type, options, 4.0, ["b1", "b2", "b3", "t1", "t3", "t4"])
    assert result["b1"][-1] and result["b2"][-1] and result["b3"][-1]
    assert abs(result["t1"][-1] - 0.5) < EVENT_TIME_TOLERANCE
    assert abs(result["t3"][-1] - 1.25) < EVENT_TIME_TOLERANCE
    # time >= t1 + 2 is a time event whose threshold a when clause set
    assert abs(result["t4"][-1] - 2.5) < EVENT_TIME_TOLERANCE


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_enumeration_state_machine_visits_its_three_states(built, fmi_type, options):
    result = run(built("Phases"), fmi_type, options, 4.0, ["x", "phase"])
    if fmi_type == "ModelExchange":
        assert np.allclose(change_times(result, "phase"), [1, 2], atol=EVENT_TIME_TOLERANCE)
    t = result["time"]
    assert np.abs(result["x"] - np.interp(t, [0, 1, 2, 4], [0, 1, 3, 3])).max() < 2 * EVENT_TIME_TOLERANCE
    assert result["phase"][-1] == 3  # Stop
    assert abs(result["x"][-1] - 3) < 2 * EVENT_TIME_TOLERANCE


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_integer_mode_set_in_a_when_drives_a_state(built, fmi_type, options):
    result = run(built("Mode"), fmi_type, options, 4.0, ["mode", "y"])
    if fmi_type == "ModelExchange":
        assert np.allclose(change_times(result, "mode"), [1], atol=EVENT_TIME_TOLERANCE)
    t = result["time"]
    assert np.abs(result["y"] - 2 * np.maximum(t - 1, 0)).max() < 2 * EVENT_TIME_TOLERANCE


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_time_relation_after_steady_state_initialization(built, fmi_type, options):
    result = run(built("StepAfterSteady"), fmi_type, options, 3.0, ["x", "u"])
    assert np.allclose(change_times(result, "u"), [0.5], atol=EVENT_TIME_TOLERANCE)
    t = result["time"]
    expected = np.where(t > 0.5, 1 - np.exp(-(t - 0.5)), 0)
    assert np.abs(result["x"] - expected).max() < 1e-3  # CVODE at 1e-4


def test_time_relation_is_a_time_event_not_an_indicator(built):
    description = read_model_description(str(built("StepAfterSteady")))
    assert description.numberOfEventIndicators == 0


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_vector_when_condition_fires_on_each_element(built, fmi_type, options):
    result = run(built("VectorWhen"), fmi_type, options, 3.0, ["n", "t1", "t2"])
    assert result["n"][-1] == 2
    assert abs(result["t1"][-1] - 1) < EVENT_TIME_TOLERANCE
    assert abs(result["t2"][-1] - 2) < EVENT_TIME_TOLERANCE


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_relation_on_its_threshold_at_the_start(built, fmi_type, options):
    # x(0) = 0 and rising: x > 0 is false at the initialization and true from the event
    # iteration at t = 0 on (docs/fmus.md, events at thresholds)
    result = run(built("AtZero"), fmi_type, options, 2.0, ["b", "z", "t_fired"])
    assert result["b"][-1]
    assert result["t_fired"][-1] == 0  # the when fires in the event iteration after the initialization
    assert np.abs(result["z"] - result["time"]).max() < 2 * EVENT_TIME_TOLERANCE


@pytest.mark.parametrize("fmi_type, options", RUNS)
def test_non_strict_relation_falling_onto_its_threshold(built, fmi_type, options):
    # x >= 0.5 holds at x = 0.5 itself; falling, it is false from that event on
    result = run(built("Falling"), fmi_type, options, 1.0, ["above", "t_below"])
    assert not result["above"][-1]
    assert abs(result["t_below"][-1] - 0.5) < EVENT_TIME_TOLERANCE


def test_time_event_window_is_the_shells():
    shell = (Path(events.__file__).parent / "shell" / "fmi2_shell.c").read_text()
    window = float(re.search(r"#define TIME_EVENT_TOLERANCE ([0-9.eE+-]+)", shell).group(1))
    assert events.TIME_EVENT_WINDOW == window
