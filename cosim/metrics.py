"""Summary figures of a step or regulation response."""
from __future__ import annotations

import numpy as np

__all__ = ["settling_time", "response_summary"]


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
        settled by the end).
    """
    time, deviation = np.asarray(time), np.abs(np.asarray(signal) - target)
    limit = band * deviation.max()
    outside = np.nonzero(deviation > limit)[0]
    if len(outside) == 0:
        return float(time[0])
    last = outside[-1]
    return float(time[last + 1]) if last + 1 < len(time) else float("nan")


def response_summary(result) -> dict:
    """Peak tilt, 2 % settling times, peak |V| and final cart offset of a closed-loop run.

    ``result`` maps ``time``, ``psi``, ``theta`` [rad], ``x``, ``y`` [m] (deviations from the
    setpoint) and ``Vx``, ``Vy`` [V] to arrays.
    """
    t = result["time"]
    tilt = np.hypot(result["psi"], result["theta"])
    return {
        "peak_tilt_deg": float(np.degrees(np.abs(np.concatenate([result["psi"], result["theta"]])).max())),
        "settling_time_tilt_s": settling_time(t, tilt),
        "settling_time_cart_s": max(settling_time(t, result["x"]), settling_time(t, result["y"])),
        "peak_voltage_V": float(np.abs(np.concatenate([result["Vx"], result["Vy"]])).max()),
        "final_cart_offset_mm": float(1e3 * np.hypot(result["x"][-1], result["y"][-1])),
    }
