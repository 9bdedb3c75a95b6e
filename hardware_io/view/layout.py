"""What the live view's page shows of a run: the record's columns, the plots and their
traces, the figures counted and the overlay of the camera frame.

A layout is plain JSON (the server passes it to the page as it is): ``columns`` (the
record's values in order, ``time`` first), ``sent`` (the columns the page gets), ``plots``
(each a title, a unit and traces: a column times ``scale``, or a ``constant``), ``stats``
(the columns of the period, the deadline misses and the latency), ``axes`` (the
calibration's x and y axes in image pixels) and what the page says about the frame.
"""
from __future__ import annotations

import math

__all__ = ["bridge_layout", "rig_layout", "image_axes", "AXIS_LENGTH_M"]

AXIS_LENGTH_M = 0.05  # [m] the calibration axes drawn on the frame (a 5 cm arrow from the sheet's centre)
DEG = 180 / math.pi


def _trace(column: str, label: str, scale: float, dash: bool = False) -> dict:
    return {"column": column, "label": label, "scale": scale, "dash": dash}


def image_axes(to_image) -> dict | None:
    """The world origin and the ends of the x and y axes (:data:`AXIS_LENGTH_M`) in the plane
    of the upright sphere, in image pixels [u, v]; ``to_image(xs, ys)`` -> (us, vs) maps
    points of that plane (a calibration's, or the virtual camera's projection). None
    without a map, or where it gives no finite point."""
    if to_image is None:
        return None
    u, v = to_image([0.0, AXIS_LENGTH_M, 0.0], [0.0, 0.0, AXIS_LENGTH_M])
    points = [[float(a), float(b)] for a, b in zip(u, v)]
    if not all(math.isfinite(c) for p in points for c in p):
        return None
    return {"origin": points[0], "x": points[1], "y": points[2], "length_m": AXIS_LENGTH_M}


def bridge_layout(columns, setpoint, to_image=None, frames: str = "") -> dict:
    """The bridge's page: the measured and estimated angles, the cart and its setpoint
    (``setpoint``: x_ref, y_ref [m] the controller is given), the commanded voltages.

    ``to_image``: the calibration's map of the sphere's plane to the image (the axes drawn);
    ``frames``: why there is no camera frame ('' when the loop hands frames over)."""
    plots = [
        {"title": "Rod angles", "unit": "deg", "traces": [
            _trace("psi_m", "psi measured", DEG), _trace("psi_hat", "psi estimate", DEG, True),
            _trace("theta_m", "theta measured", DEG), _trace("theta_hat", "theta estimate", DEG, True)]},
        {"title": "Cart (encoders)", "unit": "cm", "traces": [
            _trace("x_m", "x", 100), {"constant": setpoint[0] * 100, "label": "x setpoint", "dash": True},
            _trace("y_m", "y", 100), {"constant": setpoint[1] * 100, "label": "y setpoint", "dash": True}]},
        {"title": "Drive voltages (commanded)", "unit": "V", "traces": [
            _trace("Vx_cmd", "Vx", 1), _trace("Vy_cmd", "Vy", 1)]},
    ]
    return _layout("ip3d bridge", columns, plots, to_image, frames, stop=True,
                   stats={"period": "period", "miss": "deadline_miss", "latency": "sensor_to_command"})


def rig_layout(columns, to_image=None, frames: str = "") -> dict:
    """The virtual rig's page: the plant's true angles and cart, the voltages applied;
    the frame's circle is where the sphere truly is (the camera's projection)."""
    plots = [
        {"title": "Rod angles (the plant's)", "unit": "deg", "traces": [
            _trace("psi", "psi", DEG), _trace("theta", "theta", DEG)]},
        {"title": "Cart (the plant's)", "unit": "cm", "traces": [_trace("x", "x", 100), _trace("y", "y", 100)]},
        {"title": "Drive voltages (applied)", "unit": "V", "traces": [
            _trace("Vx", "Vx", 1), _trace("Vy", "Vy", 1)]},
    ]
    return _layout("ip3d rig (virtual)", columns, plots, to_image, frames, stop=False,
                   stats={"period": "period", "miss": "late"}, extra=["enabled"])


def _layout(title, columns, plots, to_image, frames, stop, stats, extra=()) -> dict:
    """``extra``: columns the page gets besides those it plots."""
    columns = list(columns)
    sent = ["time"] + [t["column"] for p in plots for t in p["traces"] if "column" in t] + list(extra)
    for name in [*sent, *stats.values()]:
        if name not in columns:
            raise ValueError(f"the view's layout names a column {name!r} the record does not have")
    return {"title": title, "columns": columns, "sent": list(dict.fromkeys(sent)), "plots": plots, "stats": stats,
            "axes": image_axes(to_image), "frames": frames, "stop": stop, "window_s": 10.0}
