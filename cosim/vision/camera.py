"""Pinhole camera above the table, looking down (paper section 7).

World frame: x, y in the table plane as the plant's, z up, origin at the centre of the
calibration sheet, which lies at the height of the upright sphere (so the sphere of the
upright rod over the centred cart is at the origin). Image: U to the right, V down, in
pixels, origin at the centre of the top-left pixel.

All camera figures not given by the paper are [assumptions] with the defaults below. This
camera model is the one source of them on the Python side: the scenarios' ``[sensor]``
defaults (:class:`ip3d.cosim.scenario.Sensor`), the virtual rig and the bridge's camera sources
take them from here. The frame rate is also the Modelica package's ``Plant.camera_rate``
(the sampled controllers' default): no FMU of a co-simulated loop or of the bridge carries
a camera, so Python cannot read it from one; ``tests/test_one_source.py`` checks that the
two agree.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Camera", "rotation", "HEIGHT_M"]

HEIGHT_M = 1.2  # [m] the camera centre above the sphere plane, over the table's centre [assumption]


def rotation(yaw_deg: float = 0.0, tilt_x_deg: float = 0.0, tilt_y_deg: float = 0.0) -> np.ndarray:
    """World-to-camera rotation of a camera looking down, turned by ``yaw`` about the vertical
    and tilted by ``tilt_x`` (about the camera's x axis) and ``tilt_y`` (about its y axis)."""
    def about(axis, angle):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        if axis == "x":
            return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        if axis == "y":
            return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    down = np.diag([1.0, -1.0, -1.0])  # camera x = world x, camera y (V down) = -world y, z down
    return about("y", tilt_y_deg) @ about("x", tilt_x_deg) @ down @ about("z", -yaw_deg)


@dataclass
class Camera:
    """An ideal pinhole camera with optional radial distortion and sensor effects.

    Parameters
    ----------
    width, height : int
        Image size [px] (800 x 600, paper).
    focal_px : float
        Focal length [px] [assumption: 700 px, a 60 degree horizontal field of view].
    cx, cy : float or None
        Principal point [px] (default: the image centre).
    position : array_like, shape (3,)
        Camera centre in the world frame [m] [assumption: ``HEIGHT_M``, 1.2 m, above the
        sphere plane].
    R : ndarray, shape (3, 3)
        World-to-camera rotation (:func:`rotation`).
    k1 : float
        Radial distortion coefficient on normalized coordinates (0: none).
    frame_rate : float
        Frames per second (123, paper; ``Plant.camera_rate`` of the Modelica package).
    noise_std : float
        Standard deviation of the sensor noise [grey levels] [assumption: 2].
    exposure_s : float
        Exposure time for motion blur [s] [assumption: 0, off].
    """

    width: int = 800
    height: int = 600
    focal_px: float = 700.0
    cx: float | None = None
    cy: float | None = None
    position: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, HEIGHT_M]))
    R: np.ndarray = field(default_factory=rotation)
    k1: float = 0.0
    frame_rate: float = 123.0
    noise_std: float = 2.0
    exposure_s: float = 0.0

    def __post_init__(self):
        self.position = np.asarray(self.position, dtype=float)
        self.R = np.asarray(self.R, dtype=float)
        if self.cx is None:
            self.cx = (self.width - 1) / 2
        if self.cy is None:
            self.cy = (self.height - 1) / 2

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.focal_px, 0, self.cx], [0, self.focal_px, self.cy], [0, 0, 1.0]])

    def to_camera(self, points) -> np.ndarray:
        """World points (..., 3) in camera coordinates (..., 3)."""
        return (np.asarray(points, dtype=float) - self.position) @ self.R.T

    def project(self, points) -> np.ndarray:
        """Image coordinates (..., 2) [px] of world points (..., 3)."""
        pc = self.to_camera(points)
        x, y = pc[..., 0] / pc[..., 2], pc[..., 1] / pc[..., 2]
        if self.k1:
            r2 = x * x + y * y
            x, y = x * (1 + self.k1 * r2), y * (1 + self.k1 * r2)
        return np.stack([self.focal_px * x + self.cx, self.focal_px * y + self.cy], axis=-1)

    def rays(self, u, v) -> np.ndarray:
        """Unit viewing directions (..., 3), world frame, of image points (ideal, no distortion)."""
        x = (np.asarray(u, dtype=float) - self.cx) / self.focal_px
        y = (np.asarray(v, dtype=float) - self.cy) / self.focal_px
        if self.k1:  # invert the radial distortion by fixed-point iteration
            xd, yd = x, y
            for _ in range(20):
                r2 = x * x + y * y
                x, y = xd / (1 + self.k1 * r2), yd / (1 + self.k1 * r2)
        d = np.stack([x, y, np.ones_like(x)], axis=-1) @ self.R  # camera -> world
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def sphere_image_centre(self, centre, radius: float) -> np.ndarray:
        """Centre [px] of the exact (elliptic) silhouette of a sphere, undistorted camera.

        The silhouette is the conic ``p' K^-T M K^-1 p = 0`` with
        ``M = c c' - (|c|^2 - r^2) I`` (``c`` the centre in camera coordinates); the centre
        of an ellipse ``[A b; b' d]`` is ``-A^-1 b``. It differs from the projection of the
        sphere's centre by a second-order perspective term.
        """
        c = self.to_camera(centre)
        M = np.outer(c, c) - (c @ c - radius ** 2) * np.eye(3)
        Kinv = np.linalg.inv(self.K)
        conic = Kinv.T @ M @ Kinv
        return -np.linalg.solve(conic[:2, :2], conic[:2, 2])
