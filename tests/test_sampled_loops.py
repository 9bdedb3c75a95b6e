"""The sampled closed loops as monolithic hybrid FMUs (issue 10) agree with the
co-simulation of the Rig and controller FMUs with the 123 Hz camera block, and the rig's
limit switches are state events."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fmpy import simulate_fmu

from ip3d.cosim.scenario import load_scenario, run_scenario
from tests.conftest import ROOT

SCENARIOS = ROOT / "cosim" / "scenarios"
LATENCY = 0.00813  # the default scenarios' camera latency [s]
STEP_TIME = 4.0  # the default scenarios' x setpoint step [s]


@pytest.mark.parametrize("name, fmu", [("lqr", "ClosedLoopLQRSampled"), ("mrac", "ClosedLoopMRACSampled")])
def test_monolithic_sampled_loop_agrees_with_the_cosimulation(fmu_paths, systems, name, fmu):
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    scenario.sensor = dataclasses.replace(scenario.sensor, kind="ideal", camera_latency_s=LATENCY)
    scenario.duration = 6.0
    # In Co-Simulation a sample at a communication point ends the step that reaches it,
    # with that step's inputs: the monolithic FMU's computer reads a setpoint set at
    # t = 4.0 at its tick of 4.001, where the co-simulation's controller (direct
    # feedthrough from x_ref) sees it at 4.0. The co-simulation's step is put one
    # communication step later, so that both answer it from the same tick on.
    (time, values), = scenario.setpoints
    assert time == STEP_TIME
    scenario.setpoints = [(STEP_TIME + scenario.step, values)]
    cosimulated = run_scenario(scenario)
    assert cosimulated.outcome == "complete"

    x_ref = np.array([(0.0, 0.0, 0.0), (STEP_TIME, 0.0, 0.0), (STEP_TIME, values["x_ref"], 0.0), (10.0, values["x_ref"], 0.0)],
                     dtype=[("time", float), ("x_ref", float), ("y_ref", float)])
    mono = simulate_fmu(str(fmu_paths[fmu]), stop_time=6.0, output_interval=scenario.step, input=x_ref,
                        start_values={"camera_latency": LATENCY},  # V_max: the models' default on both sides
                        relative_tolerance=1e-8)
    assert np.allclose(mono["time"], cosimulated.time, atol=1e-9)
    for cosim_name, mono_name, tolerance in (("rig.psi", "psi", 2e-6), ("rig.theta", "theta", 2e-6),
                                            ("rig.x", "x", 2e-6), ("rig.y", "y", 2e-6)):
        difference = np.abs(cosimulated[cosim_name] - mono[mono_name]).max()
        assert difference < tolerance, (cosim_name, difference)
    # the held voltages: the same at every tick (up to the integrators' tolerance)
    assert np.abs(cosimulated["controller.Vx"] - mono["Vx"]).max() < 2e-3
    # and the loop did what the scenario expects: balanced, at the new setpoint
    assert np.abs(mono["psi"]).max() < np.radians(10)
    assert mono["x"][-1] == pytest.approx(values["x_ref"], abs=2e-3)


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_end_stops_close_the_limit_switch_and_stop_the_drive(fmu_paths, fmi_type):
    result = simulate_fmu(str(fmu_paths["RigWithEndStops"]), fmi_type=fmi_type, stop_time=3.0,
                          output_interval=1e-3, start_values={"Vx": 12.0, "Vy": -12.0},
                          output=["x", "x_dot", "y", "limit_x_pos", "limit_x_neg", "limit_y_neg"])
    pressed = result["limit_x_pos"].astype(bool)
    first = np.argmax(pressed)
    # the switch closes where the cart reaches +0.3 m, not before
    assert result["x"][first] >= 0.3 - 1e-9 and not pressed[result["x"] < 0.3 - 1e-9].any()
    # then the drive gets no voltage towards it: the cart coasts to rest (x' = -a_x x')
    assert pressed[first:].all() and abs(result["x_dot"][-1]) < 1e-6
    assert 0.3 < result["x"][-1] < 0.35
    assert not result["limit_x_neg"].any()
    assert result["limit_y_neg"][-1] and result["y"][-1] < -0.3
