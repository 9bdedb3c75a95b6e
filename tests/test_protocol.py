"""The rig wire protocol (ip3d.hardware_io.protocol, docs/protocol.md): framing, messages,
the decoder under corruption, sequence numbers, the camera stream (ip3d.hardware_io.camera_stream)
and the generated examples of docs/protocol.md (ip3d.hardware_io.protocol_doc)."""
from __future__ import annotations

import math
import random
import re
import shutil
import struct
import subprocess

import numpy as np
import pytest

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.camera_stream import CameraFrameAssembler, parse_camera_fragment, split_camera_frame
from ip3d.hardware_io.protocol import (
    CobsError, Disable, Enable, Frame, FrameDecoder, Hello, HelloReply, MsgType, Nack, NackReason, SeqEvent,
    SequenceTracker, SetVoltages, Telemetry, ZeroEncoders, cobs_decode, cobs_encode, crc16, decode_datagram,
    encode, pack_frame, parse_frame,
)
from ip3d.hardware_io.protocol_doc import format_examples
from tests.conftest import ROOT

DOC = ROOT / "docs" / "protocol.md"


def h(text: str) -> bytes:
    return bytes.fromhex(text.replace(" ", "").replace("\n", ""))


def crc_reference(data: bytes) -> int:
    """Bitwise CRC-16/CCITT-FALSE, line by line the C code of docs/protocol.md section 12."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


# ---------------------------------------------------------------------------------------
# CRC and COBS
# ---------------------------------------------------------------------------------------

def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1
    assert crc_reference(b"123456789") == 0x29B1
    assert crc16(b"") == 0xFFFF


def test_crc_matches_bitwise_reference():
    rng = random.Random(1)
    for n in [0, 1, 2, 7, 64, 255, 256]:
        data = bytes(rng.randrange(256) for _ in range(n))
        assert crc16(data) == crc_reference(data)


RUN_254 = bytes(range(1, 255))          # 01 .. fe
RUN_255 = bytes(range(1, 256))          # 01 .. ff

COBS_VECTORS = [  # the examples of the COBS paper / Wikipedia
    (b"", "01"),
    (h("00"), "01 01"),
    (h("00 00"), "01 01 01"),
    (h("00 11 00"), "01 02 11 01"),
    (h("11 22 00 33"), "03 11 22 02 33"),
    (h("11 22 33 44"), "05 11 22 33 44"),
    (h("11 00 00 00"), "02 11 01 01 01"),
    (RUN_254, "ff" + RUN_254.hex()),
    (b"\x00" + RUN_254, "01 ff" + RUN_254.hex()),
    (RUN_255, "ff" + RUN_254.hex() + "02 ff"),
    (RUN_255[1:] + b"\x00", "ff" + RUN_255[1:].hex() + "01 01"),
    (RUN_255[2:] + b"\x00\x01", "fe" + RUN_255[2:].hex() + "02 01"),
]


@pytest.mark.parametrize("data, encoded", COBS_VECTORS, ids=range(len(COBS_VECTORS)))
def test_cobs_known_vectors(data, encoded):
    assert cobs_encode(data) == h(encoded)
    assert cobs_decode(h(encoded)) == data


@pytest.mark.parametrize("n", [1, 253, 254, 255, 256, 507, 508, 509, 600])
@pytest.mark.parametrize("filler", ["zeros", "nonzero", "zero_at_end", "zero_at_start", "zero_every_254"])
def test_cobs_edge_runs(n, filler):
    data = {"zeros": bytes(n), "nonzero": bytes([0x5A]) * n,
            "zero_at_end": bytes([7]) * (n - 1) + b"\x00", "zero_at_start": b"\x00" + bytes([7]) * (n - 1),
            "zero_every_254": bytes(0 if i % 255 == 254 else 9 for i in range(n))}[filler]
    encoded = cobs_encode(data)
    assert 0 not in encoded
    assert len(encoded) <= n + n // 254 + 1
    assert cobs_decode(encoded) == data


def test_cobs_random_round_trip():
    rng = random.Random(2)
    for _ in range(500):
        n = rng.randrange(0, 700)
        zero_rate = rng.choice([0.0, 0.001, 0.05, 0.5, 1.0])
        data = bytes(0 if rng.random() < zero_rate else rng.randrange(1, 256) for _ in range(n))
        encoded = cobs_encode(data)
        assert 0 not in encoded
        assert len(encoded) <= n + n // 254 + 1
        assert cobs_decode(encoded) == data


def test_cobs_decoder_accepts_the_non_minimal_254_run():
    assert cobs_decode(b"\xff" + RUN_254 + b"\x01") == RUN_254


@pytest.mark.parametrize("bad", [b"", b"\x00", b"\x03\x11", b"\x05\x11\x22\x33", b"\x02\x11\x00", b"\x03\x11\x00",
                                 b"\xff" + RUN_254[:100]])
def test_cobs_decoder_rejects_invalid(bad):
    with pytest.raises(CobsError):
        cobs_decode(bad)


# ---------------------------------------------------------------------------------------
# Messages
# ---------------------------------------------------------------------------------------

MESSAGES = [
    Hello(),
    Hello(1, 3, 0xFFFFFFFF),
    Hello(0, 0, 0),
    HelloReply(1, 0x12345678, 50000.0, -40000.0, 12.0, 1000, 5, 1000, "ip3d-rig 1.0.0 (a1b2c3d)"),
    HelloReply(1, 0, 1.0, 1.0, 24.0),
    HelloReply(1, 7, 0.5, 0.25, 6.0, 0xFFFFFFFF, 0, 0xFFFF, "é" * 32),
    Enable(),
    Enable(1),
    Enable(0xFFFF),
    Disable(),
    SetVoltages(0.0, 0.0),
    SetVoltages(1.5, -2.25),
    SetVoltages(-12.0, 12.0),
    SetVoltages(2.0 ** -100, -(2.0 ** 127)),
    ZeroEncoders(),
    Telemetry(0, 0, 0, 0.0, 0.0, 0, 0),
    Telemetry(2**64 - 1, 2**31 - 1, -2**31, 11.5, -11.5, 65535, 0xFFFF, 0xFFFF, 65535, 65535, 65535, 65535),
    Telemetry(1234567, 2500, -1000, 1.5, -2.25, 3, P.STATUS_ENABLED | P.STATUS_ZEROED, P.FAULT_LIMIT_X, 1, 2, 3, 4),
    Nack(NackReason.NOT_ENABLED, MsgType.SET_VOLTAGES, 5),
    Nack(NackReason.VERSION_MISMATCH, MsgType.HELLO, 65535, 1 | 2 << 8),
    Nack(200, 0x7F, 0, 0xFFFF),      # a reason this side does not know stays a plain int
]


@pytest.mark.parametrize("seq", [0, 1, 0x1234, 65535])
@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: type(m).__name__)
def test_round_trip_every_message(message, seq):
    wire = encode(message, seq)
    assert wire.endswith(b"\x00") and 0 not in wire[:-1]
    assert len(wire) == len(pack_frame(message, seq)) + 2          # 1 byte of COBS for frames <= 254 bytes
    expected = Frame(seq, message, P.PROTOCOL_VERSION)
    decoder = FrameDecoder()
    assert decoder.feed(wire) == [expected]
    assert (decoder.frames, decoder.crc_errors, decoder.malformed, decoder.dropped_bytes) == (1, 0, 0, 0)
    assert decode_datagram(wire) == expected
    assert decode_datagram(wire[:-1]) == expected                  # trailing delimiter optional on UDP
    assert parse_frame(pack_frame(message, seq)) == expected
    assert type(decode_datagram(wire).message) is type(message)


def test_every_message_type_is_covered():
    assert {type(m).TYPE for m in MESSAGES} == set(MsgType)


def test_nack_reason_decodes_as_enum():
    frame = decode_datagram(encode(Nack(9, 4, 10, 9), 0))
    assert frame.message.reason is NackReason.STALE_SEQUENCE


def test_float_fields_are_float32():
    frame = decode_datagram(encode(SetVoltages(0.1, -1 / 3), 0))
    assert frame.message.vx == float(np.float32(0.1)) and frame.message.vy == float(np.float32(-1 / 3))


def test_known_vectors_byte_exact():
    """Frames laid out by hand from the tables of docs/protocol.md."""
    def frame(version, mtype, seq, payload):
        body = bytes([version, mtype]) + seq.to_bytes(2, "little") + len(payload).to_bytes(2, "little") + payload
        return body + crc_reference(body).to_bytes(2, "little")

    assert pack_frame(Enable(50), 2) == frame(1, 0x02, 2, h("32 00"))
    assert pack_frame(SetVoltages(1.5, -2.25), 3) == frame(1, 0x04, 3, h("00 00 c0 3f 00 00 10 c0"))
    assert pack_frame(Hello(1, 1, 0x12345678), 0) == frame(1, 0x01, 0, h("01 01 78 56 34 12"))
    assert pack_frame(Disable(), 65535) == frame(1, 0x03, 65535, b"")
    assert pack_frame(ZeroEncoders(), 1) == frame(1, 0x05, 1, b"")
    assert pack_frame(Nack(NackReason.NOT_ENABLED, MsgType.SET_VOLTAGES, 5), 18) == frame(1, 0x83, 18, h("06 04 05 00 00 00"))
    telemetry = Telemetry(1234567, 2500, -1000, 1.5, -2.25, 3, 0x0401, 0x0004, 1, 2, 3, 4, 5, 6)
    assert pack_frame(telemetry, 17) == frame(1, 0x82, 17, h(
        "87 d6 12 00 00 00 00 00  c4 09 00 00  18 fc ff ff  00 00 c0 3f  00 00 10 c0"
        "03 00  01 04  04 00  01 00  02 00  03 00  04 00  05 00  06 00"))
    reply = HelloReply(1, 0x12345678, 50000.0, 50000.0, 12.0, 1000, 5, 1000, "ip3d")
    assert pack_frame(reply, 0) == frame(1, 0x81, 0, h(
        "01 00 78 56 34 12  00 50 43 47  00 50 43 47  00 00 40 41  e8 03 00 00  05 00  e8 03") + b"ip3d")
    # on the wire, COBS and delimiter included (also in docs/protocol.md section 13)
    assert encode(Enable(50), 2) == h("04 01 02 02 02 02 02 32 03 d1 13 00")
    assert encode(SetVoltages(1.5, -2.25), 3) == h("04 01 04 03 02 08 01 01 03 c0 3f 01 05 10 c0 6a 95 00")
    assert encode(Disable(), 65535) == h("05 01 03 ff ff 01 03 a2 21 00")


def test_docs_examples_match_the_code():
    text = DOC.read_text()
    section = re.search(r"<!-- examples:begin -->\n(.*)<!-- examples:end -->", text, re.S)
    assert section, "docs/protocol.md has lost its examples markers"
    assert section.group(1) == format_examples(), "regenerate with: python -m ip3d.hardware_io.protocol_doc"


def test_docs_tables_match_the_constants():
    text = DOC.read_text()
    for mask, name in P.STATUS_NAMES.items():
        assert f"| 0x{mask:04x} | {name} |" in text, name
    for mask, name in P.FAULT_NAMES.items():
        assert f"| 0x{mask:04x} | {name} |" in text, name
    for reason in NackReason:
        assert f"| {int(reason)} | {reason.name} |" in text, reason.name
    for mtype in MsgType:
        assert f"| 0x{int(mtype):02x} | {mtype.name} |" in text, mtype.name


@pytest.mark.parametrize("message, seq", [
    (SetVoltages(math.nan, 0.0), 0), (SetVoltages(0.0, math.inf), 0), (SetVoltages(1e39, 0.0), 0),
    (Enable(0), 0), (Enable(65536), 0), (Hello(2, 1), 0), (Hello(1, 1, -1), 0), (Enable(), 65536),
    (Enable(), -1), (Telemetry(-1, 0, 0, 0.0, 0.0, 0, 0), 0), (Telemetry(0, 2**31, 0, 0.0, 0.0, 0, 0), 0),
    (HelloReply(1, 0, 1.0, 1.0, 1.0, firmware_id="x" * 65), 0), (Enable(True), 0), (Enable(1.0), 0),
    ("not a message", 0),
])
def test_encode_rejects_bad_fields(message, seq):
    with pytest.raises(ValueError):
        encode(message, seq)


def test_telemetry_counters_wrap():
    sent = Telemetry(1, 0, 0, 0.0, 0.0, 0, 0, 0, 65536 + 5, 70000, 2**40, 65535)
    got = decode_datagram(encode(sent, 0)).message
    assert (got.rx_crc_errors, got.rx_malformed, got.rx_lost, got.rx_stale) == (5, 70000 - 65536, 0, 65535)
    with pytest.raises(ValueError):
        encode(Telemetry(1, 0, 0, 0.0, 0.0, 0, 0, rx_lost=-1), 0)


def test_describe_bits():
    assert P.describe_status(P.STATUS_ENABLED | P.STATUS_WATCHDOG) == ["ENABLED", "WATCHDOG"]
    assert P.describe_faults(P.FAULT_ESTOP | 0x8000) == ["ESTOP", "0x8000"]


# ---------------------------------------------------------------------------------------
# Decoder: errors, counters, resynchronisation
# ---------------------------------------------------------------------------------------

def _frame_with(version, mtype, seq, payload, length=None, crc_ok=True):
    length = len(payload) if length is None else length
    body = bytes([version, mtype]) + struct.pack("<HH", seq, length) + payload
    crc = crc16(body) ^ (0 if crc_ok else 1)
    return cobs_encode(body + struct.pack("<H", crc)) + b"\x00"


def test_decoder_counts_each_kind_of_error():
    rejected = []
    decoder = FrameDecoder(on_reject=rejected.append)
    good = encode(Enable(50), 7)
    bad_crc = bytearray(good)
    bad_crc[3] ^= 0x40                                            # the seq byte 07 -> 47
    stream = b"".join([
        bytes(bad_crc),                                           # crc
        _frame_with(1, 0x02, 8, b"\x32\x00", length=3),           # length field
        _frame_with(1, 0x42, 9, b""),                             # unknown type
        _frame_with(2, 0x02, 10, b"\x32\x00"),                    # version (ENABLE is not frozen)
        _frame_with(1, 0x04, 11, b"\x00" * 7),                    # payload size for SET_VOLTAGES
        _frame_with(1, 0x81, 12, b"\x01" * 10),                   # HELLO_REPLY shorter than its fixed part
        b"\x05\x11\x22\x00",                                      # invalid COBS
        b"\x02\x11\x00",                                          # too short
        b"\x00\x00",                                              # empty frames: ignored
        good,
    ])
    frames = decoder.feed(stream)
    assert frames == [Frame(7, Enable(50))]
    assert decoder.crc_errors == 1 and decoder.version_errors == 1 and decoder.malformed == 6
    assert [e.reason for e in rejected] == ["crc", "length", "type", "version", "payload", "payload", "cobs", "short"]
    assert rejected[0].header is None                              # a bad CRC: nothing to trust
    assert [e.header.seq for e in rejected[1:6]] == [8, 9, 10, 11, 12]
    assert rejected[3].header.version == 2
    nonzero = sum(1 for b in stream if b)
    assert decoder.dropped_bytes == nonzero - (len(good) - 1)


def test_frozen_types_decode_whatever_the_version():
    for message in (Hello(1, 9, 5), Disable(), Nack(NackReason.VERSION_MISMATCH, MsgType.HELLO, 3, 0x0201),
                    HelloReply(2, 5, 1.0, 1.0, 12.0)):
        assert decode_datagram(encode(message, 3, version=2)) == Frame(3, message, 2)
    assert decode_datagram(encode(SetVoltages(1.0, 1.0), 3, version=2)) is None


def test_decoder_byte_at_a_time_and_split_feeds():
    messages = [Hello(1, 1, 99), Enable(20), SetVoltages(3.5, -0.5), Telemetry(5, 1, -1, 0.5, 0.25, 2, 1),
                HelloReply(1, 99, 1000.0, 1000.0, 12.0, firmware_id="fw")]
    stream = b"".join(encode(m, k) for k, m in enumerate(messages))
    decoder = FrameDecoder()
    frames = []
    for byte in stream:
        frames += decoder.feed(bytes([byte]))
    assert [f.message for f in frames] == messages
    decoder = FrameDecoder()
    assert [f.message for f in decoder.feed(memoryview(stream[:30])) + decoder.feed(bytearray(stream[30:]))] == messages


def test_decoder_overflow_discards_to_the_next_delimiter():
    decoder = FrameDecoder()
    garbage = bytes([0x55]) * 1000
    assert decoder.feed(garbage[:300]) == []
    assert decoder.malformed == 1 and decoder.pending == 0
    assert decoder.feed(garbage[300:]) == []
    assert decoder.malformed == 1
    good = encode(Disable(), 1)
    assert decoder.feed(b"\x00" + good) == [Frame(1, Disable())]
    assert decoder.dropped_bytes == 1000
    # exactly the maximum size is still accepted
    assert decoder.feed(bytes([0x66]) * P.MAX_ENCODED_FRAME + b"\x00") == []
    assert decoder.malformed == 2            # (as invalid COBS, not as an overflow)


def test_decoder_datagrams():
    decoder = FrameDecoder()
    good = encode(SetVoltages(1.0, 2.0), 4)
    assert decoder.feed_datagram(good) == Frame(4, SetVoltages(1.0, 2.0))
    assert decoder.feed_datagram(b"") is None
    assert decoder.feed_datagram(good[:5] + b"\x00" + good[5:]) is None         # a 0x00 inside
    assert decoder.feed_datagram(bytes([1]) * 400) is None                      # longer than any frame
    assert decode_datagram(good + b"\x00") is None                               # two delimiters: not one frame
    assert decoder.malformed == 3 and decoder.frames == 1


def _random_message(rng: random.Random):
    kind = rng.randrange(8)
    f = lambda: rng.randrange(-4000, 4000) / 16          # exact in float32
    return [
        lambda: Hello(rng.randrange(3), rng.randrange(3, 6), rng.getrandbits(32)),
        lambda: HelloReply(1, rng.getrandbits(32), f(), f(), f(), rng.getrandbits(32), rng.getrandbits(16),
                           rng.getrandbits(16), "".join(rng.choice("ab\x00c") for _ in range(rng.randrange(65)))),
        lambda: Enable(rng.randrange(1, 65536)),
        lambda: Disable(),
        lambda: SetVoltages(f(), f()),
        lambda: ZeroEncoders(),
        lambda: Telemetry(rng.getrandbits(64), rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31), f(), f(),
                          *(rng.getrandbits(16) for _ in range(7))),
        lambda: Nack(rng.choice(list(NackReason)), rng.choice(list(MsgType)), rng.getrandbits(16), rng.getrandbits(16)),
    ][kind]()


def _mutate(rng: random.Random, wire: bytes) -> bytes:
    kind = rng.randrange(5)
    data = bytearray(wire)
    if kind == 0:                                  # corrupt 1..3 bytes
        for _ in range(rng.randrange(1, 4)):
            i = rng.randrange(len(data))
            data[i] = (data[i] + rng.randrange(1, 256)) % 256
    elif kind == 1:                                # truncated: the tail is lost (maybe the delimiter too)
        del data[rng.randrange(1, len(data)):]
    elif kind == 2:                                # the head is lost
        del data[:rng.randrange(1, len(data))]
    elif kind == 3:                                # the delimiter is lost
        del data[-1]
    else:                                          # bytes lost in the middle
        i = rng.randrange(len(data) - 1)
        del data[i:i + rng.randrange(1, 4)]
    return bytes(data)


def _garbage(rng: random.Random) -> bytes:
    n = rng.choice([1, 2, 5, 20, 100, 300])
    zero_rate = rng.choice([0.0, 0.0, 0.02, 0.3])
    return bytes(0 if rng.random() < zero_rate else rng.randrange(1, 256) for _ in range(n))


def test_decoder_fuzz_resynchronises_and_never_raises():
    """Seeded: streams of frames with corrupted, truncated and lost bytes and garbage in
    between. A frame is delivered exactly when its bytes are in the stream intact with a
    delimiter (or the start) right before and a delimiter right after; everything else is
    counted, nothing raises."""
    rng = random.Random(20240601)
    total_expected = total_errors = total_mutated = 0
    for case in range(3000):
        sent = []                          # (start offset, wire bytes, Frame) of every frame
        stream = bytearray()
        for k in range(rng.randrange(2, 8)):
            if rng.random() < 0.2:
                stream += _garbage(rng)
            message, seq = _random_message(rng), rng.randrange(65536)
            wire = encode(message, seq)
            sent.append((len(stream), wire, Frame(seq, message)))
            if rng.random() < 0.25:
                stream += _mutate(rng, wire)
                total_mutated += 1
            else:
                stream += wire
        if rng.random() < 0.1:
            stream += _garbage(rng)        # trailing bytes without a delimiter stay pending

        def arrived(start, wire, end_needed=True):
            body = stream[start:start + len(wire) - 1]
            after = stream[start + len(wire) - 1:start + len(wire)]
            return ((start == 0 or stream[start - 1] == 0) and body == wire[:-1]
                    and (after == b"\x00" if end_needed else after in (b"", b"\x00")))

        expected = [frame for start, wire, frame in sent if arrived(start, wire)]
        decoder = FrameDecoder()
        frames, i = [], 0
        while i < len(stream):
            n = rng.choice([1, 3, 17, 64, 1000])
            frames += decoder.feed(bytes(stream[i:i + n]))
            i += n
        assert frames == expected, f"case {case}"
        assert decoder.frames == len(expected)
        delivered_bytes = sum(len(encode(f.message, f.seq)) - 1 for f in frames)
        assert decoder.dropped_bytes + decoder.pending == sum(1 for b in stream if b) - delivered_bytes, f"case {case}"
        if decoder.dropped_bytes:
            assert decoder.crc_errors + decoder.malformed + decoder.version_errors > 0
        # the next clean frame gets through whatever came before; the 0x00 in front
        # completes a last frame that had lost only its delimiter
        pending_frame = [frame for start, wire, frame in sent if arrived(start, wire, end_needed=False)
                         and start + len(wire) - 1 == len(stream)]
        assert decoder.feed(b"\x00" + encode(Disable(), 1)) == pending_frame + [Frame(1, Disable())], f"case {case}"
        total_expected += len(expected)
        total_errors += decoder.crc_errors + decoder.malformed + decoder.version_errors
    assert total_expected > 5000 and total_mutated > 2000 and total_errors > 2000   # both paths exercised


def test_decoder_pure_garbage_and_datagram_fuzz():
    rng = random.Random(7)
    stream, datagrams = FrameDecoder(), FrameDecoder()
    nonzero = 0
    for _ in range(2000):
        data = bytes(rng.randrange(256) if rng.random() < 0.7 else 0 for _ in range(rng.randrange(1, 80)))
        nonzero += sum(1 for b in data if b)
        assert stream.feed(data) == []
        assert decode_datagram(data) is None
        assert datagrams.feed_datagram(data) is None
    assert stream.dropped_bytes + stream.pending == nonzero
    assert datagrams.malformed + datagrams.crc_errors + datagrams.version_errors == 2000
    good = encode(Telemetry(1, 2, 3, 0.0, 0.0, 4, 5), 6)
    for _ in range(2000):
        mutated = _mutate(rng, good)
        frame = decode_datagram(mutated)
        if mutated == good[:-1]:                 # only the delimiter lost: still a valid datagram
            assert frame == decode_datagram(good)
        else:
            assert frame is None
        assert FrameDecoder().feed_datagram(mutated) == frame


# ---------------------------------------------------------------------------------------
# Sequence numbers
# ---------------------------------------------------------------------------------------

def events(tracker, seqs):
    return [tracker.update(s) for s in seqs]


def test_sequence_wraps_around():
    tracker = SequenceTracker()
    assert events(tracker, [65533, 65534, 65535, 0, 1, 2]) == [SeqEvent.FIRST] + [SeqEvent.NEXT] * 5
    assert tracker.lost == tracker.gaps == tracker.stale == 0 and tracker.last == 2


def test_sequence_gap_late_duplicate_stale():
    tracker = SequenceTracker()
    assert events(tracker, [65530, 2]) == [SeqEvent.FIRST, SeqEvent.GAP]   # 65531..1 missing, across the wrap
    assert tracker.lost == 7 and tracker.gaps == 1
    assert tracker.update(0) is SeqEvent.LATE and tracker.lost == 6
    assert tracker.update(0) is SeqEvent.DUPLICATE
    assert tracker.update(2) is SeqEvent.DUPLICATE
    assert tracker.update(65530) is SeqEvent.DUPLICATE
    assert tracker.update(65529) is SeqEvent.STALE                          # before the baseline
    assert tracker.update(3) is SeqEvent.NEXT
    assert tracker.update(3 + 100) is SeqEvent.GAP and tracker.lost == 6 + 99
    assert tracker.update(3 + 50) is SeqEvent.LATE                          # within the 64-frame window
    assert tracker.update(3 + 30) is SeqEvent.STALE                         # older than the window
    assert (tracker.received, tracker.duplicates, tracker.late, tracker.stale) == (11, 3, 2, 2)
    assert [e.accepted for e in SeqEvent] == [True, True, True, False, False, False, True]


def test_sequence_half_range():
    tracker = SequenceTracker()
    tracker.update(100)
    assert tracker.update(100 + 32767) is SeqEvent.GAP                      # the farthest "newer"
    assert tracker.update(100) is SeqEvent.STALE                            # 32767 back: older
    tracker = SequenceTracker()
    tracker.update(100)
    assert tracker.update(100 + 32768) is SeqEvent.STALE                    # half way: older


def test_sequence_resync_after_sender_restart():
    tracker = SequenceTracker(resync_after=16)
    events(tracker, range(1000, 1010))
    out = events(tracker, range(0, 17))
    assert out[:15] == [SeqEvent.STALE] * 15 and out[15] is SeqEvent.RESYNC and out[16] is SeqEvent.NEXT
    assert tracker.resyncs == 1 and tracker.last == 16
    never = SequenceTracker(resync_after=None)
    events(never, [1000])
    assert set(events(never, range(0, 100))) == {SeqEvent.STALE}
    tracker.reset()
    assert tracker.last is None and tracker.update(5) is SeqEvent.FIRST and tracker.received == 1
    with pytest.raises(ValueError):
        tracker.update(65536)


# ---------------------------------------------------------------------------------------
# Camera stream
# ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def image():
    return np.random.default_rng(5).integers(0, 256, size=(600, 800), dtype=np.uint8)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_camera_split_layout(image):
    fragments = split_camera_frame(7, 1234567, image)
    assert len(fragments) == 8 and all(len(f) == 60030 for f in fragments)
    header = struct.unpack_from("<4sBBIQHHHHI", fragments[3])
    assert header == (b"IP3C", 1, 0, 7, 1234567, 800, 600, 3, 8, 180000)
    assert fragments[3][30:] == image.tobytes()[180000:240000]
    uneven = split_camera_frame(0, 0, image[:7, :9], max_payload=10)
    assert [len(f) - 30 for f in uneven] == [10] * 6 + [3]
    assert parse_camera_fragment(uneven[-1]).offset == 60


def test_camera_round_trip_out_of_order(image):
    assembler = CameraFrameAssembler(clock=Clock())
    fragments = split_camera_frame(41, 99, image)
    order = [5, 0, 7, 2, 1, 6, 3, 4]
    results = [assembler.feed(fragments[i]) for i in order]
    assert results[:-1] == [None] * 7
    number, stamp, out = results[-1]
    assert (number, stamp) == (41, 99) and out.dtype == np.uint8 and out.shape == (600, 800)
    assert np.array_equal(out, image)
    assert assembler.frames == 1 and assembler.incomplete_frames == 0 and assembler.pending == 0


def test_camera_lost_fragment_dropped_when_newer_frame_completes(image):
    assembler = CameraFrameAssembler(clock=Clock())
    first = split_camera_frame(1, 1000, image)
    second = split_camera_frame(2, 9130, image[::-1].copy())
    for k, fragment in enumerate(first):
        if k != 3:
            assert assembler.feed(fragment) is None
    assert assembler.pending == 1
    done = [assembler.feed(f) for f in second]
    assert done[:-1] == [None] * 7 and done[-1].frame_number == 2
    assert np.array_equal(done[-1].image, image[::-1])
    assert assembler.incomplete_frames == 1 and assembler.pending == 0
    assert assembler.feed(first[3]) is None and assembler.late_fragments == 1     # too late now
    assert assembler.feed(second[0]) is None and assembler.late_fragments == 2    # duplicate of a delivered frame


def test_camera_interleaved_frames(image):
    assembler = CameraFrameAssembler(clock=Clock())
    a, b = split_camera_frame(10, 1, image[:225]), split_camera_frame(11, 2, image[:225])
    assert assembler.feed(a[0]) is None
    assert assembler.feed(b[2]) is None
    assert assembler.feed(a[1]) is None
    assert assembler.feed(b[0]) is None
    assert assembler.feed(a[2]).frame_number == 10           # the older one completes first: both fine
    assert assembler.feed(b[1]).frame_number == 11
    assert assembler.frames == 2 and assembler.incomplete_frames == 0
    c, d = split_camera_frame(12, 3, image[:225]), split_camera_frame(13, 4, image[:225])
    assembler.feed(c[0])
    for fragment in d:
        result = assembler.feed(fragment)
    assert result.frame_number == 13 and assembler.incomplete_frames == 1
    assert assembler.feed(c[1]) is None and assembler.late_fragments == 1


def test_camera_timeout_and_pending_limit(image):
    clock = Clock()
    assembler = CameraFrameAssembler(timeout_s=0.1, max_pending=2, clock=clock)
    small = image[:10, :10].copy()
    frags = {n: split_camera_frame(n, n, small, max_payload=40) for n in range(1, 6)}
    assembler.feed(frags[1][0])
    clock.t = 0.05
    assert assembler.expire() == 0
    clock.t = 0.2
    assert assembler.feed(frags[2][0]) is None                # expires frame 1 first
    assert assembler.incomplete_frames == 1 and assembler.pending == 1
    assembler.feed(frags[3][0])
    assembler.feed(frags[4][0])                               # a third incomplete frame: the oldest (2) goes
    assert assembler.incomplete_frames == 2 and assembler.pending == 2
    clock.t = 1.0
    assert assembler.expire() == 2 and assembler.incomplete_frames == 4
    assert [assembler.feed(f, now=1.0) for f in frags[5]][-1].frame_number == 5


def test_camera_duplicates_invalid_and_wrap(image):
    assembler = CameraFrameAssembler(clock=Clock())
    small = image[:20, :30].copy()
    last = split_camera_frame(0xFFFFFFFF, 5, small, max_payload=256)
    assembler.feed(last[0])
    assert assembler.feed(last[0]) is None and assembler.duplicate_fragments == 1
    assert [assembler.feed(f) for f in last[1:]][-1].frame_number == 0xFFFFFFFF
    wrapped = split_camera_frame(0, 6, small, max_payload=256)
    assert [assembler.feed(f) for f in wrapped][-1].frame_number == 0          # newer across the wrap
    good = split_camera_frame(1, 7, small, max_payload=256)
    bad = [
        b"", b"IP3C", b"XXXX" + good[0][4:], good[0][:4] + b"\x02" + good[0][5:],       # magic, version
        good[0][:5] + b"\x01" + good[0][6:],                                              # pixel format
        good[0][:22] + struct.pack("<HH", 3, 3) + good[0][26:],                           # index >= count
        good[-1][:26] + struct.pack("<I", 590) + good[-1][30:],                           # beyond the image
        good[0][:30],                                                                     # no payload
    ]
    for datagram in bad:
        assert assembler.feed(datagram) is None
    assert assembler.invalid_datagrams == len(bad)
    assembler.feed(good[0])
    other_stamp = good[1][:10] + struct.pack("<Q", 8) + good[1][18:]
    assert assembler.feed(other_stamp) is None and assembler.invalid_datagrams == len(bad) + 1
    # fragments that do not tile the image: both claim offset 0
    tiles = split_camera_frame(9, 9, np.zeros((1, 4), np.uint8), max_payload=2)
    overlapping = tiles[1][:26] + struct.pack("<I", 0) + tiles[1][30:]
    assembler.feed(tiles[0])
    assert assembler.feed(overlapping) is None and assembler.incomplete_frames >= 1


def test_camera_resync_after_rig_restart(image):
    assembler = CameraFrameAssembler(resync_after=32, clock=Clock())
    small = image[:4, :4].copy()
    assembler.feed(split_camera_frame(5000, 1, small)[0])
    results = [assembler.feed(split_camera_frame(n, n, small)[0]) for n in range(40)]
    assert results[:31] == [None] * 31 and results[31].frame_number == 31
    assert assembler.resyncs == 1 and assembler.late_fragments == 32


@pytest.mark.parametrize("bad", [
    dict(image=np.zeros((600, 800), np.uint16)), dict(image=np.zeros(10, np.uint8)),
    dict(image=np.zeros((600, 800, 3), np.uint8)), dict(max_payload=0), dict(max_payload=70000),
    dict(max_payload=1), dict(frame_number=2**32), dict(timestamp_us=-1),
])
def test_camera_split_rejects(bad):
    args = dict(frame_number=1, timestamp_us=0, image=np.zeros((600, 800), np.uint8))
    args.update(bad)
    with pytest.raises(ValueError):
        split_camera_frame(**args)


# ---------------------------------------------------------------------------------------
# The C pseudo-code of docs/protocol.md (CRC and COBS) compiles and agrees with Python
# ---------------------------------------------------------------------------------------

HARNESS = r"""
#include <stdio.h>
#include <string.h>
int main(void) {
    char op[8]; unsigned n;
    static uint8_t in[1024], out[1024];
    while (scanf("%7s %u", op, &n) == 2) {
        for (unsigned i = 0; i < n; i++) { unsigned v; scanf("%2x", &v); in[i] = (uint8_t)v; }
        if (!strcmp(op, "crc")) printf("%04x\n", crc16(in, n));
        else if (!strcmp(op, "enc")) {
            size_t m = cobs_encode(in, n, out);
            for (size_t i = 0; i < m; i++) printf("%02x", out[i]);
            printf("\n");
        } else {
            size_t m;
            if (!cobs_decode(in, n, out, &m)) { printf("ERR\n"); continue; }
            for (size_t i = 0; i < m; i++) printf("%02x", out[i]);
            printf("-\n");
        }
    }
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_firmware_pseudo_code_crc_and_cobs(tmp_path):
    code = re.search(r"```c\n(.*?)```", DOC.read_text(), re.S).group(1)
    code = code[:code.index("/* ---- session and state ---- */")]
    source = tmp_path / "fw.c"
    source.write_text("#include <stdint.h>\n#include <stdbool.h>\n#include <stddef.h>\n" + code + HARNESS)
    subprocess.run(["cc", "-std=c99", "-O1", "-Wall", "-o", str(tmp_path / "fw"), str(source)], check=True,
                   capture_output=True)
    rng = random.Random(3)
    cases = [b"", b"123456789", b"\x00", RUN_254, RUN_255, b"\x00" + RUN_254, RUN_255[1:] + b"\x00"]
    cases += [bytes(0 if rng.random() < 0.1 else rng.randrange(1, 256) for _ in range(rng.randrange(1, 256)))
              for _ in range(40)]
    frames = [cobs_encode(pack_frame(m, 3)) for m in MESSAGES]
    invalid = [b"\x00", b"\x03\x11", b"\x02\x11\x00", b"\x01" * 300]
    lines = []
    for data in cases:
        lines += [f"crc {len(data)} {data.hex()}", f"enc {len(data)} {data.hex()}"]
    for data in frames + invalid:
        lines.append(f"dec {len(data)} {data.hex()}")
    result = subprocess.run([str(tmp_path / "fw")], input="\n".join(lines) + "\n", capture_output=True, text=True,
                            check=True).stdout.split()
    expected = []
    for data in cases:
        expected += [f"{crc16(data):04x}", cobs_encode(data).hex()]
    expected += [cobs_decode(f).hex() + "-" for f in frames]
    expected += ["ERR"] * len(invalid)
    assert result == expected
