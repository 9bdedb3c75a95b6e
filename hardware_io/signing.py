"""Signed frames on the rig link (docs/protocol.md section 17), as MAVLink 2 signs its messages.

A rig and the PCs allowed to drive it share a secret key of :data:`KEY_SIZE` bytes (a key
file, ``ip3d rig-key FILE``). With a key, every frame carries a trailer between its
payload and its CRC::

    timestamp u48 (10 us units since 2015-01-01 UTC, strictly increasing per sender)
    tag[10]       HMAC-SHA256(key, header | payload | timestamp), its first 10 bytes

A receiver drops (and counts) a frame whose tag does not verify, or whose timestamp is not
newer than the newest it accepted from that sender: a recorded frame sent again, or a
forged one, never reaches the drives. The primitives are Python's ``hmac`` and ``hashlib``.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import stat
import struct
import time
from pathlib import Path
from typing import NamedTuple

__all__ = ["KEY_SIZE", "TIMESTAMP_SIZE", "TAG_SIZE", "SIGNATURE_SIZE", "REPLAY_WINDOW", "Signature", "Signer",
           "Verifier", "KeyFileError", "compute_tag", "timestamp_now", "make_key_file", "read_key_file"]

KEY_SIZE = 32  # [bytes] the pre-shared key (256 bits, SHA-256's block-size-friendly key length)
TIMESTAMP_SIZE = 6  # [bytes] u48, little-endian
TAG_SIZE = 10  # [bytes] HMAC-SHA256 truncated to 80 bits: RFC 2104's lower bound for a truncated tag
SIGNATURE_SIZE = TIMESTAMP_SIZE + TAG_SIZE  # the trailer of a signed frame
TIMESTAMP_UNIT_S = 1e-5  # [s] one timestamp step (MAVLink 2's): 2^48 steps are 89 years
TIMESTAMP_EPOCH_S = 1420070400.0  # [s] Unix time of 2015-01-01 00:00 UTC, the timestamps' zero (MAVLink 2's)
TIMESTAMP_MASK = (1 << 48) - 1
REPLAY_WINDOW = 60 * 100_000  # [timestamp steps] 1 minute: at its start a rig takes no frame older than this
#                                (a rig with a clock; section 17 says what one without does)
_U48 = struct.Struct("<Q")


class Signature(NamedTuple):
    """The trailer of a received frame: its timestamp, its tag and the bytes the tag covers."""

    timestamp: int
    tag: bytes
    signed: bytes


class KeyFileError(ValueError):
    """A key file that cannot be made or used (the message names the file and why)."""


def compute_tag(key: bytes, data: bytes) -> bytes:
    """The tag of ``data``: HMAC-SHA256 with ``key``, its first :data:`TAG_SIZE` bytes."""
    return hmac.new(key, data, hashlib.sha256).digest()[:TAG_SIZE]


def timestamp_now(clock=time.time) -> int:
    """Now in timestamp steps (10 us since 2015-01-01 UTC), 48 bits."""
    return int((clock() - TIMESTAMP_EPOCH_S) / TIMESTAMP_UNIT_S) & TIMESTAMP_MASK


class Signer:
    """Signs one sender's frames: every trailer has a newer timestamp than the last.

    Parameters
    ----------
    key : bytes
        The pre-shared key (:data:`KEY_SIZE` bytes).
    clock : callable
        Unix time [s]; the timestamps follow it, and never go back when it does.
    """

    def __init__(self, key: bytes, clock=time.time):
        if len(key) != KEY_SIZE:
            raise ValueError(f"a key is {KEY_SIZE} bytes, got {len(key)}")
        self.key, self.clock, self.last = bytes(key), clock, 0

    def trailer(self, body: bytes, timestamp: int | None = None) -> bytes:
        """The trailer of a frame whose header and payload are ``body``: timestamp, then tag.
        ``timestamp``: a given one (the documentation's test vectors), else the next."""
        if timestamp is None:
            timestamp = max(self.last + 1, timestamp_now(self.clock))
            self.last = timestamp
        stamp = _U48.pack(timestamp & TIMESTAMP_MASK)[:TIMESTAMP_SIZE]
        return stamp + compute_tag(self.key, body + stamp)


class Verifier:
    """Checks the frames of one sender, counting what it drops.

    Parameters
    ----------
    key : bytes or None
        The pre-shared key; None: this side has no key (a signed frame is then refused too:
        its sender expects an authenticated link this side cannot give).
    newest : int
        The newest timestamp taken so far: only newer ones are accepted.

    Attributes
    ----------
    bad_tags, replayed, unsigned, unexpected : int
        Frames dropped: tag wrong, timestamp not newer, no trailer (with a key), a trailer
        without a key.
    """

    def __init__(self, key: bytes | None, newest: int = 0):
        self.key, self.newest = key, newest
        self.bad_tags = self.replayed = self.unsigned = self.unexpected = 0

    def check(self, signature: Signature | None, advance: bool = True) -> str | None:
        """None when the frame may be used; else why not (``"unsigned"``, ``"tag"``,
        ``"old"``, ``"unexpected"``), counted. An accepted timestamp becomes the newest,
        unless ``advance`` is false (then :meth:`advance` does it, once the receiver knows
        the frame is the session's: a rig does not let another key holder's clock, ahead
        of the owner's, lock the owner out)."""
        if self.key is None:
            if signature is None:
                return None
            self.unexpected += 1
            return "unexpected"
        if signature is None:
            self.unsigned += 1
            return "unsigned"
        if not hmac.compare_digest(signature.tag, compute_tag(self.key, signature.signed)):
            self.bad_tags += 1
            return "tag"
        if signature.timestamp <= self.newest:
            self.replayed += 1
            return "old"
        if advance:
            self.advance(signature)
        return None

    def advance(self, signature: Signature | None) -> None:
        """Take the timestamp of a frame :meth:`check` accepted as the newest."""
        if signature is not None and self.key is not None:
            self.newest = max(self.newest, signature.timestamp)


# ---- key files ----
def make_key_file(path: Path) -> None:
    """Write a new random key to ``path`` (64 hex digits and a newline), readable by its
    owner only (mode 0600). An existing file is never replaced.

    Raises
    ------
    KeyFileError
        The file exists, or cannot be created.
    """
    path = Path(path)
    try:
        descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise KeyFileError(f"{path} exists: not replaced (a rig's key is kept; remove it yourself to make a new "
                           "one, and give the new one to the rig and every PC)") from None
    except OSError as error:
        raise KeyFileError(f"{path}: cannot create it ({error.strerror or error})") from None
    with os.fdopen(descriptor, "w") as out:
        os.fchmod(out.fileno(), 0o600)  # whatever the umask
        out.write(os.urandom(KEY_SIZE).hex() + "\n")


def read_key_file(path: Path) -> bytes:
    """The key of a key file of :func:`make_key_file`.

    Raises
    ------
    KeyFileError
        Missing or unreadable, readable or writable by others than its owner (a shared
        secret that others can read is no secret), or not 64 hex digits.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
        text = path.read_bytes()
    except OSError as error:
        raise KeyFileError(f"{path}: cannot read it ({error.strerror or error})") from None
    if not stat.S_ISREG(mode):
        raise KeyFileError(f"{path} is not a file")
    if mode & 0o077:
        raise KeyFileError(f"{path} is readable or writable by others (mode {stat.S_IMODE(mode):04o}): "
                           f"chmod 600 {path}")
    try:
        key = bytes.fromhex(text.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_SIZE:
        raise KeyFileError(f"{path} is not a key file: expected {2 * KEY_SIZE} hex digits on one line "
                           "(make one with ip3d rig-key FILE)")
    return key
