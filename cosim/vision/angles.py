"""Tilt angles from the sphere's and the cart's positions (paper section 7).

    theta = asin((Y_B - Y_M) / l)
    psi   = asin((X_B - X_M) / (l cos theta))

The calibration maps an image point to the calibration plane (the upright sphere's
height, z = 0). A tilted rod lowers the sphere by ``l (1 - cos theta cos psi)``, so the
ray through the sphere meets the plane nearer to the camera's nadir than the sphere is
(parallax): at 15 degrees with a camera 1.2 m above, about 0.4 degrees of error,
growing as the cube of the tilt. Given the camera centre's position (measured on the rig, known in simulation),
:func:`tilt_angles` removes it by iterating the geometry; without it, it is the paper's
formula as printed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Tilt", "tilt_angles"]


@dataclass(frozen=True)
class Tilt:
    """Angles [rad] and a status: ``ok``, or why the arcsin argument left [-1, 1]."""

    psi: float
    theta: float
    ok: bool
    status: str = "ok"


def _angles(dx, dy, l):
    s_theta = dy / l
    if not -1.0 <= s_theta <= 1.0:
        return None, f"|Y_B - Y_M| = {abs(dy):.4g} m exceeds l = {l:g} m (bad calibration or a lost sphere)"
    theta = math.asin(s_theta)
    s_psi = dx / (l * math.cos(theta))
    if not -1.0 <= s_psi <= 1.0:
        return None, (f"|X_B - X_M| = {abs(dx):.4g} m exceeds l cos(theta) = {l * math.cos(theta):.4g} m "
                      "(bad calibration or a lost sphere)")
    return (math.asin(s_psi), theta), "ok"


def tilt_angles(X_B: float, Y_B: float, X_M: float, Y_M: float, l: float, camera_position=None,
                iterations: int = 4) -> Tilt:
    """psi and theta from the sphere's plane position (X_B, Y_B) and the cart's (X_M, Y_M).

    Parameters
    ----------
    X_B, Y_B : float
        Sphere position on the calibration plane [m] (from the calibration).
    X_M, Y_M : float
        Cart (joint) position [m] (from the encoders).
    l : float
        Rod length [m] (the plant's ``l``; no default here: the model's is ``Plant.rod_length``).
    camera_position : sequence of 3 floats, optional
        Camera centre (x, y, height above the calibration plane) [m]; corrects the parallax
        of the lowered sphere when given.
    """
    angles, status = _angles(X_B - X_M, Y_B - Y_M, l)
    if angles is None:
        return Tilt(math.nan, math.nan, False, status)
    if camera_position is not None:
        cx, cy, h = (float(c) for c in camera_position)
        for _ in range(iterations):
            psi, theta = angles
            drop = l * (1 - math.cos(theta) * math.cos(psi))  # sphere below the plane [m]
            scale = (h + drop) / h  # the sphere lies this much further out along the ray
            x = cx + (X_B - cx) * scale
            y = cy + (Y_B - cy) * scale
            angles, status = _angles(x - X_M, y - Y_M, l)
            if angles is None:
                return Tilt(math.nan, math.nan, False, status)
    return Tilt(angles[0], angles[1], True)
