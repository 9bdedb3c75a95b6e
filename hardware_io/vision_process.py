"""The camera and the sphere detection in a process of their own, beside the control loop.

Receiving a 480 kB frame and finding the sphere in it costs about a millisecond: done in
the 1 kHz loop, it makes the cycles that take a frame late. A thread does not help (the
GIL; measured in DEVELOPERS.md), a process does. The process reads the camera source
(`CameraSource`), detects the sphere and maps it to the world with the calibration; the
loop receives, per frame, the sphere's world position and the time the frame arrived,
and computes the tilt angles with the cart position it has then.

Times are ``time.perf_counter()`` values, which on Linux is the system-wide monotonic
clock and so the same in both processes.
"""
from __future__ import annotations

import math
import multiprocessing
import time
from dataclasses import dataclass
from pathlib import Path

from ip3d.hardware_io.camera_source import FRAME_RATE
from ip3d.hardware_io.transport import LinkError

__all__ = ["SphereSighting", "VisionProcess"]

START_TIMEOUT_S = 20.0  # [s] for the process to be ready: a spawned interpreter imports numpy and cosim
#                         afresh (0.5 s measured here) and may open a device; the rest is for a loaded machine
DATAGRAM_WAIT_S = 0.005  # [s] the process waits at most this for the next camera datagram: it then checks
#                          whether the bridge asked it to stop
SOURCE_POLL_S = 0.001  # [s] the wait between two polls of a directory or OpenCV source
STOP_TIMEOUT_S = 2.0  # [s] for the process to stop when asked, before it is terminated
TERMINATE_TIMEOUT_S = 1.0  # [s] for it to end once terminated


@dataclass(frozen=True)
class SphereSighting:
    """One camera frame's result: the sphere centre on the sheet plane [m], or not found."""

    frame_number: int
    arrival: float  # perf_counter() when the frame was complete [s]
    found: bool
    X: float = math.nan  # world coordinates [m]
    Y: float = math.nan


def _serve(source: str, calibration: str, connection, rate: float, idle: bool) -> None:
    """The process: frames in, sightings out, until told to stop or the bridge is gone."""
    import os
    import select

    # below the control loop: on a machine with few cores the loop must win the CPU. With
    # the loop in a real-time class that holds anyway, and the normal class (not the
    # inherited real-time one) keeps the vision from starving beside other processes
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE if idle else os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        from ip3d.cosim.vision.calibration import Calibration
        from ip3d.cosim.vision.detect import SphereDetector

        from ip3d.hardware_io.camera_source import CameraSource

        camera = CameraSource(source, rate)
        mapping = Calibration.from_json(calibration)
        detector = SphereDetector()
    except Exception as error:  # the bridge reports it, as if it had opened the source itself
        connection.send(("error", f"{error}" if isinstance(error, LinkError) else f"{type(error).__name__}: {error}"))
        return
    connection.send(("ready",))
    try:
        while not connection.poll():
            frames = camera.poll(time.perf_counter())
            for number, image in frames:
                arrival = time.perf_counter()
                found = detector.detect(image)
                if found.found:
                    X, Y = mapping.to_world(found.u, found.v)
                    connection.send(("frame", SphereSighting(number, arrival, True, float(X), float(Y))))
                else:
                    connection.send(("frame", SphereSighting(number, arrival, False)))
            if not frames:  # wait for the next datagram (or a little, for the other sources)
                if camera.kind == "udp":
                    select.select([camera.socket], [], [], DATAGRAM_WAIT_S)
                else:
                    time.sleep(SOURCE_POLL_S)
    except (BrokenPipeError, EOFError):
        pass  # the bridge has gone
    finally:
        camera.close()


class VisionProcess:
    """Start the camera process for `source` and wait until it has opened the source.

    Parameters
    ----------
    source : str
        A camera source as `CameraSource` takes it.
    calibration : path
        The calibration JSON of ``ip3d calibrate``.
    rate : float
        The frame rate [frames/s] a directory of frames plays at.
    timeout : float
        [s] for the process to start and open the source.
    idle : bool
        Run in the ``SCHED_IDLE`` class (for a control loop in the normal class); False:
        the normal class (for a loop with a real-time priority).

    Raises
    ------
    LinkError
        The source cannot be opened (the message says why), or the process did not start.
    """

    def __init__(self, source: str, calibration: Path, rate: float = FRAME_RATE, timeout: float = START_TIMEOUT_S,
                 idle: bool = True):
        context = multiprocessing.get_context("spawn")  # no fork of a process with FMUs and threads
        self.connection, child = context.Pipe(duplex=True)
        self.process = context.Process(target=_serve, args=(source, str(calibration), child, rate, idle),
                                       name="ip3d-vision", daemon=True)
        self.process.start()
        child.close()
        if not self.connection.poll(timeout):
            self.close()
            raise LinkError(f"{source}: the vision process did not start within {timeout:g} s")
        try:
            message = self.connection.recv()
        except EOFError:
            self.close()
            raise LinkError(f"{source}: the vision process ended at its start (exit code "
                            f"{self.process.exitcode})") from None
        if message[0] == "error":
            self.close()
            raise LinkError(message[1])

    def poll(self) -> list[SphereSighting]:
        """The sightings since the last call (without waiting).

        Raises
        ------
        LinkError
            The vision process has ended (it only ends when told to).
        """
        sightings = []
        try:
            while self.connection.poll():
                kind, *payload = self.connection.recv()
                if kind == "frame":
                    sightings.append(payload[0])
        except (EOFError, OSError):
            raise LinkError(f"the vision process ended (exit code {self.process.exitcode})") from None
        return sightings

    def close(self) -> None:
        """Stop the process (asked first, then terminated)."""
        try:
            self.connection.send("stop")
        except (BrokenPipeError, OSError):
            pass
        self.process.join(STOP_TIMEOUT_S)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(TERMINATE_TIMEOUT_S)
        self.connection.close()
