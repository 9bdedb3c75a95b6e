"""The virtual rig as ``ip3d rig`` serves it (a process of its own, its loop in SCHED_FIFO
where permitted), with a tap: every cycle's drive voltages and whose session it was, and
what became of each sender's frames, written as JSON to TAP_FILE when it stops.

    python -m tests.rig_tap TAP_FILE READY_FILE [KEY_FILE]

(tests/test_rig_sessions.py: a rig in the test's own process starved at load 15.)
"""
from __future__ import annotations

import collections
import json
import sys
from pathlib import Path

from ip3d.hardware_io.virtual_rig import RigConfig, VirtualRig


class TappedRig(VirtualRig):
    def __init__(self, config):
        super().__init__(config)
        self.cycles: list = []  # (peer, applied) per cycle
        self.by_sender: dict = {}

    def drive_voltages(self):
        applied = super().drive_voltages()
        self.cycles.append((self.peer, applied))
        return applied

    def _receive_result(self, result, peer, now):
        outcome = super()._receive_result(result, peer, now)
        self.by_sender.setdefault(peer, collections.Counter())[outcome] += 1
        return outcome


def main(argv) -> int:
    tap, ready = Path(argv[0]), Path(argv[1])
    key = Path(argv[2]) if len(argv) > 2 else None
    from ip3d.fmus.build import FMU_DIR

    rig = TappedRig(RigConfig(plant=FMU_DIR / "Rig.fmu", parameters={"psi_0": 0.02, "theta_0": -0.01}, udp_port=0,
                              camera_port=0, serial=False, ready_file=ready, duration=120, key_file=key))
    try:
        return rig.serve()
    finally:
        tap.write_text(json.dumps({
            "cycles": [[list(p[1]) if p else None, list(v)] for p, v in rig.cycles],
            "by_sender": [[list(p[1]) if p[0] == "udp" else None, dict(c)] for p, c in rig.by_sender.items()],
        }))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
