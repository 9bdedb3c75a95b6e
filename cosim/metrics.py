"""Summary figures of a step or regulation response."""
from __future__ import annotations

import numpy as np

__all__ = ["settling_time", "scenario_summary"]


def settling_time(time, signal, target=0.0, band=0.02):
    """Time after which ``signal`` stays within ``band`` x its largest deviation from ``target``.

    Parameters
    ----------
    time, signal : array_like, shape (n,)
    target : float
        Final value the signal settles to.
    band : float
        Fraction of the largest deviation (0.02: the 2 % settling time).

    Returns
    -------
    float
        Settling time [s] (``time[0]`` if the signal never leaves the band, NaN if it has not
        settled by the end or there are no samples).
    """
    time, deviation = np.asarray(time), np.abs(np.asarray(signal) - target)
    if len(time) == 0:
        return float("nan")
    limit = band * deviation.max()
    outside = np.nonzero(deviation > limit)[0]
    if len(outside) == 0:
        return float(time[0])
    last = outside[-1]
    return float(time[last + 1]) if last + 1 < len(time) else float("nan")


def scenario_summary(result, setpoint_steps=()) -> dict:
    """Figures of a co-simulated scenario: the one run summary, of ``ip3d simulate``'s
    ``summary.json`` and of the references' ``NAME.json`` (:mod:`ip3d.cosim.references`).

    The start transient is measured up to the first setpoint step; after it, the 2 %
    settling time and the overshoot of the stepped cart axis, relative to the step size.
    A run that ended early (it fell, it failed) gives the figures of the part it ran.

    Parameters
    ----------
    result : ip3d.cosim.master.Result
        At least ``rig.psi``, ``rig.theta``, ``rig.x``, ``rig.y``, ``controller.Vx``,
        ``controller.Vy``; ``setpoints.x_ref`` / ``setpoints.y_ref`` if the run has
        setpoints (else 0), the ``camera.*`` truth signals of the vision sensor if any.
    setpoint_steps : sequence of (float, dict)
        The scenario's setpoint steps (time [s], changed setpoints).

    Returns
    -------
    dict
        ``peak_tilt_deg``, ``settling_time_tilt_s``, ``settling_time_cart_s``,
        ``peak_voltage_V``, ``final_cart_offset_mm`` (distance of the cart from its
        setpoint at the end); with a step ``step_settling_time_s`` and
        ``step_overshoot_pct``; with the vision sensor ``vision_angle_error_rms_deg``,
        ``vision_angle_error_max_deg`` and ``vision_lost_fraction``. NaN for a signal
        that has not settled; empty for a run without a communication point.
    """
    t = result.time
    if len(t) == 0:  # a run that failed before its first communication point
        return {}
    x_ref = result.columns.get("setpoints.x_ref", np.zeros_like(t))
    y_ref = result.columns.get("setpoints.y_ref", np.zeros_like(t))
    dx, dy = result["rig.x"] - x_ref, result["rig.y"] - y_ref
    psi, theta = result["rig.psi"], result["rig.theta"]
    t_step = min((s[0] for s in setpoint_steps), default=t[-1] + 1)
    before = t < t_step
    summary = {
        "peak_tilt_deg": float(np.degrees(np.abs(np.concatenate([psi, theta])).max())),
        "settling_time_tilt_s": settling_time(t[before], np.hypot(psi, theta)[before]),
        # NaN (not settled on one axis) wins: the builtin max would drop it depending on the order
        "settling_time_cart_s": float(np.max([settling_time(t[before], dx[before]), settling_time(t[before], dy[before])])),
        "peak_voltage_V": float(np.abs(np.concatenate([result["controller.Vx"], result["controller.Vy"]])).max()),
        "final_cart_offset_mm": float(1e3 * np.hypot(dx[-1], dy[-1])),
    }
    if "camera.psi_true" in result.columns:  # the vision sensor: measured against true angles
        ok = result["camera.vision_ok"] > 0.5
        errors = np.concatenate([(result["camera.psi_m"] - result["camera.psi_true"])[ok],
                                 (result["camera.theta_m"] - result["camera.theta_true"])[ok]])
        summary["vision_angle_error_rms_deg"] = float(np.degrees(np.sqrt(np.mean(errors ** 2)))) if len(errors) else float("nan")
        summary["vision_angle_error_max_deg"] = float(np.degrees(np.abs(errors).max())) if len(errors) else float("nan")
        summary["vision_lost_fraction"] = float(1.0 - ok.mean())
    if setpoint_steps:
        time_of_step, change = setpoint_steps[0]
        axis = "x" if "x_ref" in change else "y"
        after = t >= time_of_step
        if not after.any():  # the run ended before the step
            return summary
        position = result[f"rig.{axis}"][after]
        reference = (x_ref if axis == "x" else y_ref)[after]
        size = reference[-1] - position[0]
        if abs(size) > 0:
            summary["step_settling_time_s"] = settling_time(t[after], position - reference[-1]) - time_of_step
            summary["step_overshoot_pct"] = float(100 * max(0.0, (position - reference[-1]).max() / size
                                                   if size > 0 else (reference[-1] - position).max() / -size))
    return summary
