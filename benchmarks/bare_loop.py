"""The floor of the bridge's timing, in Python: a 1 kHz loop that only receives the camera.

``python -m benchmarks.bare_loop CAMERA_URL SECONDS [FIFO_PRIORITY]`` runs the bridge's own pacing and
frame reception (:class:`ip3d.hardware_io.camera_source.CameraSource`, waiting on its socket
until the next deadline, as ``Bridge.wait`` does) with no FMU, no detection and no rig
protocol, and prints the same figures as ``c/bare_loop.c``. Part 7 of ``make bench`` runs
both against the virtual rig next to the bridge: what the bare loops miss is the machine's
(scheduler, network stack), what the bridge misses beyond that is the bridge's.
"""
from __future__ import annotations

import select
import sys
import time

import numpy as np

CYCLE_S = 1e-3  # [s] the bridge's default rate
MISS_FACTOR = 1.5  # a period longer than this many cycles is a deadline miss, as the bridge counts them


def run(camera: str, seconds: float, fifo_priority: int = 0) -> str:
    """The loop for ``seconds`` (in SCHED_FIFO at ``fifo_priority`` if > 0, as the bridge's
    ``--realtime-priority``); returns the line that ``c/bare_loop.c`` prints."""
    from ip3d.hardware_io.bridge import _steady_state
    from ip3d.hardware_io.camera_source import CameraSource
    from ip3d.hardware_io.pacing import enter_realtime

    if fifo_priority > 0:
        enter_realtime(fifo_priority)

    source = CameraSource(camera)
    clock = time.perf_counter
    cycles = int(seconds / CYCLE_S)
    periods = np.empty(cycles)
    frames = 0
    _steady_state()
    try:
        start = previous = deadline = clock()
        for k in range(cycles):
            t = clock()
            periods[k] = t - previous
            previous = t
            frames += len(source.poll(t - start))
            deadline += CYCLE_S
            while True:
                remaining = deadline - clock()
                if remaining <= 0:
                    break
                if select.select([source.socket], [], [], remaining)[0]:
                    frames += len(source.poll(clock() - start))
            if clock() - deadline > 50 * CYCLE_S:
                deadline = clock()
    finally:
        _steady_state(False)
        source.close()
    p = np.sort(periods[1:]) * 1e3
    misses = int(np.sum(periods[1:] > MISS_FACTOR * CYCLE_S))
    return (f"cycles={len(p)} misses={misses} p50_ms={np.percentile(p, 50):.3f} p99_ms={np.percentile(p, 99):.3f} "
            f"max_ms={p[-1]:.3f} frames={frames}")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit("usage: python -m benchmarks.bare_loop CAMERA_URL SECONDS [FIFO_PRIORITY]")
    print(run(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) == 4 else 0))
