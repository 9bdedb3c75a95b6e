"""The plant FMUs against an independent integration of the paper's equations.

The reference right-hand sides are written here from paper sections 2 and 3, not taken
from the model code: the two Lagrange equations are solved for the second derivatives as
a 2x2 linear system with numpy, the cart is the identified first-order velocity model.
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

pytestmark = pytest.mark.paper  # the paper's plant, on purpose

L, G = 0.5, 9.81
A_X, B_X, A_Y, B_Y, V_MAX = 14.0056, 0.3375, 25.0, 0.5975, 24.0  # V_max: Plant.drive_limit
T_END = 1.0
TIMES = np.linspace(0.0, T_END, 1001)


def rod_accelerations(psi, theta, psi_d, theta_d, x_dd, y_dd):
    """psi'' and theta'' from the paper's two equations, as a linear system in them."""
    matrix = np.array([[L * np.cos(theta) ** 2, 0.0], [0.0, L]])
    rhs = np.array([
        -(np.cos(theta) * np.cos(psi) * x_dd - 2 * L * np.sin(theta) * np.cos(theta) * theta_d * psi_d
          - G * np.sin(psi) * np.cos(theta)),
        -(-np.sin(theta) * np.sin(psi) * x_dd + np.cos(theta) * y_dd
          + L * np.sin(theta) * np.cos(theta) * psi_d ** 2 - G * np.sin(theta) * np.cos(psi)),
    ])
    return np.linalg.solve(matrix, rhs)


def reference(rhs, x0):
    solution = solve_ivp(rhs, (0, T_END), x0, t_eval=TIMES, method="DOP853", rtol=1e-12, atol=1e-14)
    assert solution.success
    return solution.y


def fmu_run(path, fmi_type, start_values, outputs):
    return simulate_fmu(str(path), fmi_type=fmi_type, stop_time=T_END, output_interval=1e-3,
                        start_values=start_values, output=outputs, relative_tolerance=1e-11)


def assert_close(result, names, expected):
    for name, ref in zip(names, expected):
        scale = np.abs(ref).max()
        error = np.abs(result[name] - ref).max() / scale
        assert error < 1e-6, f"{name}: relative error {error:.2e}"


FMI_TYPES = ["CoSimulation", "ModelExchange"]


@pytest.mark.parametrize("fmi_type", FMI_TYPES)
def test_pendulum_released_from_tilt_with_cart_acceleration(fmu_paths, fmi_type):
    x_dd, y_dd = 0.4, -0.3

    def rhs(t, s):
        psi, psi_d, theta, theta_d = s
        psi_dd, theta_dd = rod_accelerations(psi, theta, psi_d, theta_d, x_dd, y_dd)
        return [psi_d, psi_dd, theta_d, theta_dd]

    names = ["psi", "psi_dot", "theta", "theta_dot"]
    expected = reference(rhs, [0.08, 0.0, -0.05, 0.0])
    result = fmu_run(fmu_paths["Pendulum3D"], fmi_type,
                     {"psi_0": 0.08, "theta_0": -0.05, "x_ddot": x_dd, "y_ddot": y_dd}, names + ["Z_B"])
    assert_close(result, names, expected)
    assert np.abs(expected[0]).max() > 0.5  # the rod really falls: a large-angle test
    np.testing.assert_allclose(result["Z_B"], L * np.cos(result["theta"]) * np.cos(result["psi"]), rtol=1e-12)


@pytest.mark.parametrize("fmi_type", FMI_TYPES)
def test_cart_voltage_steps_with_saturation(fmu_paths, fmi_type):
    vx, vy = 5.0, -30.0  # vy beyond V_max: the drive delivers -24 V

    def rhs(t, s):
        x, x_d, y, y_d = s
        return [x_d, -A_X * x_d + B_X * np.clip(vx, -V_MAX, V_MAX), y_d, -A_Y * y_d + B_Y * np.clip(vy, -V_MAX, V_MAX)]

    names = ["x", "x_dot", "y", "y_dot"]
    expected = reference(rhs, [0.01, 0.0, -0.02, 0.0])
    result = fmu_run(fmu_paths["Cart"], fmi_type, {"Vx": vx, "Vy": vy, "x_0": 0.01, "y_0": -0.02}, names)
    assert_close(result, names, expected)
    assert result["y_dot"][-1] == pytest.approx(-B_Y * V_MAX / A_Y, rel=1e-6)


@pytest.mark.parametrize("fmi_type", FMI_TYPES)
def test_rig_tilt_and_voltage_steps(fmu_paths, fmi_type):
    vx, vy = 3.0, -2.0

    def rhs(t, s):
        psi, psi_d, x, x_d, theta, theta_d, y, y_d = s
        x_dd = -A_X * x_d + B_X * vx
        y_dd = -A_Y * y_d + B_Y * vy
        psi_dd, theta_dd = rod_accelerations(psi, theta, psi_d, theta_d, x_dd, y_dd)
        return [psi_d, psi_dd, x_d, x_dd, theta_d, theta_dd, y_d, y_dd]

    names = ["psi", "psi_dot", "x", "x_dot", "theta", "theta_dot", "y", "y_dot"]
    x0 = [0.05, 0.0, 0.02, 0.0, -0.04, 0.0, -0.01, 0.0]
    expected = reference(rhs, x0)
    result = fmu_run(fmu_paths["Rig"], fmi_type, {"psi_0": 0.05, "theta_0": -0.04, "x_0": 0.02, "y_0": -0.01,
                                                  "Vx": vx, "Vy": vy}, names + ["X_B", "Y_B"])
    assert_close(result, names, expected)
    np.testing.assert_allclose(result["X_B"], result["x"] + L * np.cos(result["theta"]) * np.sin(result["psi"]), rtol=1e-12)
    np.testing.assert_allclose(result["Y_B"], result["y"] + L * np.sin(result["theta"]), rtol=1e-12)
