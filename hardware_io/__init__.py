"""Hardware I/O bridge: the controller FMUs against the rig (not built yet)."""
