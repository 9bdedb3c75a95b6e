"""The camera stream of the virtual rig: 8-bit grey frames in UDP fragments.

``docs/protocol.md`` section 14 is the specification. Each datagram carries a 30-byte
header (magic ``IP3C``, version, pixel format, frame number, timestamp, image size,
fragment index, count and byte offset) and a slice of the row-major image, so every
fragment can be placed on its own, in any order. :func:`split_camera_frame` sends a frame
(800x600 gives 8 fragments of 60000 bytes), :class:`CameraFrameAssembler` puts frames
back together, tolerant of losses, duplicates and reordering.
"""
from __future__ import annotations

import struct
import time
from typing import Callable, NamedTuple

import numpy as np

from ip3d.hardware_io.protocol import check_uint

__all__ = [
    "CAMERA_MAGIC", "CAMERA_VERSION", "CAMERA_FORMAT_GREY8", "CAMERA_HEADER_SIZE", "CAMERA_MAX_PAYLOAD",
    "DEFAULT_CAMERA_PAYLOAD", "CameraFragment", "CameraFrame", "parse_camera_fragment", "split_camera_frame",
    "CameraFrameAssembler",
]

CAMERA_MAGIC = b"IP3C"
CAMERA_VERSION = 1
CAMERA_FORMAT_GREY8 = 0
_CAMERA_HEADER = struct.Struct("<4sBBIQHHHHI")
CAMERA_HEADER_SIZE = _CAMERA_HEADER.size                   # 30
CAMERA_MAX_PAYLOAD = 65507 - CAMERA_HEADER_SIZE            # the largest UDP/IPv4 datagram, less the header
DEFAULT_CAMERA_PAYLOAD = 60000


class CameraFragment(NamedTuple):
    """One parsed camera datagram."""

    frame_number: int
    timestamp_us: int
    width: int
    height: int
    index: int
    count: int
    offset: int
    payload: bytes


class CameraFrame(NamedTuple):
    """A reassembled camera frame: ``image`` is a (height, width) uint8 array."""

    frame_number: int
    timestamp_us: int
    image: np.ndarray


def parse_camera_fragment(datagram: bytes) -> CameraFragment:
    """Check and decode one camera datagram (bytes or any bytes-like object).

    Raises
    ------
    ValueError
        Wrong magic, version or pixel format, or a header that does not fit together
        (index >= count, payload outside the image, empty payload).
    """
    fragment = _fragment_view(memoryview(datagram).cast("B"))
    return fragment._replace(payload=bytes(fragment.payload))


def _fragment_view(view: memoryview) -> CameraFragment:
    """:func:`parse_camera_fragment` with the payload as a view into ``view`` (no copy): the
    assembler copies it once, straight into the frame's buffer."""
    if len(view) <= CAMERA_HEADER_SIZE:
        raise ValueError(f"camera datagram of {len(view)} bytes, header alone is {CAMERA_HEADER_SIZE}")
    magic, version, fmt, number, stamp, width, height, index, count, offset = _CAMERA_HEADER.unpack_from(view)
    if magic != CAMERA_MAGIC:
        raise ValueError(f"camera magic {magic!r}, expected {CAMERA_MAGIC!r}")
    if version != CAMERA_VERSION:
        raise ValueError(f"camera stream version {version}, expected {CAMERA_VERSION}")
    if fmt != CAMERA_FORMAT_GREY8:
        raise ValueError(f"pixel format {fmt}, expected {CAMERA_FORMAT_GREY8} (8-bit grey)")
    payload = view[CAMERA_HEADER_SIZE:]
    if width == 0 or height == 0 or count == 0 or index >= count:
        raise ValueError(f"bad camera header: {width}x{height}, fragment {index} of {count}")
    if offset + len(payload) > width * height:
        raise ValueError(f"fragment bytes {offset}..{offset + len(payload)} outside the {width}x{height} image")
    return CameraFragment(number, stamp, width, height, index, count, offset, payload)


def split_camera_frame(frame_number: int, timestamp_us: int, image: np.ndarray,
                       max_payload: int = DEFAULT_CAMERA_PAYLOAD) -> list[bytes]:
    """The UDP datagrams of one camera frame.

    Parameters
    ----------
    frame_number : int
        u32, +1 per frame (wrapping).
    timestamp_us : int
        Rig time of the exposure [us], the clock of TELEMETRY.time_us.
    image : numpy.ndarray
        2-D uint8 array (height, width), row-major; 800x600 gives 480000 bytes.
    max_payload : int
        Image bytes per datagram, 1..:data:`CAMERA_MAX_PAYLOAD`. The default gives 8
        fragments of 60000 bytes for 800x600.

    Returns
    -------
    list of bytes
        Fragment ``i`` of ``n`` carries image bytes ``i * max_payload`` onwards.
    """
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"image must be a 2-D uint8 array, got {image.ndim}-D {image.dtype}")
    height, width = image.shape
    if not (1 <= width <= 0xFFFF and 1 <= height <= 0xFFFF):
        raise ValueError(f"image size {width}x{height} outside 1..65535")
    max_payload = check_uint("max_payload", max_payload, 32)
    if not 1 <= max_payload <= CAMERA_MAX_PAYLOAD:
        raise ValueError(f"max_payload must be in 1..{CAMERA_MAX_PAYLOAD}, got {max_payload}")
    data = np.ascontiguousarray(image).tobytes()
    count = -(-len(data) // max_payload)
    if count > 0xFFFF:
        raise ValueError(f"{count} fragments exceed 65535; use a larger max_payload")
    number, stamp = check_uint("frame_number", frame_number, 32), check_uint("timestamp_us", timestamp_us, 64)
    return [_CAMERA_HEADER.pack(CAMERA_MAGIC, CAMERA_VERSION, CAMERA_FORMAT_GREY8, number, stamp, width, height,
                                index, count, index * max_payload) + data[index * max_payload:(index + 1) * max_payload]
            for index in range(count)]


def _newer32(a: int, b: int) -> bool:
    return 0 < (a - b) & 0xFFFFFFFF < 0x80000000


def _age32(reference: int, number: int) -> int:
    """How many frames ``number`` is older than ``reference`` (negative: newer)."""
    age = (reference - number) & 0xFFFFFFFF
    return age - (1 << 32) if age >= 0x80000000 else age


class _PendingFrame:
    __slots__ = ("timestamp_us", "width", "height", "count", "buffer", "parts", "first_seen")

    def __init__(self, fragment: CameraFragment, now: float):
        self.timestamp_us, self.width, self.height, self.count = (fragment.timestamp_us, fragment.width,
                                                                  fragment.height, fragment.count)
        self.buffer = bytearray(fragment.width * fragment.height)
        self.parts: dict[int, tuple[int, int]] = {}
        self.first_seen = now

    def matches(self, fragment: CameraFragment) -> bool:
        return (self.timestamp_us, self.width, self.height, self.count) == (
            fragment.timestamp_us, fragment.width, fragment.height, fragment.count)

    def complete_image(self) -> np.ndarray | None:
        position = 0
        for index in range(self.count):
            offset, length = self.parts[index]
            if offset != position:
                return None
            position += length
        if position != len(self.buffer):
            return None
        return np.frombuffer(self.buffer, dtype=np.uint8).reshape(self.height, self.width)


class CameraFrameAssembler:
    """Camera frames out of their UDP fragments, in any order, tolerant of losses.

    A frame is returned when its last missing fragment arrives. Frames still incomplete
    are dropped (and counted in ``incomplete_frames``) when a newer frame completes, when
    they are older than ``timeout_s`` (since their first fragment), or when more than
    ``max_pending`` frames are incomplete (the oldest goes). Fragments of a frame not
    newer than the last one returned are dropped as late.

    Parameters
    ----------
    timeout_s : float
        Lifetime of an incomplete frame [s].
    max_pending : int
        Incomplete frames kept at most.
    resync_after : int or None
        After this many late fragments in a row the sender is taken to have restarted
        (frame numbers from 0 again) and the assembler starts afresh. None: never.
    clock : callable
        Seconds, monotonic; used when :meth:`feed` is given no ``now``.

    Attributes
    ----------
    frames, incomplete_frames, invalid_datagrams, duplicate_fragments, late_fragments, resyncs : int
    """

    def __init__(self, timeout_s: float = 0.1, max_pending: int = 4, resync_after: int | None = 32,
                 clock: Callable[[], float] = time.monotonic):
        if timeout_s <= 0 or max_pending < 1:
            raise ValueError("timeout_s must be > 0 and max_pending >= 1")
        self.timeout_s, self.max_pending, self.resync_after, self.clock = timeout_s, max_pending, resync_after, clock
        self._pending: dict[int, _PendingFrame] = {}
        self._last: int | None = None
        self._late_run = 0
        self.frames = self.incomplete_frames = self.invalid_datagrams = 0
        self.duplicate_fragments = self.late_fragments = self.resyncs = 0

    @property
    def pending(self) -> int:
        """Incomplete frames held."""
        return len(self._pending)

    def expire(self, now: float | None = None) -> int:
        """Drop incomplete frames older than the timeout; return how many."""
        now = self.clock() if now is None else now
        old = [n for n, p in self._pending.items() if now - p.first_seen > self.timeout_s]
        for number in old:
            del self._pending[number]
        self.incomplete_frames += len(old)
        return len(old)

    def feed(self, datagram: bytes, now: float | None = None) -> CameraFrame | None:
        """Add one datagram (bytes-like; a view into a receive buffer may be reused once
        this returns: the payload is copied into the frame's buffer); return the frame it
        completes, if any. Never raises on bad data."""
        now = self.clock() if now is None else now
        self.expire(now)
        try:
            fragment = _fragment_view(memoryview(datagram).cast("B"))
        except (ValueError, TypeError):
            self.invalid_datagrams += 1
            return None
        number = fragment.frame_number
        if self._last is not None and not _newer32(number, self._last):
            self.late_fragments += 1
            self._late_run += 1
            if self.resync_after is None or self._late_run < self.resync_after:
                return None
            self.resyncs += 1
            self.incomplete_frames += len(self._pending)
            self._pending.clear()
            self._last = None
        self._late_run = 0
        pending = self._pending.get(number)
        if pending is None:
            if len(self._pending) >= self.max_pending:
                # the oldest of the pending frames and this one gives way
                oldest = max(self._pending, key=lambda n: _age32(number, n))
                self.incomplete_frames += 1
                if _age32(number, oldest) <= 0:        # this frame is the oldest: drop it
                    return None
                del self._pending[oldest]
            pending = self._pending[number] = _PendingFrame(fragment, now)
        elif not pending.matches(fragment):
            self.invalid_datagrams += 1
            return None
        if fragment.index in pending.parts:
            self.duplicate_fragments += 1
            return None
        pending.buffer[fragment.offset:fragment.offset + len(fragment.payload)] = fragment.payload
        pending.parts[fragment.index] = (fragment.offset, len(fragment.payload))
        if len(pending.parts) < pending.count:
            return None
        del self._pending[number]
        image = pending.complete_image()
        if image is None:                      # fragments that do not tile the image
            self.invalid_datagrams += 1
            self.incomplete_frames += 1
            return None
        self._last = number
        older = [n for n in self._pending if not _newer32(n, number)]
        for n in older:
            del self._pending[n]
        self.incomplete_frames += len(older)
        self.frames += 1
        return CameraFrame(number, pending.timestamp_us, image)
