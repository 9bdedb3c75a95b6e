"""A virtual rig whose rod has fallen goes on reporting, as a real rig does: a new bridge
run sees the fallen rod and refuses to start (it used to wait for telemetry that never
came: "no telemetry from the rig within 3 s", which made
test_rig_disconnect_stops_the_bridge_and_a_new_run_reconnects fail on a loaded machine,
where the second run came after the rod had fallen)."""
from __future__ import annotations

from tests.test_hardware import Rig, bridge, calibration  # noqa: F401 (the fixture)


def test_a_rig_whose_rod_has_fallen_still_sends_telemetry_and_frames(tmp_path, calibration):  # noqa: F811
    rig = Rig(tmp_path, "--set", "theta_0=1.45")  # beyond the rig's 80 degrees: fallen at its first cycle
    try:
        completed, _ = bridge(rig, tmp_path, calibration=calibration, duration="2")
    finally:
        rig_output = rig.stop()
    assert "the rod fell" in rig_output, rig_output
    outcome = completed.stdout + completed.stderr
    assert completed.returncode == 1, outcome
    assert "connected to 'ip3d virtual rig'" in outcome
    assert "no telemetry" not in outcome, outcome
    # the rod is seen lying (or the sphere is out of view): refused before ENABLE
    assert "not starting" in outcome or "no camera frame with the sphere" in outcome, outcome
    assert "running at" not in outcome, outcome
