"""``python -m ip3d.cosim.vision.warm_up``: compile the vision kernels once, into numba's cache.

The renderer and the detector compile their numba kernels on first use and cache them
beside their source files (``cosim/vision/__pycache__``); the first use in a fresh clone
costs about 20 s of CPU. ``make venv`` runs this module once, so that neither the first
``make simulate`` nor a virtual rig or a bridge started by the tests pays it (a rig that
compiles while a bridge waits for its camera looks like a dead camera).
"""
from __future__ import annotations

import sys
import time

import numpy as np


def warm_up() -> float:
    """Render and detect once through every compiled path; returns the seconds it took."""
    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.detect import SphereDetector
    from ip3d.cosim.vision.render import Scene, render_calibration_sheet, render_sphere_frame

    began = time.perf_counter()
    camera = Camera()
    rng = np.random.default_rng(0)
    frame = render_sphere_frame(camera, np.array([0.01, -0.005, 0.0]), Scene(), cart=(0.01, 0.0), rng=rng)
    render_calibration_sheet(camera, rng=rng)
    detector = SphereDetector()
    for _ in range(2):  # the full search, then tracking
        detector.detect(frame)
    return time.perf_counter() - began


if __name__ == "__main__":
    print(f"vision kernels ready ({warm_up():.1f} s)", file=sys.stderr)
