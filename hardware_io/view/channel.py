"""The loop's side of the live view: a ring buffer in shared memory, written without waiting.

The control loop (or the virtual rig's) writes each cycle's record into a ring of float64
rows, now and then a camera frame with its detection, its state and its messages; the view
server (:mod:`ip3d.hardware_io.view.server`, a process of its own) reads them and serves the
browser. Nothing the loop does waits on the server: a write is a copy into memory and
a counter increment; no lock, no socket, no system call. The reader tells a record the
writer overwrote while it read (it was too far behind) by the counter, and a torn frame
or state text by a sequence number written before and after (a seqlock: odd while the
writer is at it). The server asks for the normal stop by a flag the loop polls.

The memory is a file created and unlinked at once (nothing is left behind, even when the
process is killed): the server inherits its descriptor.

Stores reach the reader in program order on x86-64 (the machines the bridge runs on); on a
weakly ordered CPU a stale record could be read as new (the loop is unaffected either way).
"""
from __future__ import annotations

import json
import math
import mmap
import os
import tempfile

import numpy as np

__all__ = ["ViewChannel", "ViewReader", "FRAME_BYTES", "FRAME_INTERVAL_S", "RING_RECORDS"]

MAGIC = 0x1B3D_5EED
RING_RECORDS = 16384  # 16 s of 1 kHz cycles: the server reads every 1/30 s, so it never falls that far behind
FRAME_BYTES = 1920 * 1080  # the largest frame shown whole [px, 8 bit]; a larger one is shown subsampled
FRAME_INTERVAL_S = 0.2  # [s] between the frames handed to the view: a few per second is what the issue asks
TEXT_BYTES = 16384  # the state and the last messages, as JSON
MESSAGES_KEPT = 40  # message lines kept for the page

# the header's int64 slots
_MAGIC, _COLUMNS, _CAPACITY, _HEAD, _STOP, _CLOSING, _TEXT_SEQ, _TEXT_LENGTH, _FRAME_SEQ, _FRAME_H, _FRAME_W, \
    _FRAME_STEP, _WATCHED = range(13)
HEADER_SLOTS = 16
FRAME_META = 8  # float64: time [s], found, u, v [px], window u0, u1, v0, v1 [px] (NaN: none)


def _layout(columns: int, capacity: int) -> dict:
    """Byte offsets of the parts, each 64-byte aligned."""
    offsets, at = {}, 0
    for name, size in (("header", HEADER_SLOTS * 8), ("meta", FRAME_META * 8), ("text", TEXT_BYTES),
                       ("records", columns * capacity * 8), ("frame", FRAME_BYTES)):
        offsets[name] = at
        at += (size + 63) // 64 * 64
    offsets["size"] = at
    return offsets


class _Mapping:
    """numpy views of the parts of the mapped file."""

    def __init__(self, fd: int, columns: int, capacity: int):
        offsets = _layout(columns, capacity)
        self.memory = mmap.mmap(fd, offsets["size"])
        buffer = self.memory
        self.header = np.frombuffer(buffer, np.int64, HEADER_SLOTS, offsets["header"])
        self.meta = np.frombuffer(buffer, np.float64, FRAME_META, offsets["meta"])
        self.text = np.frombuffer(buffer, np.uint8, TEXT_BYTES, offsets["text"])
        self.records = np.frombuffer(buffer, np.float64, columns * capacity, offsets["records"]).reshape(capacity,
                                                                                                       columns)
        self.frame = np.frombuffer(buffer, np.uint8, FRAME_BYTES, offsets["frame"])

    def release(self) -> None:
        for name in ("header", "meta", "text", "records", "frame"):
            setattr(self, name, None)
        self.memory.close()


class ViewChannel:
    """The writer: owned by the loop's process.

    Parameters
    ----------
    columns : sequence of str
        The names of a record's values, in order (``time`` [s] first).
    capacity : int
        Records the ring holds.
    """

    def __init__(self, columns, capacity: int = RING_RECORDS):
        self.columns = list(columns)
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else None  # memory, not a disk, where there is one
        self.fd, path = tempfile.mkstemp(prefix="ip3d-view-", dir=folder)
        os.unlink(path)  # only the descriptor holds it: nothing to clean up after a crash
        os.ftruncate(self.fd, _layout(len(self.columns), capacity)["size"])
        self._map = _Mapping(self.fd, len(self.columns), capacity)
        self._map.header[[_MAGIC, _COLUMNS, _CAPACITY]] = MAGIC, len(self.columns), capacity
        self._map.meta[:] = math.nan
        self._head = 0
        self._capacity = capacity
        self._last_frame = -math.inf
        self._state = {"state": "idle", "reason": "", "ok": None, "messages": []}

    # ---- called from the loop: no waiting, no allocation beyond the row ----
    def publish(self, row) -> bool:
        """Append one record (values in the order of ``columns``); True when the view asks to stop."""
        m = self._map
        m.records[self._head % self._capacity] = row
        self._head += 1
        m.header[_HEAD] = self._head  # after the row: the reader trusts rows below the head
        return bool(m.header[_STOP])

    def stop_asked(self) -> bool:
        """True once the view's Stop was pressed."""
        return bool(self._map.header[_STOP])

    def wants_frame(self, t: float) -> bool:
        """True when a frame at ``t`` [s] is due: a page is watching (the server says so) and
        the last frame is :data:`FRAME_INTERVAL_S` old. No page, no copy."""
        return bool(self._map.header[_WATCHED]) and t - self._last_frame >= FRAME_INTERVAL_S

    def offer_frame(self, t: float, image: np.ndarray, found: bool, u: float, v: float, window=None) -> None:
        """Hand a camera frame (2-D uint8) seen at ``t`` [s] to the view if one is due
        (:meth:`wants_frame`), with the detected sphere (``u``, ``v`` [px]) and the search
        window ``(u0, u1, v0, v1)`` [px] (None: a full search)."""
        if not self.wants_frame(t) or image.ndim != 2:
            return
        self._last_frame = t
        m = self._map
        step = 1
        while (image.shape[0] // step) * (image.shape[1] // step) > FRAME_BYTES:
            step += 1
        shown = image[::step, ::step] if step > 1 else image
        h, w = shown.shape
        m.header[_FRAME_SEQ] += 1  # odd: being written
        m.frame[:h * w].reshape(h, w)[:] = shown
        m.header[[_FRAME_H, _FRAME_W, _FRAME_STEP]] = h, w, step
        m.meta[:] = (t, float(found), u, v, *(window if window is not None else (math.nan,) * 4))
        m.header[_FRAME_SEQ] += 1

    # ---- outside the loop ----
    def set_state(self, state: str, reason: str | None = None, ok: bool | None = None) -> None:
        """The run's state (``connected``, ``running``, ``stopped``, ...) and, at a stop, why."""
        self._state["state"] = state
        if reason is not None:
            self._state["reason"], self._state["ok"] = reason, ok
        self._write_text()

    def say(self, line: str) -> None:
        """A message line of the run (what the console shows)."""
        messages = self._state["messages"]
        messages.append(line)
        del messages[:-MESSAGES_KEPT]
        self._write_text()

    def _write_text(self) -> None:
        data = json.dumps(self._state).encode()
        while len(data) > TEXT_BYTES and self._state["messages"]:  # the oldest messages go first
            del self._state["messages"][0]
            data = json.dumps(self._state).encode()
        data = data[:TEXT_BYTES]
        m = self._map
        m.header[_TEXT_SEQ] += 1
        m.text[:len(data)] = np.frombuffer(data, np.uint8)
        m.header[_TEXT_LENGTH] = len(data)
        m.header[_TEXT_SEQ] += 1

    def close(self) -> None:
        """Tell the reader the run is over (it sends what is left and ends); then unmap."""
        if self._map is None:
            return
        self._map.header[_CLOSING] = 1
        self._map.release()
        self._map = None
        os.close(self.fd)


class ViewReader:
    """The reader (the server's side) of a :class:`ViewChannel`'s descriptor ``fd``."""

    def __init__(self, fd: int):
        probe = mmap.mmap(fd, HEADER_SLOTS * 8, access=mmap.ACCESS_READ)
        magic, columns, capacity = np.frombuffer(probe, np.int64, 3).tolist()
        probe.close()
        if magic != MAGIC:
            raise ValueError(f"descriptor {fd} is not a view channel")
        self._map = _Mapping(fd, columns, capacity)
        self.capacity = capacity
        self.columns = columns
        self.read_to = 0  # records up to here were read
        self.lost = 0  # records overwritten before they were read
        self._frame_seq = 0
        self._text_seq = 0

    def records(self) -> np.ndarray:
        """The records written since the last call (rows, oldest first); those the writer
        overwrote meanwhile are counted in ``lost``."""
        m = self._map
        head = int(m.header[_HEAD])
        start = max(self.read_to, head - self.capacity)
        self.lost += start - self.read_to
        index = np.arange(start, head) % self.capacity
        rows = m.records[index]  # a copy
        after = int(m.header[_HEAD])
        overwritten = after - self.capacity - start  # rows the writer reached while they were copied
        if overwritten > 0:
            rows = rows[overwritten:]
            self.lost += overwritten
        self.read_to = head
        return rows

    def frame(self):
        """``(meta, image)`` of a frame newer than the last one returned, else None. ``meta``:
        time [s], found, u, v, window (u0, u1, v0, v1) [px, in the camera's pixels], step
        (the subsampling of ``image``)."""
        m = self._map
        seq = int(m.header[_FRAME_SEQ])
        if seq == self._frame_seq or seq % 2:  # nothing new, or the writer is at it: the next poll
            return None
        h, w, step = (int(v) for v in m.header[[_FRAME_H, _FRAME_W, _FRAME_STEP]])
        image = m.frame[:h * w].reshape(h, w).copy()
        meta = m.meta.copy()
        if int(m.header[_FRAME_SEQ]) != seq:  # torn: the next poll
            return None
        self._frame_seq = seq
        t, found, u, v, *window = meta.tolist()
        return {"t": t, "found": bool(found), "u": u, "v": v, "window": window, "step": step}, image

    def state(self):
        """The state dict (``state``, ``reason``, ``ok``, ``messages``) if it changed, else None."""
        m = self._map
        seq = int(m.header[_TEXT_SEQ])
        if seq == self._text_seq or seq % 2:
            return None
        data = m.text[:int(m.header[_TEXT_LENGTH])].tobytes()
        if int(m.header[_TEXT_SEQ]) != seq:
            return None
        self._text_seq = seq
        return json.loads(data)

    def ask_stop(self) -> None:
        """Ask the loop for its normal stop."""
        self._map.header[_STOP] = 1

    def watched(self, pages: int) -> None:
        """Tell the loop how many pages are watching (none: it hands over no frames)."""
        self._map.header[_WATCHED] = pages

    @property
    def closing(self) -> bool:
        return bool(self._map.header[_CLOSING])
