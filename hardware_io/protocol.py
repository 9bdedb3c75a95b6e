"""The wire protocol between the PC and the rig's microcontroller, and the camera stream.

``docs/protocol.md`` is the specification; this module is its reference implementation
on the PC side (and for the virtual rig, which speaks the rig's side). Every frame is::

    version u8 | type u8 | seq u16 | length u16 | payload[length] | crc u16

little-endian, the CRC-16/CCITT-FALSE over everything before it, then COBS-encoded and
terminated by a 0x00 delimiter. A serial line carries the frames back to back; UDP carries
exactly one frame (the same bytes) per datagram.

Sending::

    wire = encode(SetVoltages(1.5, -2.25), seq)        # COBS frame with its trailing 0x00

Receiving from a byte stream (never raises on garbage; counts what it drops)::

    decoder = FrameDecoder()
    for frame in decoder.feed(chunk):
        frame.seq, frame.message                        # e.g. 17, Telemetry(...)

and from a datagram: ``decode_datagram(data)`` (or ``decoder.feed_datagram(data)`` to count).
:class:`SequenceTracker` classifies received sequence numbers (gaps, duplicates, late and
stale frames). The camera stream of the virtual rig (800x600 greyscale frames in UDP
fragments) is :func:`split_camera_frame` and :class:`CameraFrameAssembler`.

``python -m hardware_io.protocol`` prints the examples section of ``docs/protocol.md``.
"""
from __future__ import annotations

import binascii
import enum
import math
import struct
import time
from dataclasses import dataclass
from typing import Callable, ClassVar, NamedTuple, Union

import numpy as np

__all__ = [
    "PROTOCOL_VERSION", "HEADER_SIZE", "CRC_SIZE", "MAX_PAYLOAD", "MAX_FRAME", "MAX_ENCODED_FRAME",
    "DEFAULT_WATCHDOG_MS", "FIRMWARE_ID_MAX", "FROZEN_TYPES",
    "MsgType", "NackReason",
    "Hello", "HelloReply", "Enable", "Disable", "SetVoltages", "ZeroEncoders", "Telemetry", "Nack",
    "Message", "Frame", "Header", "FrameError", "CobsError",
    "crc16", "cobs_encode", "cobs_decode", "pack_frame", "parse_frame", "encode", "decode_datagram", "payload_size",
    "FrameDecoder", "SeqEvent", "SequenceTracker",
    "describe_status", "describe_faults",
    "CAMERA_MAGIC", "CAMERA_VERSION", "CAMERA_FORMAT_GREY8", "CAMERA_HEADER_SIZE", "CAMERA_MAX_PAYLOAD",
    "DEFAULT_CAMERA_PAYLOAD", "CameraFragment", "CameraFrame", "parse_camera_fragment", "split_camera_frame",
    "CameraFrameAssembler", "format_examples",
]

# --------------------------------------------------------------------------------------
# Constants
# --------------------------------------------------------------------------------------

PROTOCOL_VERSION = 1
"""The protocol version this module speaks (the only one so far)."""

HEADER_SIZE = 6
CRC_SIZE = 2
MAX_PAYLOAD = 248
MAX_FRAME = HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE            # 256 bytes before COBS
MAX_ENCODED_FRAME = MAX_FRAME + MAX_FRAME // 254 + 1        # 258 bytes of COBS, delimiter not counted
DEFAULT_WATCHDOG_MS = 50
FIRMWARE_ID_MAX = 64

# Status bits (TELEMETRY.status): the rig's state now; WATCHDOG and FAULT are latched.
STATUS_ENABLED = 1 << 0          # drives enabled, SET_VOLTAGES applied
STATUS_WATCHDOG = 1 << 1         # the watchdog tripped; latched until the next accepted ENABLE
STATUS_LIMIT_X_NEG = 1 << 2      # limit switch at the negative end of x is pressed (live)
STATUS_LIMIT_X_POS = 1 << 3
STATUS_LIMIT_Y_NEG = 1 << 4
STATUS_LIMIT_Y_POS = 1 << 5
STATUS_DRIVE_FAULT = 1 << 6      # a motor drive signals a fault now (live)
STATUS_ESTOP = 1 << 7            # the emergency stop is pressed (live)
STATUS_FAULT = 1 << 8            # the fault field is non-zero (some fault is latched)
STATUS_VOLTAGE_LIMITED = 1 << 9  # the last applied command was clipped (max voltage or limit switch)
STATUS_ZEROED = 1 << 10          # the encoders have been zeroed since power-up
STATUS_VIRTUAL = 1 << 11         # this is the virtual (simulated) rig
STATUS_LIMIT_X = STATUS_LIMIT_X_NEG | STATUS_LIMIT_X_POS
STATUS_LIMIT_Y = STATUS_LIMIT_Y_NEG | STATUS_LIMIT_Y_POS

# Fault bits (TELEMETRY.faults): latched; an accepted ENABLE clears those whose cause is gone.
FAULT_DRIVE_X = 1 << 0           # the x drive reported a fault (over-current, over-temperature, ...)
FAULT_DRIVE_Y = 1 << 1
FAULT_LIMIT_X = 1 << 2           # an x limit switch closed while enabled
FAULT_LIMIT_Y = 1 << 3
FAULT_ESTOP = 1 << 4             # the emergency stop was pressed
FAULT_ENCODER_X = 1 << 5         # illegal quadrature transition / counter overflow on x
FAULT_ENCODER_Y = 1 << 6
FAULT_SUPPLY = 1 << 7            # drive supply out of range
FAULT_OVERRUN = 1 << 8           # the rig's control cycle overran its period
FAULT_INTERNAL = 1 << 9          # firmware self-check failed

__all__ += [name for name in list(globals()) if name.startswith(("STATUS_", "FAULT_"))]

STATUS_NAMES = {STATUS_ENABLED: "ENABLED", STATUS_WATCHDOG: "WATCHDOG", STATUS_LIMIT_X_NEG: "LIMIT_X_NEG",
                STATUS_LIMIT_X_POS: "LIMIT_X_POS", STATUS_LIMIT_Y_NEG: "LIMIT_Y_NEG",
                STATUS_LIMIT_Y_POS: "LIMIT_Y_POS", STATUS_DRIVE_FAULT: "DRIVE_FAULT", STATUS_ESTOP: "ESTOP",
                STATUS_FAULT: "FAULT", STATUS_VOLTAGE_LIMITED: "VOLTAGE_LIMITED", STATUS_ZEROED: "ZEROED",
                STATUS_VIRTUAL: "VIRTUAL"}
FAULT_NAMES = {FAULT_DRIVE_X: "DRIVE_X", FAULT_DRIVE_Y: "DRIVE_Y", FAULT_LIMIT_X: "LIMIT_X",
               FAULT_LIMIT_Y: "LIMIT_Y", FAULT_ESTOP: "ESTOP", FAULT_ENCODER_X: "ENCODER_X",
               FAULT_ENCODER_Y: "ENCODER_Y", FAULT_SUPPLY: "SUPPLY", FAULT_OVERRUN: "OVERRUN",
               FAULT_INTERNAL: "INTERNAL"}


def _describe(bits: int, names: dict) -> list[str]:
    out = [name for bit, name in names.items() if bits & bit]
    rest = bits & ~sum(names)
    if rest:
        out.append(f"0x{rest:04x}")
    return out


def describe_status(bits: int) -> list[str]:
    """Names of the set status bits (unknown bits as one hex value), e.g. ``['ENABLED', 'ZEROED']``."""
    return _describe(bits, STATUS_NAMES)


def describe_faults(bits: int) -> list[str]:
    """Names of the set fault bits (unknown bits as one hex value)."""
    return _describe(bits, FAULT_NAMES)


class MsgType(enum.IntEnum):
    """Message types; the high bit is the direction (0: PC -> rig, 1: rig -> PC)."""

    HELLO = 0x01
    ENABLE = 0x02
    DISABLE = 0x03
    SET_VOLTAGES = 0x04
    ZERO_ENCODERS = 0x05
    HELLO_REPLY = 0x81
    TELEMETRY = 0x82
    NACK = 0x83


FROZEN_TYPES = frozenset({MsgType.HELLO, MsgType.DISABLE, MsgType.HELLO_REPLY, MsgType.NACK})
"""Types whose payload is the same in every protocol version: decoded whatever the version byte."""


class NackReason(enum.IntEnum):
    """Why the rig rejected a frame (NACK.reason); NACK.detail depends on the reason."""

    VERSION_MISMATCH = 1   # detail: rig's min version | max version << 8
    NO_SESSION = 2         # a command before a successful HELLO
    UNKNOWN_TYPE = 3
    BAD_LENGTH = 4         # detail: the expected payload length
    BAD_VALUE = 5          # detail: payload offset of the offending field
    NOT_ENABLED = 6        # SET_VOLTAGES while disabled
    WRONG_STATE = 7        # ZERO_ENCODERS while enabled
    FAULT_ACTIVE = 8       # ENABLE while a fault cause persists; detail: those fault bits
    STALE_SEQUENCE = 9     # duplicate or older sequence number; detail: the last accepted seq


# --------------------------------------------------------------------------------------
# CRC and COBS
# --------------------------------------------------------------------------------------

def crc16(data: bytes, init: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR.

    The check value (of ``b"123456789"``) is 0x29B1. ``binascii.crc_hqx`` is this CRC
    (MSB first, poly 0x1021) with a caller-given initial value.
    """
    return binascii.crc_hqx(data, init)


class CobsError(ValueError):
    """Not a valid COBS encoding."""


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing of ``data``: the result has no 0x00 byte.

    The delimiter is not included. A final run of exactly a multiple of 254 non-zero bytes
    gets no trailing 0x01 code (the minimal encoding, as in Cheshire and Baker's paper);
    decoders accept either form. The output is at most ``len(data) + len(data) // 254 + 1``
    bytes long.
    """
    out = bytearray()
    runs = bytes(data).split(b"\x00")
    last = len(runs) - 1
    for k, run in enumerate(runs):
        i, n = 0, len(run)
        while n - i >= 254:
            out.append(0xFF)
            out += run[i:i + 254]
            i += 254
        if k < last or i < n or n == 0:
            out.append(n - i + 1)
            out += run[i:]
    return bytes(out)


def cobs_decode(encoded: bytes) -> bytes:
    """Inverse of :func:`cobs_encode` (``encoded`` without the delimiter).

    Raises
    ------
    CobsError
        If ``encoded`` is empty, contains 0x00, or a code byte points past its end.
    """
    enc = bytes(encoded)
    n = len(enc)
    if n == 0:
        raise CobsError("empty COBS frame")
    out = bytearray()
    i = 0
    while i < n:
        code = enc[i]
        if code == 0:
            raise CobsError(f"0x00 inside a COBS frame at offset {i}")
        j = i + code
        if j > n:
            raise CobsError(f"COBS code 0x{code:02x} at offset {i} runs past the end ({n} bytes)")
        block = enc[i + 1:j]
        if 0 in block:
            raise CobsError(f"0x00 inside a COBS frame after offset {i}")
        out += block
        i = j
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# --------------------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------------------

class FrameError(ValueError):
    """A received frame that cannot be used.

    ``reason`` is one of ``"cobs"``, ``"short"``, ``"long"``, ``"crc"``, ``"length"``
    (length field does not match the frame), ``"type"`` (unknown type), ``"version"``
    (version byte is not :data:`PROTOCOL_VERSION` for a type outside :data:`FROZEN_TYPES`),
    ``"payload"`` (wrong payload size for the type) or ``"overflow"`` (no delimiter within
    :data:`MAX_ENCODED_FRAME` bytes). ``header`` is the :class:`Header` when the CRC was
    good (so the receiver can NACK the sequence number), else None; ``carried`` is then the
    payload size the frame carried [bytes] (the size less header and CRC).
    """

    def __init__(self, reason: str, detail: str, header: "Header | None" = None, carried: int | None = None):
        self.reason, self.detail, self.header, self.carried = reason, detail, header, carried
        super().__init__(f"{reason}: {detail}")


def _uint(name: str, value, bits: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if not 0 <= value < 1 << bits:
        raise ValueError(f"{name} must be in 0..{(1 << bits) - 1}, got {value}")
    return value


def _int(name: str, value, bits: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if not -(1 << (bits - 1)) <= value < 1 << (bits - 1):
        raise ValueError(f"{name} must be in {-(1 << (bits - 1))}..{(1 << (bits - 1)) - 1}, got {value}")
    return value


_F32_MAX = float(np.finfo(np.float32).max)


def _f32(name: str, value) -> float:
    value = float(value)
    if not math.isfinite(value) or abs(value) > _F32_MAX:
        raise ValueError(f"{name} must be a finite float32, got {value!r}")
    return value


class _Message:
    TYPE: ClassVar[MsgType]
    _FORMAT: ClassVar[struct.Struct]

    def _pack(self) -> bytes:  # pragma: no cover - every message overrides or uses the default
        raise NotImplementedError

    @classmethod
    def _unpack(cls, payload: bytes):
        if len(payload) != cls._FORMAT.size:
            raise FrameError("payload", f"{cls.TYPE.name} payload is {len(payload)} bytes, expected "
                             f"{cls._FORMAT.size}")
        return cls(*cls._FORMAT.unpack(payload))


@dataclass(frozen=True)
class Hello(_Message):
    """PC -> rig: open a session. Payload (frozen in every version): min_version u8,
    max_version u8, nonce u32.

    Parameters
    ----------
    min_version, max_version : int
        The protocol versions the PC speaks; the rig picks the highest one it also speaks.
    nonce : int
        A random u32 the rig echoes in HELLO_REPLY (tells the reply to this HELLO apart).
    """

    min_version: int = PROTOCOL_VERSION
    max_version: int = PROTOCOL_VERSION
    nonce: int = 0

    TYPE: ClassVar[MsgType] = MsgType.HELLO
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBI")

    def _pack(self) -> bytes:
        lo, hi = _uint("min_version", self.min_version, 8), _uint("max_version", self.max_version, 8)
        if lo > hi:
            raise ValueError(f"min_version {lo} > max_version {hi}")
        return self._FORMAT.pack(lo, hi, _uint("nonce", self.nonce, 32))


@dataclass(frozen=True)
class HelloReply(_Message):
    """Rig -> PC: the session is open. Payload (frozen in every version): version u8,
    reserved u8 (0), nonce u32, counts_per_m_x f32, counts_per_m_y f32, max_voltage f32,
    telemetry_period_us u32, watchdog_min_ms u16, watchdog_max_ms u16, then the firmware id
    (UTF-8, the rest of the payload, at most :data:`FIRMWARE_ID_MAX` bytes).

    Parameters
    ----------
    version : int
        The protocol version of the session (every later frame carries it).
    nonce : int
        The nonce of the HELLO being answered.
    counts_per_m_x, counts_per_m_y : float
        Encoder scale: position [m] = counts / counts_per_m (the sign gives the direction).
    max_voltage : float
        The drives' limit [V]; SET_VOLTAGES beyond it is clipped.
    telemetry_period_us : int
        TELEMETRY is sent every this many microseconds of rig time.
    watchdog_min_ms, watchdog_max_ms : int
        The range of ENABLE.watchdog_ms the rig accepts.
    firmware_id : str
        Name and version of the firmware, e.g. ``"ip3d-rig 1.2.0 (a1b2c3d)"``.
    """

    version: int
    nonce: int
    counts_per_m_x: float
    counts_per_m_y: float
    max_voltage: float
    telemetry_period_us: int = 1000
    watchdog_min_ms: int = 5
    watchdog_max_ms: int = 1000
    firmware_id: str = ""

    TYPE: ClassVar[MsgType] = MsgType.HELLO_REPLY
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBIfffIHH")

    def _pack(self) -> bytes:
        fw = self.firmware_id.encode("utf-8")
        if len(fw) > FIRMWARE_ID_MAX:
            raise ValueError(f"firmware_id is {len(fw)} bytes of UTF-8, at most {FIRMWARE_ID_MAX}")
        return self._FORMAT.pack(
            _uint("version", self.version, 8), 0, _uint("nonce", self.nonce, 32),
            _f32("counts_per_m_x", self.counts_per_m_x), _f32("counts_per_m_y", self.counts_per_m_y),
            _f32("max_voltage", self.max_voltage), _uint("telemetry_period_us", self.telemetry_period_us, 32),
            _uint("watchdog_min_ms", self.watchdog_min_ms, 16), _uint("watchdog_max_ms", self.watchdog_max_ms, 16),
        ) + fw

    @classmethod
    def _unpack(cls, payload: bytes):
        size = cls._FORMAT.size
        if len(payload) < size:
            raise FrameError("payload", f"HELLO_REPLY payload is {len(payload)} bytes, expected >= {size}")
        version, _reserved, nonce, cx, cy, vmax, period, wmin, wmax = cls._FORMAT.unpack_from(payload)
        return cls(version, nonce, cx, cy, vmax, period, wmin, wmax, payload[size:].decode("utf-8", "replace"))


@dataclass(frozen=True)
class Enable(_Message):
    """PC -> rig: enable the drives (at 0 V) and arm the watchdog. Payload: watchdog_ms u16.

    Parameters
    ----------
    watchdog_ms : int
        The watchdog timeout [ms], 1..65535 on the wire; the rig accepts
        HELLO_REPLY.watchdog_min_ms..watchdog_max_ms. Every accepted SET_VOLTAGES or
        ENABLE restarts it; on expiry the rig goes to 0 V and disables itself.
    """

    watchdog_ms: int = DEFAULT_WATCHDOG_MS

    TYPE: ClassVar[MsgType] = MsgType.ENABLE
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<H")

    def _pack(self) -> bytes:
        if _uint("watchdog_ms", self.watchdog_ms, 16) == 0:
            raise ValueError("watchdog_ms must be >= 1 (the watchdog cannot be switched off)")
        return self._FORMAT.pack(self.watchdog_ms)


@dataclass(frozen=True)
class _Empty(_Message):
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<")

    def _pack(self) -> bytes:
        return b""


@dataclass(frozen=True)
class Disable(_Empty):
    """PC -> rig: 0 V and drives disabled. Empty payload. Honoured whenever its CRC is
    good, whatever its version byte, sequence number or the session state."""

    TYPE: ClassVar[MsgType] = MsgType.DISABLE


@dataclass(frozen=True)
class ZeroEncoders(_Empty):
    """PC -> rig: set both encoder counts to 0 (only while disabled). Empty payload."""

    TYPE: ClassVar[MsgType] = MsgType.ZERO_ENCODERS


@dataclass(frozen=True)
class SetVoltages(_Message):
    """PC -> rig: the drive voltages [V] from now on. Payload: vx f32, vy f32.

    The rig clips them to +-max_voltage (and to 0 V towards a pressed limit switch) and
    rejects non-finite values (NACK BAD_VALUE). Accepted only while enabled.
    """

    vx: float
    vy: float

    TYPE: ClassVar[MsgType] = MsgType.SET_VOLTAGES
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<ff")

    def _pack(self) -> bytes:
        return self._FORMAT.pack(_f32("vx", self.vx), _f32("vy", self.vy))


@dataclass(frozen=True)
class Telemetry(_Message):
    """Rig -> PC, every telemetry period. Payload (38 bytes): time_us u64, counts_x i32,
    counts_y i32, voltage_x f32, voltage_y f32, last_seq u16, status u16, faults u16,
    rx_crc_errors u16, rx_malformed u16, rx_lost u16, rx_stale u16.

    Parameters
    ----------
    time_us : int
        Rig time [us since power-up] at which the encoders were latched.
    counts_x, counts_y : int
        Encoder counts (see HELLO_REPLY.counts_per_m_*).
    voltage_x, voltage_y : float
        The voltages being applied [V] (after clipping; 0 when disabled).
    last_seq : int
        Sequence number of the last PC frame the rig applied.
    status, faults : int
        ``STATUS_*`` and ``FAULT_*`` bits.
    rx_crc_errors, rx_malformed, rx_lost, rx_stale : int
        Receive counters of this session (u16, wrapping: larger counts are sent modulo
        65536): frames dropped for their CRC, malformed frames, frames missing from the
        PC's sequence, duplicate or older frames.
    """

    time_us: int
    counts_x: int
    counts_y: int
    voltage_x: float
    voltage_y: float
    last_seq: int
    status: int
    faults: int = 0
    rx_crc_errors: int = 0
    rx_malformed: int = 0
    rx_lost: int = 0
    rx_stale: int = 0

    TYPE: ClassVar[MsgType] = MsgType.TELEMETRY
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<QiiffHHHHHHH")

    def _pack(self) -> bytes:
        return self._FORMAT.pack(
            _uint("time_us", self.time_us, 64), _int("counts_x", self.counts_x, 32),
            _int("counts_y", self.counts_y, 32), _f32("voltage_x", self.voltage_x),
            _f32("voltage_y", self.voltage_y), _uint("last_seq", self.last_seq, 16),
            _uint("status", self.status, 16), _uint("faults", self.faults, 16),
            *(_uint(name, getattr(self, name), 64) & 0xFFFF
              for name in ("rx_crc_errors", "rx_malformed", "rx_lost", "rx_stale")))


@dataclass(frozen=True)
class Nack(_Message):
    """Rig -> PC: a frame with a good CRC was rejected. Payload (frozen in every version):
    reason u8, rejected_type u8, rejected_seq u16, detail u16.

    ``reason`` is a :class:`NackReason` when known (a plain int otherwise).
    """

    reason: int
    rejected_type: int
    rejected_seq: int
    detail: int = 0

    TYPE: ClassVar[MsgType] = MsgType.NACK
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBHH")

    def _pack(self) -> bytes:
        return self._FORMAT.pack(_uint("reason", self.reason, 8), _uint("rejected_type", self.rejected_type, 8),
                                 _uint("rejected_seq", self.rejected_seq, 16), _uint("detail", self.detail, 16))

    @classmethod
    def _unpack(cls, payload: bytes):
        nack = super()._unpack(payload)
        try:
            reason = NackReason(nack.reason)
        except ValueError:
            return nack
        return cls(reason, nack.rejected_type, nack.rejected_seq, nack.detail)


Message = Union[Hello, HelloReply, Enable, Disable, SetVoltages, ZeroEncoders, Telemetry, Nack]
_CLASSES = {cls.TYPE: cls for cls in (Hello, HelloReply, Enable, Disable, SetVoltages, ZeroEncoders, Telemetry, Nack)}


class Header(NamedTuple):
    """The 6-byte frame header."""

    version: int
    msg_type: int
    seq: int
    length: int


_HEADER = struct.Struct("<BBHH")


@dataclass(frozen=True)
class Frame:
    """A received frame: its sequence number, the message and the header's version byte."""

    seq: int
    message: Message
    version: int = PROTOCOL_VERSION


# --------------------------------------------------------------------------------------
# Encoding and decoding
# --------------------------------------------------------------------------------------

def pack_frame(message: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """The frame before COBS: header, payload and CRC (little-endian).

    Raises
    ------
    ValueError
        A field out of its range (or not finite), a sequence number outside 0..65535.
    """
    if not isinstance(message, _Message) or type(message) not in _CLASSES.values():
        raise ValueError(f"not a protocol message: {message!r}")
    payload = message._pack()
    if len(payload) > MAX_PAYLOAD:  # pragma: no cover - no message is that long
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = _HEADER.pack(_uint("version", version, 8), message.TYPE, _uint("seq", seq, 16), len(payload)) + payload
    return body + struct.pack("<H", crc16(body))


def encode(message: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """The bytes to send for ``message``: COBS of :func:`pack_frame` and the 0x00 delimiter.

    The same bytes go into a serial stream or, as one datagram, over UDP.

    Parameters
    ----------
    message : Message
    seq : int
        The sender's sequence number, 0..65535 (one counter per direction, +1 per frame,
        wrapping).
    version : int
        The header's version byte (the session's version; a HELLO may carry the PC's
        max version, which the rig ignores).

    Returns
    -------
    bytes
    """
    return cobs_encode(pack_frame(message, seq, version)) + b"\x00"


def parse_frame(raw: bytes) -> Frame:
    """Check and decode a frame before COBS (header, payload, CRC).

    Raises
    ------
    FrameError
        With ``reason`` ``"short"``, ``"long"``, ``"crc"``, ``"length"``, ``"type"``,
        ``"version"`` or ``"payload"``.
    """
    n = len(raw)
    if n < HEADER_SIZE + CRC_SIZE:
        raise FrameError("short", f"frame of {n} bytes, at least {HEADER_SIZE + CRC_SIZE}")
    if n > MAX_FRAME:
        raise FrameError("long", f"frame of {n} bytes, at most {MAX_FRAME}")
    crc = raw[-2] | raw[-1] << 8
    computed = crc16(raw[:-2])
    if crc != computed:
        raise FrameError("crc", f"CRC 0x{crc:04x}, computed 0x{computed:04x}")
    header = Header(*_HEADER.unpack_from(raw))
    carried = n - HEADER_SIZE - CRC_SIZE
    if header.length != carried:
        raise FrameError("length", f"length field {header.length}, frame carries {carried}", header, carried)
    cls = _CLASSES.get(header.msg_type)
    if cls is None:
        raise FrameError("type", f"unknown message type 0x{header.msg_type:02x}", header, carried)
    if header.version != PROTOCOL_VERSION and cls.TYPE not in FROZEN_TYPES:
        raise FrameError("version", f"{cls.TYPE.name} of protocol version {header.version}, "
                         f"this side speaks {PROTOCOL_VERSION}", header, carried)
    try:
        message = cls._unpack(raw[HEADER_SIZE:-CRC_SIZE])
    except FrameError as error:
        raise FrameError(error.reason, error.detail, header, carried) from None
    return Frame(header.seq, message, header.version)


def payload_size(msg_type: int) -> int:
    """The payload size [bytes] a message type must carry (for HELLO_REPLY, its fixed part)."""
    return _CLASSES[msg_type]._FORMAT.size


def _decode_encoded(encoded: bytes) -> Frame:
    if len(encoded) > MAX_ENCODED_FRAME:
        raise FrameError("long", f"COBS frame of {len(encoded)} bytes, at most {MAX_ENCODED_FRAME}")
    try:
        raw = cobs_decode(encoded)
    except CobsError as error:
        raise FrameError("cobs", str(error)) from None
    return parse_frame(raw)


def decode_datagram(data: bytes) -> Frame | None:
    """The frame of one UDP datagram (with or without its trailing 0x00), or None if it is
    not a valid frame. Never raises; use :meth:`FrameDecoder.feed_datagram` to count errors."""
    try:
        return _decode_encoded(_strip_delimiter(data))
    except FrameError:
        return None


def _strip_delimiter(data: bytes) -> bytes:
    data = bytes(data)
    return data[:-1] if data.endswith(b"\x00") else data


_MALFORMED = frozenset({"cobs", "short", "long", "length", "type", "payload", "overflow"})


class FrameDecoder:
    """Frames out of a byte stream; resynchronises at every 0x00 delimiter.

    :meth:`feed` never raises on bad input: a frame that fails COBS, the length checks or
    the CRC is dropped and counted, and decoding restarts after the next delimiter.
    Bytes without a delimiter beyond :data:`MAX_ENCODED_FRAME` are discarded up to the
    next delimiter (one ``malformed`` frame). Empty frames (two delimiters in a row) are
    ignored silently: senders may send a lone 0x00 to flush the receiver.

    Parameters
    ----------
    on_reject : callable, optional
        Called as ``on_reject(error)`` with the :class:`FrameError` of every dropped frame;
        ``error.header`` is set when the CRC was good (the rig NACKs those).

    Attributes
    ----------
    frames : int
        Good frames delivered.
    crc_errors : int
        Frames dropped for a wrong CRC.
    malformed : int
        Frames dropped for anything else but the version: bad COBS, too short or too long,
        length field, unknown type, payload size.
    version_errors : int
        Good frames of a version this side does not speak (outside :data:`FROZEN_TYPES`).
    dropped_bytes : int
        Received bytes that were not part of a delivered frame (delimiters not counted).
    """

    def __init__(self, on_reject: Callable[[FrameError], None] | None = None):
        self.on_reject = on_reject
        self.reset()

    def reset(self) -> None:
        """Forget buffered bytes and zero the counters."""
        self._buffer = bytearray()
        self._discarding = False
        self.frames = self.crc_errors = self.malformed = self.version_errors = self.dropped_bytes = 0

    @property
    def pending(self) -> int:
        """Bytes buffered while waiting for a delimiter."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[Frame]:
        """Add received bytes; return the frames they complete, in order."""
        return [r for r in self.results(data) if isinstance(r, Frame)]

    def results(self, data: bytes) -> list["Frame | FrameError"]:
        """Add received bytes; return every frame they complete *and* every frame dropped
        (as its :class:`FrameError`), in the order they arrived. A rig needs the order:
        a dropped frame whose CRC was good may still have to be NACKed or obeyed (DISABLE)."""
        data = bytes(data)
        results: list[Frame | FrameError] = []
        start, n = 0, len(data)
        while start < n:
            end = data.find(0, start)
            if end < 0:
                self._append(data, start, n, results)
                break
            self._append(data, start, end, results)
            if self._discarding:
                self._discarding = False
            elif self._buffer:
                results.append(self._decode(bytes(self._buffer)))
            self._buffer.clear()
            start = end + 1
        return results

    def feed_datagram(self, data: bytes) -> Frame | None:
        """Decode one UDP datagram as one frame (trailing 0x00 optional), counting errors."""
        result = self.datagram_result(data)
        return result if isinstance(result, Frame) else None

    def datagram_result(self, data: bytes) -> "Frame | FrameError":
        """Like :meth:`feed_datagram`, but a dropped datagram gives its :class:`FrameError`.

        Each datagram is decoded on its own: nothing of it is kept for the next one."""
        encoded = _strip_delimiter(data)
        if not encoded:
            return self._reject(FrameError("short", "empty datagram"), 0)
        return self._decode(encoded)

    def _append(self, data: bytes, start: int, end: int, results: list) -> None:
        if start == end:
            return
        if self._discarding:
            self.dropped_bytes += end - start
        elif len(self._buffer) + end - start > MAX_ENCODED_FRAME:
            results.append(self._reject(FrameError("overflow", f"no delimiter within {MAX_ENCODED_FRAME} bytes"),
                                        len(self._buffer) + end - start))
            self._buffer.clear()
            self._discarding = True
        else:
            self._buffer += data[start:end]

    def _decode(self, encoded: bytes) -> "Frame | FrameError":
        try:
            frame = _decode_encoded(encoded)
        except FrameError as error:
            return self._reject(error, len(encoded))
        self.frames += 1
        return frame

    def _reject(self, error: FrameError, size: int) -> FrameError:
        if error.reason == "crc":
            self.crc_errors += 1
        elif error.reason == "version":
            self.version_errors += 1
        else:
            self.malformed += 1
        self.dropped_bytes += size
        if self.on_reject is not None:
            self.on_reject(error)
        return error


# --------------------------------------------------------------------------------------
# Sequence numbers
# --------------------------------------------------------------------------------------

class SeqEvent(enum.Enum):
    """What a received sequence number means (see :class:`SequenceTracker`)."""

    FIRST = "first"            # the first one (or after reset): the baseline
    NEXT = "next"              # last + 1
    GAP = "gap"                # newer, but frames are missing in between
    DUPLICATE = "duplicate"    # seen already (within the window)
    LATE = "late"              # older, not seen before: arrived out of order (counted lost before)
    STALE = "stale"            # older than the window, or from before the baseline
    RESYNC = "resync"          # a run of stale numbers: the sender restarted; new baseline

    @property
    def accepted(self) -> bool:
        """Whether the frame is newer than every frame before it (apply it); otherwise drop it."""
        return self in (SeqEvent.FIRST, SeqEvent.NEXT, SeqEvent.GAP, SeqEvent.RESYNC)


class SequenceTracker:
    """Receive-side bookkeeping of one direction's 16-bit sequence numbers.

    A number is newer than the last accepted one ``last`` when ``(seq - last) mod 65536``
    is in 1..32767, older otherwise. A window of the last :attr:`WINDOW` numbers tells a
    duplicate from a late (reordered) frame.

    Parameters
    ----------
    resync_after : int or None
        After this many stale numbers in a row the sender is taken to have restarted and
        the next stale number becomes the new baseline (``SeqEvent.RESYNC``). None: never.

    Attributes
    ----------
    last : int or None
        The newest accepted number.
    received, lost, gaps, duplicates, late, stale, resyncs : int
        Frames seen; frames missing (gap sizes, less the late ones that turned up); gap
        events; duplicates; late frames; stale frames; resynchronisations.
    """

    WINDOW = 64

    def __init__(self, resync_after: int | None = 16):
        self.resync_after = resync_after
        self.reset()

    def reset(self) -> None:
        """Forget the baseline and zero the counters (e.g. at a new session)."""
        self.last: int | None = None
        self._mask = 0      # bit k: frame last - k received
        self._span = 0      # how many numbers back from last are after the baseline
        self._stale_run = 0
        self.received = self.lost = self.gaps = self.duplicates = self.late = self.stale = self.resyncs = 0

    def _baseline(self, seq: int) -> None:
        self.last, self._mask, self._span, self._stale_run = seq, 1, 1, 0

    def update(self, seq: int) -> SeqEvent:
        """Classify ``seq`` (0..65535) and update the counters."""
        seq = _uint("seq", seq, 16)
        self.received += 1
        if self.last is None:
            self._baseline(seq)
            return SeqEvent.FIRST
        d = (seq - self.last) & 0xFFFF
        if 0 < d < 0x8000:
            self._stale_run = 0
            self.last = seq
            self._mask = ((self._mask << d) | 1) & ((1 << self.WINDOW) - 1)
            self._span = min(self._span + d, self.WINDOW)
            if d == 1:
                return SeqEvent.NEXT
            self.gaps += 1
            self.lost += d - 1
            return SeqEvent.GAP
        back = (self.last - seq) & 0xFFFF       # 0 (same) .. 32768
        if back < self._span:
            self._stale_run = 0
            if self._mask >> back & 1:
                self.duplicates += 1
                return SeqEvent.DUPLICATE
            self._mask |= 1 << back
            self.late += 1
            self.lost -= 1
            return SeqEvent.LATE
        self.stale += 1
        self._stale_run += 1
        if self.resync_after is not None and self._stale_run >= self.resync_after:
            self.resyncs += 1
            self._baseline(seq)
            return SeqEvent.RESYNC
        return SeqEvent.STALE


# --------------------------------------------------------------------------------------
# Camera stream (virtual rig, UDP)
# --------------------------------------------------------------------------------------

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
    """Check and decode one camera datagram.

    Raises
    ------
    ValueError
        Wrong magic, version or pixel format, or a header that does not fit together
        (index >= count, payload outside the image, empty payload).
    """
    datagram = bytes(datagram)
    if len(datagram) <= CAMERA_HEADER_SIZE:
        raise ValueError(f"camera datagram of {len(datagram)} bytes, header alone is {CAMERA_HEADER_SIZE}")
    magic, version, fmt, number, stamp, width, height, index, count, offset = _CAMERA_HEADER.unpack_from(datagram)
    if magic != CAMERA_MAGIC:
        raise ValueError(f"camera magic {magic!r}, expected {CAMERA_MAGIC!r}")
    if version != CAMERA_VERSION:
        raise ValueError(f"camera stream version {version}, expected {CAMERA_VERSION}")
    if fmt != CAMERA_FORMAT_GREY8:
        raise ValueError(f"pixel format {fmt}, expected {CAMERA_FORMAT_GREY8} (8-bit grey)")
    payload = datagram[CAMERA_HEADER_SIZE:]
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
    max_payload = _uint("max_payload", max_payload, 32)
    if not 1 <= max_payload <= CAMERA_MAX_PAYLOAD:
        raise ValueError(f"max_payload must be in 1..{CAMERA_MAX_PAYLOAD}, got {max_payload}")
    data = np.ascontiguousarray(image).tobytes()
    count = -(-len(data) // max_payload)
    if count > 0xFFFF:
        raise ValueError(f"{count} fragments exceed 65535; use a larger max_payload")
    number, stamp = _uint("frame_number", frame_number, 32), _uint("timestamp_us", timestamp_us, 64)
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
        """Add one datagram; return the frame it completes, if any. Never raises on bad data."""
        now = self.clock() if now is None else now
        self.expire(now)
        try:
            fragment = parse_camera_fragment(datagram)
        except ValueError:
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


# --------------------------------------------------------------------------------------
# Examples for docs/protocol.md
# --------------------------------------------------------------------------------------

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
        header = Header(*_HEADER.unpack_from(raw))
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


if __name__ == "__main__":
    print(format_examples())
