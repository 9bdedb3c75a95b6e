"""The virtual rig's camera: exposures on the co-simulation's sampling rule, gaps after a stall."""
from __future__ import annotations

import numpy as np

from ip3d.cosim.vision.camera import Camera
from ip3d.hardware_io.camera_stream import parse_camera_fragment
from ip3d.hardware_io.virtual_rig import _CameraStream


class _Plant:
    variables: dict = {}


class _Stream(_CameraStream):
    def render(self, t):  # the schedule is under test, not the renderer
        return np.zeros((4, 4), dtype=np.uint8)


class _Socket:
    def __init__(self):
        self.frames = []

    def sendto(self, datagram, peer):
        fragment = parse_camera_fragment(datagram)
        self.frames.append((fragment.frame_number, fragment.timestamp_us))


def _run(times):
    stream, sock = _Stream(Camera(), _Plant(), seed=0), _Socket()
    for t in times:
        stream.maybe_send(t, sock, None)
    return stream, sock.frames


def test_frames_come_at_the_camera_rate_on_the_rigs_ticks():
    ticks = np.arange(1001) * 1e-3  # 1 s at the rig's 1 kHz
    stream, frames = _run(ticks)
    rate = Camera.frame_rate
    expected = [int(np.ceil(round(k / rate * 1e3, 9)) * 1e3) for k in range(int(rate) + 1)]  # first tick >= k / rate
    assert [number for number, _ in frames] == list(range(len(expected)))
    assert [stamp for _, stamp in frames] == expected
    assert stream.sent == len(expected)


def test_a_stall_skips_the_frame_numbers_it_missed_and_renders_once():
    ticks = [k * 1e-3 for k in range(20)] + [0.060 + k * 1e-3 for k in range(20)]  # 40 ms without a tick
    stream, frames = _run(ticks)
    numbers = [number for number, _ in frames]
    period = 1 / Camera.frame_rate
    missed = int(0.060 // period) - int(0.019 // period)  # exposures due in the gap, one of them sent at 60 ms
    assert numbers[:3] == [0, 1, 2] and numbers[3] - numbers[2] == missed
    assert stream.sent == len(frames) and stream.number == numbers[-1] + 1
    assert len(set(stamp for _, stamp in frames)) == len(frames)  # one frame per tick at most
