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
    restarts: int = 0  # intervals of unknown voltage (lost telemetry) the fit restarted after


def _simulate(a, b, v0, starts, t, position, V, restarts):
    """Positions [m] predicted sample by sample from the initial velocity ``v0``; at each
    restart the position and velocity are the next pair of free parameters in ``starts``
    (free, not the measured position: a single encoder reading is off by its quantization)."""
    x = np.empty_like(t)
    x[0] = position[0]
    v = v0
    free = iter(starts)
    for k in range(len(t) - 1):
        if restarts[k + 1]:
            x[k + 1] = position[k + 1] + next(free)
            v = next(free)
            continue
        dt = t[k + 1] - t[k]
        e = np.exp(-a * dt)
        g = (1 - e) / a
        x[k + 1] = x[k] + v * g + (b / a) * V[k] * (dt - g)
        v = e * v + (b / a) * (1 - e) * V[k]
    return x


def fit_axis(t, position, voltage, restarts=None) -> AxisFit:
    """Fit a and b of one axis to positions [m] under voltages [V] held per sample.

    Parameters
    ----------
    t, position, voltage : array_like, shape (n,)
        Sample times [s], positions [m] and the voltage [V] held over (t[k], t[k+1]].
    restarts : array_like of bool, shape (n,), optional
        True at k when the voltage over (t[k-1], t[k]] is unknown (telemetry lost while
        the voltage changed): the prediction restarts there with a position and a
        velocity fitted as extra parameters.
    """
    t, position, voltage = (np.asarray(a, dtype=float) for a in (t, position, voltage))
    restarts = np.zeros(len(t), dtype=bool) if restarts is None else np.asarray(restarts, dtype=bool)
    good = np.isfinite(t) & np.isfinite(position) & np.isfinite(voltage)
    if not good.all():  # a dropped row hides the voltage over its interval: restart after it
        restarts = restarts | np.concatenate([[False], ~good[:-1]])
    t, position, voltage, restarts = t[good], position[good], voltage[good], restarts[good]
    restarts[0] = False
    if len(t) < 50 or np.ptp(voltage) == 0:
        raise ValueError(f"need at least 50 samples with voltage steps (got {len(t)}, "
                         f"voltage range {np.ptp(voltage) if len(voltage) else 0:g} V)")
    n_restarts = int(restarts.sum())

    def residual(p):
        return _simulate(p[0], p[1], p[2], p[3:], t, position, voltage, restarts) - position

    # initial guess: a from a typical DC motor table, b from the steady velocity; the
    # restarts' positions are offsets from the measured one [m]
    x0 = [10.0, 0.5, 0.0] + [0.0] * (2 * n_restarts)
    lower = [1e-3] + [-np.inf] * (2 + 2 * n_restarts)
    solution = least_squares(residual, x0=x0, bounds=(lower, [1e4] + [np.inf] * (2 + 2 * n_restarts)),
                             x_scale=[10.0, 0.5, 0.1] + [1e-4, 0.1] * n_restarts)
    rms = float(np.sqrt(np.mean(solution.fun ** 2)))
    return AxisFit(float(solution.x[0]), float(solution.x[1]), rms, len(t), n_restarts)


def identify_log(log: dict) -> dict:
    """Fits of both axes from a bridge log (columns time, x_m, y_m, Vx_applied, Vy_applied).

    With the rig's own timestamps (``rig_time``, from the telemetry) the samples are the
    rig's: one per telemetry packet (the bridge may log a packet twice or miss one), and
    the voltage a packet reports is the one applied over the interval that ended with it.
    With the telemetry's sequence numbers (``rig_seq``) the packets the log missed are
    known: where the voltage changed across them, the voltage over that interval is
    unknown and the fit restarts after it (see `fit_axis`).
    """
    restarts = None
    if "rig_time" in log and np.isfinite(log["rig_time"]).any():
        log = {k: v for k, v in log.items() if k != "units"}
        seq = log.get("rig_seq")
        has_seq = seq is not None and np.isfinite(seq).all() and (seq >= 0).all()
        if has_seq:  # one row per packet, in the rig's order (the 16-bit number unwrapped)
            seq = np.unwrap(seq, period=65536)
            keep = np.concatenate([[True], np.diff(seq) > 0])
        else:
            keep = np.concatenate([[True], np.diff(log["rig_time"]) > 0])
        log = {k: v[keep] for k, v in log.items()}
        log["time"] = log["rig_time"]
        if has_seq:
            # packets lost before row k: the voltage over (k-1, k] is known only if the
            # voltages reported at k-1 and k agree (a step program changes it seldom)
            lost = np.concatenate([[False], np.diff(seq[keep]) > 1])
            restarts = {voltage: lost & np.concatenate([[False], np.diff(log[voltage]) != 0])
                        for voltage in ("Vx_applied", "Vy_applied")}
        for voltage in ("Vx_applied", "Vy_applied"):  # V[k] is applied over (k, k+1]: shift back
            log[voltage] = np.append(log[voltage][1:], log[voltage][-1])
    fits = {}
    for axis, voltage in (("x", "Vx_applied"), ("y", "Vy_applied")):
        if f"{axis}_m" not in log or voltage not in log:
            raise ValueError(f"the log has no '{axis}_m' or '{voltage}' column")
        if np.nanmax(np.abs(log[voltage])) == 0:
            continue  # this axis was not stepped
        fits[axis] = fit_axis(log["time"], log[f"{axis}_m"], log[voltage], None if restarts is None else restarts[voltage])
    if not fits:
        raise ValueError("no voltage steps in the log")
    return fits
