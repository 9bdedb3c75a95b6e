"""``ip3d rig --view``: the virtual rig's live view (the plant's true state, the voltages the
drives apply, the rendered frames with the sphere where it truly is, the rig's state).

The page has no Stop button: the rig stands in for the hardware, whose drives are switched
off by the bridge (or the rig's e-stop); Ctrl-C or SIGTERM ends ``ip3d rig``.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from ip3d.hardware_io.view import LiveView
from ip3d.hardware_io.view.layout import rig_layout

__all__ = ["RIG_COLUMNS", "open_view", "publish_cycle"]

RIG_COLUMNS = ("time", "psi", "theta", "x", "y", "Vx", "Vy", "period", "late", "enabled", "status")
"""A record of the rig's cycle: its time [s], the plant's angles [rad] and cart [m], the
applied voltages [V], the cycle's period [s], 1 for a late cycle (over 1.5 steps), the
drives enabled (0/1) and the status bits of its telemetry."""
LATE_FACTOR = 1.5  # a cycle longer than this many steps is late (as the bridge counts its deadline misses)


class RigView:
    """What :func:`publish_cycle` keeps between cycles."""

    def __init__(self, live: LiveView, camera):
        self.live, self.channel, self.camera = live, live.channel, camera
        self.last_wall = None
        self.sent = 0  # the renderer's frame count at the last frame handed over
        self.state = None


def open_view(rig) -> RigView:
    """Start the live view of ``rig`` (an opened :class:`ip3d.hardware_io.virtual_rig.VirtualRig`
    whose config has ``view``); says the address."""
    LOG = logging.getLogger("ip3d.rig")  # the virtual rig's logger (by name: the rig imports this module)

    camera = getattr(rig.renderer, "camera", None)
    frames = "" if rig.renderer is not None and rig.has_rod and not rig.config.calibration_sheet else (
        "the calibration sheet (no sphere)" if rig.config.calibration_sheet else "none (no rod or --no-camera)")

    def to_image(xs, ys):  # the plane of the upright sphere (z = 0) as the virtual camera sees it
        uv = camera.project(np.stack([xs, ys, np.zeros(len(xs))], axis=-1))
        return uv[:, 0], uv[:, 1]

    live = LiveView(rig.config.view, rig_layout(RIG_COLUMNS, to_image if camera is not None else None, frames))
    view = RigView(live, camera)
    LOG.info(f"virtual rig: live view at {live.url}")
    return view


def _state(rig) -> str:
    if rig.phase.value == "fallen":
        return "fallen"
    if rig.enabled:
        return "enabled"
    return "session" if rig.peer is not None else "waiting for a bridge"


def publish_cycle(view: RigView, rig, wall: float) -> None:
    """Hand the cycle that ran at ``wall`` [s of the rig's loop] to the view (a copy into
    shared memory), a rendered frame when one is due, the state when it changed."""
    period = wall - view.last_wall if view.last_wall is not None else math.nan
    view.last_wall = wall
    out = rig.outputs if rig.has_rod else rig.plant.get_outputs(rig.plant_time)  # the cycle's, or (no rod) read
    psi, theta = (out["psi"], out["theta"]) if rig.has_rod else (math.nan, math.nan)
    x, y = out["x"], out["y"]
    late = float(period > LATE_FACTOR * rig.config.step) if period == period else 0.0
    view.channel.publish([rig.time, psi, theta, x, y, rig.applied[0], rig.applied[1], period, late,
                          float(rig.enabled), float(rig.status)])
    state = _state(rig)
    if state != view.state:
        view.state = state
        view.channel.set_state(state, "the rod fell" if state == "fallen" else None, False if state == "fallen" else None)
    renderer = rig.renderer
    image = getattr(renderer, "last_image", None)
    if image is not None and renderer.sent != view.sent and view.channel.wants_frame(rig.time):
        view.sent = renderer.sent
        u = v = math.nan
        sphere = rig.has_rod and not rig.config.calibration_sheet and view.camera is not None
        if sphere:
            u, v = view.camera.project([out["X_B"], out["Y_B"], out["Z_B"] - renderer.scene.rod_length])
        view.channel.offer_frame(rig.time, image, sphere, float(u), float(v))


def close_view(view: RigView) -> None:
    view.channel.set_state("stopped", "the virtual rig ended", True)
    view.live.close()
