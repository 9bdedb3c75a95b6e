"""Summary figures of responses."""
from __future__ import annotations

import math

import numpy as np

from cosim.metrics import response_summary, settling_time


def test_settling_time_of_a_first_order_decay():
    t = np.linspace(0, 5, 50001)
    # exp(-t/tau) enters the 2 % band at tau ln 50
    assert math.isclose(settling_time(t, np.exp(-t / 0.5)), 0.5 * math.log(50), abs_tol=2e-4)


def test_settling_time_is_nan_when_not_settled_and_start_when_always_inside():
    t = np.linspace(0, 1, 101)
    assert math.isnan(settling_time(t, np.sin(20 * t)))
    assert settling_time(t, np.zeros_like(t)) == 0.0


def test_response_summary_figures():
    t = np.linspace(0, 2, 2001)
    r = {"time": t, "psi": 0.1 * np.exp(-t), "theta": -0.05 * np.exp(-t), "x": 0.02 * np.exp(-2 * t),
         "y": 0 * t, "Vx": 3 * np.cos(t), "Vy": -4 * np.exp(-t)}
    s = response_summary(r)
    assert math.isclose(s["peak_tilt_deg"], math.degrees(0.1))
    assert s["peak_voltage_V"] == 4.0
    assert math.isclose(s["final_cart_offset_mm"], 20 * math.exp(-4), rel_tol=1e-9)
