"""Summary figures of responses."""
from __future__ import annotations

import math

import numpy as np

from ip3d.cosim.metrics import scenario_summary, settling_time


def test_settling_time_of_a_first_order_decay():
    t = np.linspace(0, 5, 50001)
    # exp(-t/tau) enters the 2 % band at tau ln 50
    assert math.isclose(settling_time(t, np.exp(-t / 0.5)), 0.5 * math.log(50), abs_tol=2e-4)


def test_settling_time_is_nan_when_not_settled_and_start_when_always_inside():
    t = np.linspace(0, 1, 101)
    assert math.isnan(settling_time(t, np.sin(20 * t)))
    assert settling_time(t, np.zeros_like(t)) == 0.0


def test_scenario_summary_of_a_synthetic_step():
    from ip3d.cosim.master import Result

    t = np.linspace(0, 4, 4001)
    step = (t >= 2).astype(float) * 0.05
    after = np.clip(t - 2, 0, None)
    x = 0.05 * np.exp(-3 * t) * (t < 2) + step * (1 - np.exp(-4 * after) * (1 - 0.0))
    columns = {"rig.psi": 0.1 * np.exp(-t), "rig.theta": -0.05 * np.exp(-t), "rig.x": x, "rig.y": 0 * t,
               "controller.Vx": 3 * np.cos(t), "controller.Vy": -4 * np.exp(-t), "setpoints.x_ref": step,
               "setpoints.y_ref": 0 * t}
    s = scenario_summary(Result(t, columns, {}), [(2.0, {"x_ref": 0.05})])
    assert math.isclose(s["peak_tilt_deg"], math.degrees(0.1))
    assert s["peak_voltage_V"] == 4.0
    assert math.isclose(s["step_settling_time_s"], math.log(50) / 4, abs_tol=2e-3)
    assert s["step_overshoot_pct"] == 0.0
    assert math.isclose(s["final_cart_offset_mm"], 50 * math.exp(-8), rel_tol=1e-6)
