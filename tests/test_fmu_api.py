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


# The Cart under constant voltages has a closed-form solution: each axis is
# v' = -a v + b V, x' = v from rest, so v = v_inf (1 - exp(-a t)) with v_inf = b V / a.
CART_AXES = {"x": (14.0056, 0.3375, 2.0), "y": (25.0, 0.5975, -3.0)}  # a [1/s], b [m/(s2.V)], V [V]


def _cart_errors(fmu_paths, **options):
    """Largest error of the Cart's positions [m] and velocities [m/s] over 1 s against
    the closed form; and the run."""
    start_values = {"Vx": CART_AXES["x"][2], "Vy": CART_AXES["y"][2], **options.pop("start_values", {})}
    run = simulate_fmu(str(fmu_paths["Cart"]), stop_time=1.0, output_interval=0.02, start_values=start_values,
                       output=["x", "x_dot", "y", "y_dot"], **options)
    t = run["time"]
    position_error = velocity_error = 0.0
    for axis, (a, b, V) in CART_AXES.items():
        v_inf = b * V / a
        position_error = max(position_error, np.abs(run[axis] - v_inf * (t - (1 - np.exp(-a * t)) / a)).max())
        velocity_error = max(velocity_error, np.abs(run[f"{axis}_dot"] - v_inf * (1 - np.exp(-a * t))).max())
    return position_error, velocity_error, run


@pytest.mark.paper
def test_fixed_step_rk4_converges_with_order_four(fmu_paths):
    steps = (0.0025, 0.00125, 0.000625)  # 8, 16, 32 equal steps per 20 ms communication step
    errors = [_cart_errors(fmu_paths, start_values={"solver.fixed_step": h})[1] for h in steps]
    # halving h divides a fourth-order method's error by 2^4 = 16; the next term of the
    # error expansion, of relative size a h <= 0.07 here, moves the ratio by a few per cent
    # (measured 16.4 and 16.2); an order-3 or order-5 method would give 8 or 32
    for coarse, fine in zip(errors, errors[1:]):
        assert 15.0 < coarse / fine < 17.5, errors


@pytest.mark.paper
def test_fixed_step_rk4_is_the_classical_method_exactly(fmu_paths):
    # For v' = -a (v - v_inf), each classical RK4 step multiplies v - v_inf by its stability
    # polynomial R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 at z = -a h: after n steps the FMU's
    # velocity is v_inf (1 - R(-a h)^n), to rounding (another RK4 tableau gives another R)
    h = 0.0025
    _, _, run = _cart_errors(fmu_paths, start_values={"solver.fixed_step": h})
    n = np.round(run["time"] / h)
    for axis, (a, b, V) in CART_AXES.items():
        z = -a * h
        R = 1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24
        v_inf = b * V / a
        np.testing.assert_allclose(run[f"{axis}_dot"], v_inf * (1 - R ** n), rtol=0, atol=1e-13 * abs(v_inf))


@pytest.mark.paper
def test_tolerance_controls_the_adaptive_error(fmu_paths):
    tolerances = (1e-6, 1e-8, 1e-10)
    errors = [_cart_errors(fmu_paths, relative_tolerance=tol)[:2] for tol in tolerances]
    speed = max(abs(b * V / a) for a, b, V in CART_AXES.values())  # the largest velocity [m/s]
    for tol, (position_error, velocity_error) in zip(tolerances, errors):
        # over this 1 s non-stiff run the global error stays below the requested relative
        # tolerance of the largest value (measured: 0.2 tol for the velocities)
        assert velocity_error < tol * speed, (tol, velocity_error)
        assert position_error < tol * speed * 1.0, (tol, position_error)  # |x| < speed * 1 s
    # Dormand-Prince with error-per-step control and local extrapolation: the step size
    # goes as tol^(1/5), the local error of the fifth-order result as h^6, so the global
    # error is proportional to tol; over two decades each, the velocity error's ratio is
    # 100 for slope 1 (measured 88 and 98); the band admits slopes 0.85 to 1.15
    for (_, coarse), (_, fine) in zip(errors, errors[1:]):
        assert 10 ** 1.7 < coarse / fine < 10 ** 2.3, errors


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
