"""Vision measurement of the rod's tilt: camera model and renderer, sphere detection,
calibration (the paper's 49-circle sheet and 8-parameter inverted pinhole model), tilt
angles, and the co-simulation sensor block. The same code serves the hardware bridge on
real camera frames.
"""
