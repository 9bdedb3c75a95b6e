"""The vision sensor as a co-simulation block: render, detect, map, angles.

At every camera frame (123 frames/s, sampled at the first communication point at or after
the frame time: the tick rule of :class:`~ip3d.cosim.blocks.SampleHold`) the block renders the
sphere where the plant says it is, detects it, maps the image point to the calibration
plane with the calibration and computes psi and theta with the cart position. The
measurement is released one frame later by default (latency [assumption]) and held until
the next one. When the sphere is not found, or the angles are undefined, the last good
value is held and ``vision_ok`` is 0 for that frame.
With ``lost_timeout`` set, the block ends the run (:class:`~ip3d.cosim.blocks.RunStopped`,
outcome ``"lost tracking"``) once the newest good measurement it has released was exposed
longer ago than that, as the bridge stops the motors after its camera timeout. A frame
that fails (rendering, detection, calibration or angles raise) is a
:class:`~ip3d.cosim.blocks.BlockError` naming the frame and the time, so the master keeps the
run up to it.

Inputs: the sphere centre ``X_B``, ``Y_B`` [m] and height above the joint ``Z_B`` [m], the
cart position ``x``, ``y`` [m] (the plant's outputs), and the true ``psi``, ``theta``
[rad], used only to report the measurement error (``psi_true``, ``theta_true`` are the
true angles of the released frame).
"""
from __future__ import annotations

import math

import numpy as np

from ip3d.cosim.blocks import Block, BlockError, RunStopped, SampleHold
from ip3d.cosim.vision.angles import tilt_angles
from ip3d.cosim.vision.camera import Camera
from ip3d.cosim.vision.detect import SphereDetector
from ip3d.cosim.vision.render import Scene, render_sphere_frame

__all__ = ["VisionSensor"]


class VisionSensor(Block):
    """Camera, detector and calibration in one block.

    Parameters
    ----------
    name : str
    camera : Camera
    calibration : object with ``to_world(u, v) -> (X, Y)``
        The inverted pinhole model (:class:`ip3d.cosim.vision.calibration.Calibration`).
    rod_length : float
        l [m], the plant's (no default of its own: the models' is ``Plant.rod_length``).
    latency : float or None
        Delay from exposure to output [s] (default one frame).
    scene : Scene, optional
    parallax_correction : bool
        Use the camera's position to remove the parallax of the lowered sphere.
    seed : int
        Seed of the sensor noise.
    lost_timeout : float or None
        Longest age of the released measurement [s] (the time since the exposure of the
        newest good frame); beyond it the run stops as ``"lost tracking"``. None: never.
    """

    def __init__(self, name: str, camera: Camera, calibration, rod_length: float, latency: float | None = None,
                 scene: Scene | None = None, parallax_correction: bool = True, seed: int = 0, draw_rod: bool = True,
                 lost_timeout: float | None = None):
        self.name, self.camera, self.calibration = name, camera, calibration
        self.l = float(rod_length)
        period = 1.0 / camera.frame_rate
        self.hold = SampleHold(period, period if latency is None else latency, name)
        self.period, self.latency = self.hold.period, self.hold.latency
        self.scene = scene or Scene(rod_length=rod_length)
        self.parallax = parallax_correction
        self.seed, self.draw_rod = seed, draw_rod
        if lost_timeout is not None and not lost_timeout > 0:
            raise ValueError(f"{name}: lost_timeout must be > 0 s, got {lost_timeout}")
        self.lost_timeout = lost_timeout
        self.inputs = ["X_B", "Y_B", "Z_B", "x", "y", "psi", "theta"]
        self.outputs = ["psi_m", "theta_m", "vision_ok", "psi_true", "theta_true", "u_px", "v_px"]
        self.units = {"X_B": "m", "Y_B": "m", "Z_B": "m", "x": "m", "y": "m", "psi": "rad", "theta": "rad",
                      "psi_m": "rad", "theta_m": "rad", "vision_ok": "1", "psi_true": "rad", "theta_true": "rad",
                      "u_px": "px", "v_px": "px"}
        # a frame at t sees the plant at t; the first one is the start-up reading
        self.feedthrough = {out: set(self.inputs) for out in self.outputs}
        radius_px = camera.focal_px * self.scene.sphere_radius / camera.position[2]
        self._radius_px = radius_px

    held_between_samples = True  # the compiled loop calls it at its frames and timeout only (Block)

    def timeout(self) -> tuple[float, float] | None:
        """When the run stops as "lost tracking": (the exposure time of the newest good frame
        released [s], the longest age past it [s]), or None (no ``lost_timeout``)."""
        if self.lost_timeout is None:
            return None
        return self._good_exposure, self.lost_timeout + self.hold.tick

    def start(self, t0: float) -> None:
        self._detector = SphereDetector(expected_radius_px=self._radius_px)
        self.hold.start(t0)
        self._held = None
        self._inputs = {}
        self._previous = None
        self.frames = self.lost_frames = 0
        self._good_exposure = t0  # exposure time of the newest good frame released (the start-up reading)

    def set_inputs(self, t: float, inputs: dict) -> None:
        self._inputs = dict(inputs)

    def _frame(self, t: float, exposure: float):
        """The frame exposed at ``exposure`` [s], taken at ``t`` [s]: the measured (psi, theta,
        u, v) or None (lost), and the true (psi, theta); a failure is a BlockError."""
        number = self.frames  # counted from 0
        try:
            return self._measure_frame(t)
        except Exception as error:  # a failure, not a lost sphere: the run ends here, its results kept
            raise BlockError(self.name, f"frame {number} (exposed at t = {exposure:.6g} s)", t,
                             f"{type(error).__name__}: {error}") from error

    def _measure_frame(self, t):
        i = self._inputs
        centre = np.array([i["X_B"], i["Y_B"], i["Z_B"] - self.l])
        centres = centre
        if self.camera.exposure_s > 0 and self._previous is not None:
            # motion blur: positions over the exposure, interpolated back from the last step
            t_prev, c_prev = self._previous
            span = max(t - t_prev, 1e-12)
            fractions = np.linspace(1 - min(self.camera.exposure_s / span, 1.0), 1.0, 5)
            centres = c_prev + fractions[:, None] * (centre - c_prev)
        # the noise of frame k depends on (seed, k) only, not on what earlier frames drew
        rng = np.random.default_rng([self.seed, self.frames])
        image = render_sphere_frame(self.camera, centres, self.scene, cart=(i["x"], i["y"]) if self.draw_rod else None,
                                    rng=rng)
        found = self._detector.detect(image)
        self.frames += 1
        measured = None
        if found.found:
            X, Y = self.calibration.to_world(found.u, found.v)
            tilt = tilt_angles(float(X), float(Y), i["x"], i["y"], self.l,
                               self.camera.position if self.parallax else None)
            if tilt.ok:
                measured = (tilt.psi, tilt.theta, found.u, found.v)
        if measured is None:
            self.lost_frames += 1
        return measured, (i["psi"], i["theta"])

    def get_outputs(self, t: float) -> dict:
        if not self._inputs:
            raise BlockError(self.name, "get_outputs", t, "outputs asked before any input was set")
        for exposure, (measured, truth) in self.hold.update(t, lambda exposure: self._frame(t, exposure)):
            if measured is not None:
                self._good_exposure = exposure
                self._held = {"psi_m": measured[0], "theta_m": measured[1], "vision_ok": 1.0,
                              "psi_true": truth[0], "theta_true": truth[1], "u_px": measured[2], "v_px": measured[3]}
            elif self._held is None and self.lost_timeout is not None:  # nothing to start the controller from
                raise RunStopped(self.name, t, "lost tracking", f"lost tracking at t = {t:.3f} s: no sphere found "
                                                                f"in the first frame (exposed at t = {exposure:.3f} s)")
            elif self._held is None:  # nothing good yet: report the failure, values NaN
                self._held = {"psi_m": math.nan, "theta_m": math.nan, "vision_ok": 0.0, "psi_true": truth[0],
                              "theta_true": truth[1], "u_px": math.nan, "v_px": math.nan}
            else:  # hold the last good value, flagged
                self._held = {**self._held, "vision_ok": 0.0}
        age = t - self._good_exposure
        if self.lost_timeout is not None and age > self.lost_timeout + self.hold.tick:
            raise RunStopped(self.name, t, "lost tracking",
                             f"lost tracking at t = {t:.3f} s: no sphere found for {age * 1e3:.1f} ms (the newest good "
                             f"frame was exposed at t = {self._good_exposure:.3f} s), longer than the timeout of "
                             f"{self.lost_timeout * 1e3:.0f} ms")
        return dict(self._held)

    def step(self, t: float, h: float) -> None:
        i = self._inputs
        self._previous = (t, np.array([i["X_B"], i["Y_B"], i["Z_B"] - self.l]))
