"""Camera frames as they arrive, from the sources the bridge accepts.

``udp://HOST:PORT``: the virtual rig's stream (docs/protocol.md section 14); a directory
of PNG/PGM frames, played at the camera's rate; a video file or a V4L2 device through
OpenCV, read by a background thread that keeps the newest frames.
"""
from __future__ import annotations

import time
from pathlib import Path

from ip3d.cosim.vision.camera import Camera

from ip3d.hardware_io.camera_stream import CameraFrameAssembler
from ip3d.hardware_io.transport import LinkError

__all__ = ["CameraSource"]

FRAME_RATE = Camera.frame_rate  # [frames/s] a directory of frames plays at the rig camera's rate (the paper's)
SUBSCRIBE_INTERVAL_S = 0.5  # [s] the subscription to the rig's camera is renewed this often: a rig that
#                             restarted (or a lost datagram) costs at most this much of the stream
RECEIVE_BUFFER = 4 << 20  # [bytes] the kernel's receive buffer: a few 480 kB frames
FRAMES_KEPT = 4  # frames an OpenCV source keeps for the loop; older ones are dropped (the newest matters)


class CameraSource:
    """Frames as they arrive: the virtual rig's UDP stream, a directory of images, a video
    file or a V4L2 camera (the last two through OpenCV, read by a background thread)."""

    VIDEO_SUFFIXES = (".avi", ".mp4", ".mkv", ".mov")

    def __init__(self, source: str, rate: float = FRAME_RATE):
        self.source = source
        self.kind = self.check(source)
        path = Path(source)
        if self.kind == "udp":
            import socket

            from ip3d.hardware_io.transport import parse_url, resolve_udp

            url = parse_url(source)
            self.peer = resolve_udp(source, url.host, url.port)
            self.foreign = 0  # datagrams from another host than the rig's camera: ignored
            self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.socket.bind(("127.0.0.1" if self.peer[0].startswith("127.") else "0.0.0.0", 0))
            self.socket.setblocking(False)
            self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
            self.assembler = CameraFrameAssembler()
            self.last_subscribe = -1e9
            # one receive buffer for every datagram: the assembler copies each payload once,
            # from here into its frame (no Python object per fragment)
            self._datagram = bytearray(1 << 16)
            self._datagram_view = memoryview(self._datagram)
        elif self.kind == "dir":
            self.files = self._frame_files(path)
            self.period = 1.0 / rate
            self.next_index = 0
            self.started = None
        else:
            self._open_opencv(source, path, rate)

    @classmethod
    def check(cls, source: str) -> str:
        """The kind of source (``udp``, ``dir``, ``opencv``); LinkError if ``source`` cannot
        be one (a bad URL, an empty directory, a missing video file). Devices are only
        tried when opened."""
        path = Path(source)
        if source.startswith("udp://"):
            from ip3d.hardware_io.transport import parse_url

            parse_url(source)
            return "udp"
        if path.is_dir():
            cls._frame_files(path)
            return "dir"
        if source.startswith("/dev/video") or source.isdigit():
            return "opencv"
        if path.suffix.lower() in cls.VIDEO_SUFFIXES:
            if not path.is_file():
                raise LinkError(f"{source}: no such video file")
            return "opencv"
        raise LinkError(f"{source}: not udp://HOST:PORT, a directory of frames, a video file "
                        f"({', '.join(cls.VIDEO_SUFFIXES)}) or a V4L2 device (/dev/videoN)")

    @staticmethod
    def _frame_files(path: Path) -> list[Path]:
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".png", ".pgm"))
        if not files:
            raise LinkError(f"{path}: no PNG or PGM frames in the directory")
        return files

    def _open_opencv(self, source, path, rate):
        import collections
        import threading

        try:
            import cv2
        except ImportError:
            raise LinkError(f"{source}: video files and V4L2 devices need OpenCV (opencv-python-headless)") from None
        import os

        # FFmpeg's own lines ("moov atom not found", "overread 8") are noise to the user: the
        # errors below say what matters (read when OpenCV opens its first FFmpeg capture)
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
        live = not path.suffix.lower() in self.VIDEO_SUFFIXES
        with _quiet_stderr(not live):  # OpenCV's AVI reader prints "Unexpected element ..." (raw bytes) itself
            capture = cv2.VideoCapture(int(source) if source.isdigit() else source)
        if not capture.isOpened():
            capture.release()
            raise LinkError(f"{source}: OpenCV cannot open it (no such device, or no permission)" if live else
                            f"{source}: not a video OpenCV can read (corrupt, or a format or codec it lacks)")
        first = None
        if not live:  # a file without a single readable frame is refused now, not after a wait
            with _quiet_stderr(True):
                ok, first = capture.read()
            if not ok:
                capture.release()
                raise LinkError(f"{source}: no frame can be read from the video (truncated or corrupt)")
        period = 0.0 if live else 1.0 / (capture.get(cv2.CAP_PROP_FPS) or rate)
        self.queue = collections.deque(maxlen=FRAMES_KEPT)
        self.ended = False  # a video file has no more frames (its count: ``frames_read``)
        self.frames_read = 0

        def grab():
            number, started = 0, time.perf_counter()
            pending = first
            while not self._stop:
                if pending is not None:
                    ok, frame, pending = True, pending, None
                else:
                    ok, frame = capture.read()
                if not ok:
                    self.ended = not live
                    break
                if frame.ndim == 3:
                    frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
                if period:  # a file plays at its own frame rate
                    delay = started + number * period - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                self.queue.append((number, frame))
                number += 1
                self.frames_read = number
            capture.release()

        self._stop = False
        self.thread = threading.Thread(target=grab, name="camera", daemon=True)
        self.thread.start()

    def close(self) -> None:
        if self.kind == "opencv":
            self._stop = True
            self.thread.join(1.0)
        elif self.kind == "udp":
            self.socket.close()

    def poll(self, now: float):
        """Frames received since the last call, as (number, image) pairs."""
        frames = []
        if self.kind == "udp":
            if now - self.last_subscribe > SUBSCRIBE_INTERVAL_S:
                try:
                    self.socket.sendto(b"SUBSCRIBE", self.peer)
                except OSError:
                    pass
                self.last_subscribe = now
            view = self._datagram_view
            while True:
                try:
                    size, sender = self.socket.recvfrom_into(self._datagram)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                if sender[:2] != self.peer:  # only the rig's camera stream makes frames
                    self.foreign += 1
                    continue
                frame = self.assembler.feed(view[:size])
                if frame is not None:
                    frames.append((frame.frame_number, frame.image))
        elif self.kind == "opencv":
            while self.queue:
                frames.append(self.queue.popleft())
        else:
            from ip3d.cosim.vision.images import read_grey

            if self.started is None:
                self.started = now
            due = int((now - self.started) / self.period)
            while self.next_index <= due and self.next_index < len(self.files):
                frames.append((self.next_index, read_grey(self.files[self.next_index])))
                self.next_index += 1
        return frames


class _quiet_stderr:
    """Send this process's stderr (file descriptor 2, where OpenCV's C++ code writes) to
    /dev/null for a moment, if ``quiet``: while a video file is opened, before any thread
    of ours runs, so that nothing of ours is lost."""

    def __init__(self, quiet: bool):
        self.quiet, self.saved = quiet, None

    def __enter__(self):
        import os
        import sys

        if self.quiet:
            sys.stderr.flush()
            self.saved = os.dup(2)
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 2)
            os.close(null)
        return self

    def __exit__(self, *exc):
        import os

        if self.saved is not None:
            os.dup2(self.saved, 2)
            os.close(self.saved)
            self.saved = None
        return False
