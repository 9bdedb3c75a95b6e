"""FMU state save/restore/serialize, reset, the fixed-step option, and ModelStructure."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave


@pytest.fixture()
def rig(fmu_paths, tmp_path):
    md = read_model_description(str(fmu_paths["Rig"]))
    unzipdir = extract(str(fmu_paths["Rig"]), str(tmp_path / "rig"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="Rig", instanceName="rig")
    fmu.instantiate()
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    yield fmu, vrs
    fmu.freeInstance()


def start(fmu, vrs, **values):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in values.items():
        fmu.setReal([vrs[name]], [value])
    fmu.exitInitializationMode()


def run(fmu, vrs, t0, steps, h=1e-3):
    outputs = [vrs[n] for n in ("psi", "x", "theta", "y")]
    t = t0
    for _ in range(steps):
        fmu.doStep(t, h)
        t += h
    return t, np.array(fmu.getReal(outputs))


def test_get_set_and_serialized_state_reproduce_the_trajectory(rig):
    fmu, vrs = rig
    start(fmu, vrs, psi_0=0.05, theta_0=0.02, Vx=1.0)
    t, _ = run(fmu, vrs, 0.0, 100)
    saved = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(saved)
    t_end, reference = run(fmu, vrs, t, 200)

    fmu.setFMUstate(saved)
    _, again = run(fmu, vrs, t, 200)
    np.testing.assert_array_equal(again, reference)

    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    _, from_bytes = run(fmu, vrs, t, 200)
    np.testing.assert_array_equal(from_bytes, reference)
    fmu.freeFMUstate(saved)
    fmu.freeFMUstate(restored)


def test_reset_gives_a_fresh_instance(rig):
    fmu, vrs = rig
    start(fmu, vrs, psi_0=0.05, Vx=2.0)
    _, first = run(fmu, vrs, 0.0, 150)
    fmu.reset()
    start(fmu, vrs, psi_0=0.05, Vx=2.0)
    _, second = run(fmu, vrs, 0.0, 150)
    np.testing.assert_array_equal(first, second)


def test_fixed_step_rk4_agrees_with_the_adaptive_integrator(fmu_paths):
    common = dict(stop_time=1.0, output_interval=1e-3, output=["psi", "theta"],
                  start_values={"psi_0": 0.05, "theta_0": -0.02, "Vx": 1.0})
    adaptive = simulate_fmu(str(fmu_paths["Rig"]), relative_tolerance=1e-10, **common)
    common["start_values"] = {**common["start_values"], "solver.fixed_step": 1e-3}
    fixed = simulate_fmu(str(fmu_paths["Rig"]), **common)
    scale = np.abs(adaptive["psi"]).max()
    error = np.abs(fixed["psi"] - adaptive["psi"]).max() / scale
    # RK4 at h = 1 ms on dynamics of at most ~25 1/s: error of order (25 h)^4 / 120
    assert 0 < error < 1e-6


def test_tolerance_controls_the_adaptive_error(fmu_paths):
    common = dict(stop_time=1.0, output_interval=0.1, output=["psi"],
                  start_values={"psi_0": 0.05, "theta_0": -0.02, "Vx": 1.0})
    exact = simulate_fmu(str(fmu_paths["Rig"]), relative_tolerance=1e-12, **common)["psi"]
    errors = [np.abs(simulate_fmu(str(fmu_paths["Rig"]), relative_tolerance=tol, **common)["psi"] - exact).max()
              for tol in (1e-4, 1e-8)]
    assert errors[1] < errors[0]


def test_model_structure_dependencies_are_exact(fmu_paths):
    md = read_model_description(str(fmu_paths["Rig"]))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["psi"] == ["pendulum.psi"]
    assert deps["X_B"] == ["cart.x", "pendulum.psi", "pendulum.theta"]
    derivative = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.derivatives}
    assert derivative["der(cart.x_dot)"] == ["Vx", "cart.x_dot"]
    initial = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.initialUnknowns}
    assert initial["pendulum.psi"] == ["psi_0"]
    assert initial["cart.a_x"] == ["a_x"]
