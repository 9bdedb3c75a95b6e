"""The examples section of ``docs/protocol.md``: every message type and a camera fragment,
as the code encodes them (header, payload, CRC and the bytes on the wire).

``python -m ip3d.hardware_io.protocol_doc`` prints the section; ``tests/test_protocol.py``
checks that the document holds exactly this text between its ``examples`` markers.
"""
from __future__ import annotations

import enum

import numpy as np

from ip3d.hardware_io.camera_stream import CAMERA_HEADER_SIZE, split_camera_frame
from ip3d.hardware_io.protocol import (
    CRC_SIZE, HEADER_SIZE, PROTOCOL_VERSION, STATUS_ENABLED, STATUS_ZEROED, Disable, Enable, Hello, HelloReply,
    Message, MsgType, Nack, NackReason, SetVoltages, Telemetry, ZeroEncoders, crc16, encode, pack_frame,
    unpack_header,
)

__all__ = ["format_examples", "format_signing_vectors", "SIGNING_KEY", "SIGNING_TIMESTAMP"]

SIGNING_KEY = bytes(range(32))  # the test vectors' key: 00 01 .. 1f (never a rig's key)
SIGNING_TIMESTAMP = 0x0123456789AB  # the first test vector's timestamp [10 us since 2015-01-01]

def _hex(data: bytes, indent: str = "    ", per_line: int = 16) -> str:
    return "\n".join(indent + " ".join(f"{b:02x}" for b in data[i:i + per_line])
                     for i in range(0, len(data), per_line)) or indent + "(none)"


def _labelled(label: str, data: bytes) -> str:
    lines = _hex(data, indent="").splitlines() if data else ["(empty)"]
    return "\n".join(f"    {label if k == 0 else '':<8} {line}" for k, line in enumerate(lines))


def _field_text(name: str, value) -> str:
    if isinstance(value, enum.Enum):
        return f"{type(value).__name__}.{value.name}"
    if name in ("nonce", "status", "faults"):
        return f"0x{value:0{8 if name == 'nonce' else 4}x}"
    return repr(value)


def _examples() -> list[tuple[str, Message, int, int]]:
    nonce = 0x12345678
    return [
        ("HELLO (PC -> rig)", Hello(1, 1, nonce), 0, PROTOCOL_VERSION),
        ("HELLO_REPLY (rig -> PC)", HelloReply(1, nonce, 50000.0, 50000.0, 12.0, 1000, 5, 1000, "ip3d-rig 1.0.0"),
         0, PROTOCOL_VERSION),
        ("ZERO_ENCODERS (PC -> rig)", ZeroEncoders(), 1, PROTOCOL_VERSION),
        ("ENABLE with a 50 ms watchdog (PC -> rig)", Enable(50), 2, PROTOCOL_VERSION),
        ("SET_VOLTAGES vx = 1.5 V, vy = -2.25 V (PC -> rig)", SetVoltages(1.5, -2.25), 3, PROTOCOL_VERSION),
        ("TELEMETRY (rig -> PC)", Telemetry(time_us=1234567, counts_x=2500, counts_y=-1000, voltage_x=1.5,
                                            voltage_y=-2.25, last_seq=3, status=STATUS_ENABLED | STATUS_ZEROED),
         17, PROTOCOL_VERSION),
        ("NACK: SET_VOLTAGES seq 5 while disabled (rig -> PC)", Nack(NackReason.NOT_ENABLED, MsgType.SET_VOLTAGES, 5),
         18, PROTOCOL_VERSION),
        ("NACK: SET_VOLTAGES seq 6 with vy = NaN, now 0 V (rig -> PC)",
         Nack(NackReason.BAD_VALUE, MsgType.SET_VOLTAGES, 6, detail=4), 19, PROTOCOL_VERSION),
        ("DISABLE (PC -> rig), sequence number wrapping at 65535", Disable(), 65535, PROTOCOL_VERSION),
    ]


def format_examples() -> str:
    """The examples section of docs/protocol.md (between its ``examples`` markers)."""
    parts = []
    for title, message, seq, version in _examples():
        raw = pack_frame(message, seq, version)
        wire = encode(message, seq, version)
        header = unpack_header(raw)
        fields = ", ".join(f"{k}={_field_text(k, v)}" for k, v in vars(message).items())
        parts.append(
            f"#### {title}\n\n"
            f"`{type(message).__name__}({fields})`, seq {seq}\n\n"
            f"header: version {header.version}, type 0x{header.msg_type:02x} ({MsgType(header.msg_type).name}), "
            f"seq {header.seq}, length {header.length}; CRC 0x{crc16(raw[:-2]):04x}\n\n"
            f"frame before COBS ({len(raw)} bytes):\n\n"
            f"{_labelled('header', raw[:HEADER_SIZE])}\n"
            f"{_labelled('payload', raw[HEADER_SIZE:-CRC_SIZE])}\n"
            f"{_labelled('crc', raw[-CRC_SIZE:])}\n\n"
            f"on the wire ({len(wire)} bytes, COBS and the 0x00 delimiter):\n\n"
            f"{_hex(wire)}\n")
    image = (np.arange(600 * 800, dtype=np.uint32) % 251).astype(np.uint8).reshape(600, 800)
    fragments = split_camera_frame(7, 1234567, image)
    first = fragments[0]
    parts.append(
        "#### Camera fragment (virtual rig -> PC, camera socket)\n\n"
        f"frame 7 at 1234567 us, 800x600, fragment 0 of {len(fragments)}, offset 0; the pixels of the example are "
        f"`(row * 800 + column) % 251`; datagram of {len(first)} bytes, header and the first 8 pixels:\n\n"
        f"{_hex(first[:CAMERA_HEADER_SIZE + 8])}\n\n"
        f"the last fragment (index {len(fragments) - 1}) starts with:\n\n"
        f"{_hex(fragments[-1][:CAMERA_HEADER_SIZE])}\n")
    return "\n".join(parts)


def _signing_examples() -> list[tuple[str, Message, int]]:
    return [
        ("signed HELLO (PC -> rig)", Hello(1, 1, 0x12345678), 0),
        ("signed SET_VOLTAGES vx = 1.5 V, vy = -2.25 V (PC -> rig)", SetVoltages(1.5, -2.25), 3),
        ("signed NACK AUTH_FAILED: an unsigned SET_VOLTAGES seq 9 (rig -> PC)",
         Nack(NackReason.AUTH_FAILED, MsgType.SET_VOLTAGES, 9, detail=1), 4),
    ]


def format_signing_vectors() -> str:
    """The test vectors of docs/protocol.md section 17 (between its ``signing`` markers):
    key 00..1f, timestamps from :data:`SIGNING_TIMESTAMP` on, one per frame."""
    import hashlib
    import hmac

    from ip3d.hardware_io.signing import TAG_SIZE, TIMESTAMP_SIZE, Signer

    signer = Signer(SIGNING_KEY)
    parts = [f"key (32 bytes):\n\n{_hex(SIGNING_KEY)}\n"]
    for k, (title, message, seq) in enumerate(_signing_examples()):
        timestamp = SIGNING_TIMESTAMP + k
        raw = pack_frame(message, seq, PROTOCOL_VERSION, signer, timestamp)
        wire = encode_raw(raw)
        end = len(raw) - CRC_SIZE - TAG_SIZE
        signed = raw[:end]
        full = hmac.new(SIGNING_KEY, signed, hashlib.sha256).digest()
        length = unpack_header(raw).length
        fields = ", ".join(f"{name}={_field_text(name, value)}" for name, value in vars(message).items())
        parts.append(
            f"#### {title}\n\n"
            f"`{type(message).__name__}({fields})`, seq {seq}, timestamp 0x{timestamp:012x}\n\n"
            f"HMAC-SHA256 input (header, payload, timestamp; {len(signed)} bytes):\n\n{_hex(signed)}\n\n"
            f"HMAC-SHA256:\n\n{_hex(full)}\n\n"
            f"frame before COBS ({len(raw)} bytes; the tag is the HMAC's first {TAG_SIZE} bytes, the CRC "
            f"0x{crc16(raw[:-CRC_SIZE]):04x} covers everything before it):\n\n"
            f"{_labelled('header', raw[:HEADER_SIZE])}\n"
            f"{_labelled('payload', raw[HEADER_SIZE:HEADER_SIZE + length])}\n"
            f"{_labelled('time', raw[HEADER_SIZE + length:HEADER_SIZE + length + TIMESTAMP_SIZE])}\n"
            f"{_labelled('tag', raw[end:end + TAG_SIZE])}\n"
            f"{_labelled('crc', raw[-CRC_SIZE:])}\n\n"
            f"on the wire ({len(wire)} bytes):\n\n{_hex(wire)}\n")
    return "\n".join(parts)


def encode_raw(raw: bytes) -> bytes:
    """The wire bytes of a frame before COBS: COBS and the 0x00 delimiter."""
    from ip3d.hardware_io.protocol import cobs_encode

    return cobs_encode(raw) + b"\x00"


if __name__ == "__main__":
    import sys

    print(format_signing_vectors() if sys.argv[1:] == ["signing"] else format_examples())
