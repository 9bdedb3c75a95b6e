"""``ip3d bridge --view``: the bridge's live view (its layout, the server, the search window)."""
from __future__ import annotations

from ip3d.hardware_io.view import LiveView
from ip3d.hardware_io.view.layout import bridge_layout

__all__ = ["open_view", "search_window"]


def open_view(bridge, setpoint, calibration) -> LiveView:
    """Start the live view of ``bridge`` (a :class:`ip3d.hardware_io.bridge.Bridge` whose config
    has ``view``): the server listens and ``bridge.view`` is its channel. Says the address.
    ``setpoint`` (x_ref, y_ref) [m] and ``calibration`` (None in open loop) are the bridge's:
    given, not imported, so that the view and the bridge do not import each other."""
    from ip3d.hardware_io.log import LOG_COLUMNS

    cfg = bridge.config
    frames = ""
    if cfg.camera is None:
        frames = "none in open loop"
    else:
        if cfg.vision == "process":
            frames = "not shown with --vision process (the frames are measured in the vision process)"
    live = LiveView(cfg.view, bridge_layout(list(LOG_COLUMNS), setpoint, calibration.to_image if calibration else None, frames))
    bridge.view = live.channel
    bridge.view.set_state(bridge.state.value)
    bridge.echo(f"bridge: live view at {live.url}")
    return live


def search_window(detector, centre) -> tuple | None:
    """The window (u0, u1, v0, v1) [px] the sphere detector searched when tracking from
    ``centre`` (its ``last`` before the detection; None: a full search of the frame)."""
    if centre is None:
        return None
    u, v = int(centre[0]), int(centre[1])  # as the detector places it
    half = detector.track_window
    return (u - half, u + half + 1, v - half, v + half + 1)
