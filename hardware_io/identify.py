"""``ip3d identify LOG``: the cart model of paper section 3 from a log of voltage steps.

Each axis is ``v' = -a v + b V``. With the voltage held over each logged cycle (as the
drives apply it), the position over one cycle of length dt is exactly

    v(k+1) = e v(k) + (b/a)(1 - e) V(k),  e = exp(-a dt)
    x(k+1) = x(k) + v(k)(1 - e)/a + (b/a) V(k) (dt - (1 - e)/a)

and (a, b, v0) are fitted by least squares to the logged encoder positions (which is
robust to the encoders' quantization, unlike differentiating them).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = ["AxisFit", "fit_axis", "identify_log"]


@dataclass(frozen=True)
class AxisFit:
    a: float  # [1/s]
    b: float  # [m/(s2.V)]
    rms_m: float
    samples: int


def _simulate(a, b, v0, x0, t, V):
    x = np.empty_like(t)
    x[0] = x0
    v = v0
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        e = np.exp(-a * dt)
        g = (1 - e) / a
        x[k + 1] = x[k] + v * g + (b / a) * V[k] * (dt - g)
        v = e * v + (b / a) * (1 - e) * V[k]
    return x


def fit_axis(t, position, voltage) -> AxisFit:
    """Fit a and b of one axis to positions [m] under voltages [V] held per sample."""
    t, position, voltage = (np.asarray(a, dtype=float) for a in (t, position, voltage))
    good = np.isfinite(t) & np.isfinite(position) & np.isfinite(voltage)
    t, position, voltage = t[good], position[good], voltage[good]
    if len(t) < 50 or np.ptp(voltage) == 0:
        raise ValueError(f"need at least 50 samples with voltage steps (got {len(t)}, "
                         f"voltage range {np.ptp(voltage) if len(voltage) else 0:g} V)")

    def residual(p):
        return _simulate(p[0], p[1], p[2], position[0], t, voltage) - position

    # initial guess: a from a typical DC motor table, b from the steady velocity
    solution = least_squares(residual, x0=[10.0, 0.5, 0.0], bounds=([1e-3, -np.inf, -np.inf], [1e4, np.inf, np.inf]),
                             x_scale=[10.0, 0.5, 0.1])
    rms = float(np.sqrt(np.mean(solution.fun ** 2)))
    return AxisFit(float(solution.x[0]), float(solution.x[1]), rms, len(t))


def identify_log(log: dict) -> dict:
    """Fits of both axes from a bridge log (columns time, x_m, y_m, Vx_applied, Vy_applied).

    With the rig's own timestamps (``rig_time``, from the telemetry) the samples are the
    rig's: one per telemetry packet (the bridge may log a packet twice or miss one), and
    the voltage a packet reports is the one applied over the interval that ended with it.
    """
    if "rig_time" in log and np.isfinite(log["rig_time"]).any():
        t = log["rig_time"]
        keep = np.concatenate([[True], np.diff(t) > 0])
        log = {k: v[keep] for k, v in log.items() if k != "units"}
        log["time"] = log["rig_time"]
        for voltage in ("Vx_applied", "Vy_applied"):  # V[k] is applied over (k, k+1]: shift back
            log[voltage] = np.append(log[voltage][1:], log[voltage][-1])
    fits = {}
    for axis, voltage in (("x", "Vx_applied"), ("y", "Vy_applied")):
        if f"{axis}_m" not in log or voltage not in log:
            raise ValueError(f"the log has no '{axis}_m' or '{voltage}' column")
        if np.nanmax(np.abs(log[voltage])) == 0:
            continue  # this axis was not stepped
        fits[axis] = fit_axis(log["time"], log[f"{axis}_m"], log[voltage])
    if not fits:
        raise ValueError("no voltage steps in the log")
    return fits
