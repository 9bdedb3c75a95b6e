"""The virtual rig's rod lies on the table when it tilts 80 degrees from the vertical in any
direction (it used to look at theta alone: a rod fallen along psi swung round, frictionless,
and stood up again, so a later bridge run found it balanced)."""
from __future__ import annotations

import math

import pytest

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.virtual_rig import FALLEN_TILT_RAD, RigConfig, RigPhase, VirtualRig
from tests.test_hostile_hardware import Peer


def _released_rig(fmu_paths, **start):
    rig = VirtualRig(RigConfig(plant=fmu_paths["Rig"], parameters=start, udp_port=0, camera_port=0,
                               serial=False, camera=False))
    endpoints = rig.open()
    host, port = endpoints["udp"][len("udp://"):].rsplit(":", 1)
    peer = Peer((host, int(port)))
    peer.command(P.Hello(nonce=1), 1)
    rig.cycle(0.001)
    peer.command(P.Enable(1000), 2)
    rig.cycle(0.001)
    return rig, peer


@pytest.mark.parametrize("start, falls", [({"psi_0": 1.45}, True), ({"theta_0": -1.45}, True),
                                          ({"psi_0": 1.3, "theta_0": 1.0}, True),  # 74 and 57 deg: 82 from the vertical
                                          ({"psi_0": 0.9, "theta_0": 0.2}, False)])
def test_the_fall_is_the_tilt_from_the_vertical(fmu_paths, start, falls):
    tilt = math.acos(math.cos(start.get("psi_0", 0.0)) * math.cos(start.get("theta_0", 0.0)))
    assert (tilt > FALLEN_TILT_RAD) == falls  # the cases straddle the limit as labelled
    rig, peer = _released_rig(fmu_paths, **start)
    try:
        rig.cycle(0.001)
        assert (rig.phase is RigPhase.FALLEN) == falls, (rig.phase, math.degrees(tilt))
    finally:
        peer.close()
        rig.close()


def test_a_rod_let_go_along_psi_falls_and_stays_fallen(fmu_paths):
    rig, peer = _released_rig(fmu_paths, psi_0=0.05)
    try:
        for _ in range(3000):  # 3 s with the drives at 0 V: the rod falls within 2 s (it used to swing round)
            if not rig.cycle(0.001):
                break
        assert rig.phase is RigPhase.FALLEN
    finally:
        peer.close()
        rig.close()
