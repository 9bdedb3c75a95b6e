"""Hostile input to the hardware side (issue 9): it never drives the motors, never crashes,
never loses a result.

Most tests drive a `VirtualRig` in this process: its cycles are called by the test
(deterministic, no real time), or its real-time loop runs in a thread. The drives'
voltages are read from the rig itself (``applied``: what the drives get each cycle).
"""
from __future__ import annotations

import contextlib
import json
import math
import random
import signal
import socket
import struct
import subprocess
import threading
import time
from collections import Counter

import numpy as np
import pytest

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.camera_stream import split_camera_frame
from ip3d.hardware_io.bridge import Bridge, BridgeConfig, BridgeStop, drive_voltage
from ip3d.hardware_io.virtual_rig import RigConfig, VirtualRig
from ip3d.cli import main
from tests.conftest import ROOT
from tests.test_hardware import IP3D, START, calibration  # noqa: F401 (a fixture)

FMUS = ROOT / "build" / "fmus"
NAN_BITS = struct.pack("<f", math.nan)


def raw_frame(msg_type: int, seq: int, payload: bytes, version: int = 1, length: int | None = None) -> bytes:
    """A frame laid out by hand (the encoder refuses NaN), COBS-encoded with its 0x00."""
    body = struct.pack("<BBHH", version, msg_type, seq, len(payload) if length is None else length) + payload
    return P.cobs_encode(body + struct.pack("<H", P.crc16(body))) + b"\x00"


def set_voltages_raw(seq: int, vx: float, vy: float) -> bytes:
    return raw_frame(P.MsgType.SET_VOLTAGES, seq, struct.pack("<ff", vx, vy))


class RecordingRig(VirtualRig):
    """The virtual rig, keeping every cycle's drive voltages (what reached the drives)."""

    def __init__(self, config):
        super().__init__(config)
        self.history: list[tuple[float, float]] = []

    def drive_voltages(self):
        applied = super().drive_voltages()
        self.history.append(applied)
        return applied


def make_rig(plant="Cart", **settings) -> RecordingRig:
    config = RigConfig(plant=FMUS / f"{plant}.fmu", udp_port=0, camera_port=0, serial=False, camera=False,
                       **settings)
    return RecordingRig(config)


class Peer:
    """A UDP socket on 127.0.0.1 that talks to a rig."""

    def __init__(self, address):
        self.address = address
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))
        self.socket.setblocking(False)
        self.sent = 0

    def send(self, data: bytes) -> None:
        self.socket.sendto(data, self.address)
        self.sent += 1

    def command(self, message, seq: int) -> None:
        self.send(P.encode(message, seq))

    def messages(self) -> list:
        got = []
        with contextlib.suppress(BlockingIOError):
            while True:
                frame = P.decode_datagram(self.socket.recv(65536))
                assert frame is not None, "the rig sent an undecodable datagram"
                got.append(frame.message)
        return got

    def close(self) -> None:
        self.socket.close()


@pytest.fixture()
def rig(fmu_paths):
    """An opened virtual rig (cart only, so nothing falls) whose cycles the test runs."""
    rig = make_rig()
    endpoints = rig.open()
    host, port = endpoints["udp"][len("udp://"):].rsplit(":", 1)
    rig.address = (host, int(port))
    yield rig
    rig.close()


def cycles(rig, n: int = 1) -> None:
    for _ in range(n):
        rig.cycle(0.001)


def nacks(messages) -> list:
    return [(P.NackReason(m.reason), m.rejected_seq, m.detail) for m in messages if isinstance(m, P.Nack)]


def session(rig, seq: int = 100, watchdog_ms: int = 1000) -> Peer:
    """A peer with an open session and the drives enabled; its next seq is ``seq + 2``."""
    peer = Peer(rig.address)
    peer.command(P.Hello(nonce=9), seq)
    cycles(rig)
    peer.command(P.Enable(watchdog_ms), seq + 1)
    cycles(rig)
    assert rig.enabled and rig.peer == ("udp", peer.socket.getsockname())
    peer.messages()
    return peer


# ---- safety 1: the bridge never sends a non-finite or unclamped voltage ----------------

def test_drive_voltage_is_nan_safe():
    assert drive_voltage("Vx", 30.0, 24.0, 0.0) == 24.0
    assert drive_voltage("Vx", -30.0, 24.0, 0.0) == -24.0
    assert drive_voltage("Vx", 1.5, 24.0, 0.0) == 1.5
    assert max(-24.0, min(24.0, math.nan)) == 24.0  # the clamp it replaces: NaN became +24 V
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(BridgeStop, match=rf"the command Vy = {bad} at t = 0.500 s is not finite: not sent"):
            drive_voltage("Vy", bad, 24.0, 0.5)


@contextlib.contextmanager
def running_rig(**settings):
    """A virtual rig in real time in a thread; yields (rig, its udp URL)."""
    rig = make_rig(**settings)
    endpoints = rig.open()
    stop = threading.Event()
    thread = threading.Thread(target=rig.run, args=(stop.is_set,), daemon=True)
    thread.start()
    try:
        yield rig, endpoints["udp"]
    finally:
        stop.set()
        thread.join(10)
        rig.close()


@pytest.mark.parametrize("steps, message", [
    ("0:nan:0", "--voltage-steps 0:nan:0: the time must be >= 0 and every value finite"),
    ("0:1:inf", "--voltage-steps 0:1:inf: the time must be >= 0 and every value finite"),
    ("0.1:30:0", "--voltage-steps 0.1:30:0: beyond --v-max 24 V"),
    ("nan:1:0", "--voltage-steps nan:1:0: the time must be >= 0"),
])
def test_non_finite_voltage_steps_are_refused_before_connecting(fmu_paths, capsys, steps, message):
    with running_rig() as (rig, url):
        code = main(["bridge", "--rig", url, "--voltage-steps", steps, "--duration", "0.5"])
        time.sleep(0.05)
        received = sum(rig.outcomes.values())
    assert code == 2 and f"error: {message}" in capsys.readouterr().err
    assert received == 0 and not rig.released  # not even a HELLO: the drives never enabled
    assert max(abs(v) for pair in rig.history for v in pair) == 0.0


class NanProgram(Bridge):
    """A bridge whose open-loop program turns NaN 0.2 s in (as a corrupted FMU output would)."""

    def _program(self, t):
        return (math.nan, 0.0) if t >= 0.2 else (1.0, 0.0)


def test_a_non_finite_command_stops_the_motors(fmu_paths):
    lines = []
    with running_rig() as (rig, url):
        config = BridgeConfig(fmu=None, rig=url, camera=None, duration=2.0, voltage_steps=[(0.0, 1.0, 0.0)],
                              watchdog_ms=250, telemetry_timeout_s=0.3)
        code = NanProgram(config, echo=lines.append).run()
        time.sleep(0.3)  # longer than the watchdog: had the drives been left on, it would show
        history = list(rig.history)
        enabled, status = rig.enabled, rig.status
    text = "\n".join(lines)
    assert code == 1 and "the command Vx = nan at t = " in text and "is not finite: not sent" in text
    assert "motors at 0 V and disabled" in text
    # what reached the drives: the program's 1 V, then 0 V; never the +24 V NaN used to become
    assert max(abs(v) for pair in history for v in pair) == 1.0
    assert history[-1] == (0.0, 0.0) and not enabled
    assert not status & P.STATUS_WATCHDOG  # stopped by the bridge's DISABLE, not by the watchdog
    assert rig.outcomes["bad_value"] == 0  # nothing non-finite was sent


@contextlib.contextmanager
def rig_process(tmp_path, *extra):
    """``ip3d rig`` in a process of its own (free ports); yields (endpoints, output file)."""
    ready, output = tmp_path / "ready.json", tmp_path / "rig.log"
    command = [*IP3D, "rig", "--udp-port", "0", "--camera-port", "0", "--ready-file", str(ready), "--duration", "60",
               *extra]
    process = subprocess.Popen(command, cwd=ROOT, stdout=output.open("w"), stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert process.poll() is None, output.read_text()
            assert time.monotonic() < deadline, "the virtual rig did not start"
            time.sleep(0.05)
        yield json.loads(ready.read_text()), output
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            process.wait(10)


NAN_AFTER = 50  # cycles


class NanController(Bridge):
    """The real controller FMU in the loop, its Vx output replaced by NaN after NAN_AFTER cycles."""

    def _controller(self, *start):
        step = super()._controller(*start)
        calls = iter(range(10**9))

        def failing(*args):
            vx, vy, estimates = step(*args)
            return (math.nan if next(calls) >= NAN_AFTER else vx), vy, estimates

        return failing


def test_a_nan_from_the_controller_fmu_stops_the_closed_loop(tmp_path, calibration):  # noqa: F811
    from ip3d.hardware_io.log import read_log

    lines = []
    with rig_process(tmp_path, *START) as (endpoints, output):
        config = BridgeConfig(fmu=FMUS / "LQRController.fmu", rig=endpoints["udp"], camera=endpoints["camera"],
                              calibration=calibration, duration=5.0, log=tmp_path / "nan.csv", watchdog_ms=250,
                              camera_timeout_s=0.25, telemetry_timeout_s=0.3)
        code = NanController(config, echo=lines.append).run()
        time.sleep(0.4)  # longer than the watchdog: had the drives been left on, it would trip
    rig_output = output.read_text()
    text = "\n".join(lines)
    assert code == 1 and "the command Vx = nan" in text and "motors at 0 V and disabled" in text, text
    assert "watchdog" not in rig_output, rig_output
    log = read_log(tmp_path / "nan.csv")
    assert len(log["Vx_cmd"]) == NAN_AFTER  # the NaN cycle sent nothing and logged nothing
    applied = [abs(v) for v in log["Vx_applied"] if not math.isnan(v)]
    assert applied and max(applied) < config.v_max  # the drives never saw the clamp's limit


# ---- safety 2: the rig refuses NaN and Inf, and a watchdog it does not offer -----------

@pytest.mark.parametrize("vx, vy, detail", [(math.nan, 1.0, 0), (1.0, math.inf, 4), (-math.inf, math.nan, 0)])
def test_rig_refuses_a_non_finite_set_voltages_and_goes_to_zero(rig, vx, vy, detail):
    peer = session(rig)
    peer.command(P.SetVoltages(3.0, -2.0), 102)
    cycles(rig)
    assert rig.applied == (3.0, -2.0)
    peer.send(set_voltages_raw(103, vx, vy))
    cycles(rig)
    got = peer.messages()
    assert (P.NackReason.BAD_VALUE, 103, detail) in nacks(got)
    assert rig.applied == (0.0, 0.0) and rig.enabled  # 0 V at once; the PC decides what next
    telemetry = [m for m in got if isinstance(m, P.Telemetry)][-1]
    assert (telemetry.voltage_x, telemetry.voltage_y) == (0.0, 0.0) and telemetry.last_seq == 102
    assert rig.outcomes["bad_value"] == 1
    cycles(rig, 20)
    assert max(abs(v) for pair in rig.history[-20:] for v in pair) == 0.0  # and stays there


@pytest.mark.parametrize("watchdog_ms", [0, 1001, 65535])
def test_rig_refuses_enable_with_a_watchdog_outside_its_range(rig, watchdog_ms):
    peer = Peer(rig.address)
    peer.command(P.Hello(nonce=1), 10)
    cycles(rig)
    reply = next(m for m in peer.messages() if isinstance(m, P.HelloReply))
    assert (reply.watchdog_min_ms, reply.watchdog_max_ms) == (5, 1000)
    peer.send(raw_frame(P.MsgType.ENABLE, 11, struct.pack("<H", watchdog_ms)))
    cycles(rig)
    assert (P.NackReason.BAD_VALUE, 11, 0) in nacks(peer.messages())
    assert not rig.enabled and rig.outcomes["bad_value"] == 1
    peer.command(P.SetVoltages(5.0, 5.0), 12)
    cycles(rig, 5)
    assert max(abs(v) for pair in rig.history for v in pair) == 0.0


# ---- safety 3: each datagram on its own ---------------------------------------------

@pytest.mark.parametrize("stray", [b"\x55\x66\x77", bytes([0x55]) * 65000, b"\x00", b""],
                         ids=["garbage", "65000 bytes", "a lone 0x00", "empty"])
def test_a_disable_after_stray_bytes_is_obeyed_at_once(rig, stray):
    peer = session(rig)
    peer.command(P.SetVoltages(2.0, 0.0), 102)
    cycles(rig)
    assert rig.applied == (2.0, 0.0)
    before = rig.rx_malformed
    peer.send(stray)
    peer.command(P.Disable(), 103)
    cycles(rig)
    assert rig.applied == (0.0, 0.0) and not rig.enabled
    assert rig.rx_malformed == before + 1  # the stray datagram is counted, not silently eaten
    assert rig.outcomes == Counter({"applied": 4, "malformed": 1})


def test_a_frame_without_its_trailing_zero_is_taken(rig):
    peer = session(rig)
    peer.send(P.encode(P.SetVoltages(1.5, 0.5), 102)[:-1])
    cycles(rig)
    assert rig.applied == (1.5, 0.5) and rig.last_seq == 102
    peer.send(P.encode(P.Disable(), 103)[:-1])
    cycles(rig)
    assert rig.applied == (0.0, 0.0) and not rig.enabled


# ---- safety 4: the session belongs to the peer that said HELLO ------------------------

def test_a_stray_peer_neither_takes_the_telemetry_nor_commands_the_drives(rig):
    owner = session(rig)
    stranger = Peer(rig.address)
    owner.command(P.SetVoltages(1.0, 0.0), 102)
    stranger.command(P.SetVoltages(24.0, 24.0), 500)
    stranger.command(P.Enable(1000), 501)
    stranger.send(b"\x01\x02\x03")
    cycles(rig, 5)
    assert rig.peer == ("udp", owner.socket.getsockname())
    assert rig.applied == (1.0, 0.0)
    assert max(abs(v) for pair in rig.history for v in pair) == 1.0
    to_stranger = stranger.messages()
    assert not any(isinstance(m, P.Telemetry) for m in to_stranger)
    # NO_SESSION names who holds the rig: the owner's port
    assert (P.NackReason.NO_SESSION, 500, owner.socket.getsockname()[1]) in nacks(to_stranger)
    assert sum(isinstance(m, P.Telemetry) for m in owner.messages()) == 5
    assert rig.outcomes["foreign"] == 2 and rig.outcomes["malformed"] == 1
    # any host may stop the rig; a HELLO takes the session over only once its owner has been
    # silent for longer than its watchdog (docs/protocol.md 6.2; tests/test_rig_sessions.py)
    stranger.command(P.Disable(), 502)
    cycles(rig)
    assert not rig.enabled and rig.applied == (0.0, 0.0)
    stranger.command(P.Hello(nonce=3), 503)
    cycles(rig, 2)
    assert rig.peer == ("udp", owner.socket.getsockname()) and rig.outcomes["busy"] == 1
    cycles(rig, 1000)  # the owner's watchdog (1000 ms) of silence
    stranger.messages()
    stranger.command(P.Hello(nonce=3), 504)
    cycles(rig, 2)
    assert rig.peer == ("udp", stranger.socket.getsockname())
    assert any(isinstance(m, P.Telemetry) for m in stranger.messages())


# ---- the fuzz test ------------------------------------------------------------------

def _fuzz_datagrams(rng: random.Random, peer_seq: int, count: int):
    """(sender, datagram, expected outcome) tuples; sender 0 is the owner, 1 a stranger.

    The owner's frames are a fresh SET_VOLTAGES in every batch of 10 (applied, feeding the
    watchdog), stale ones, NaN ones, bit flips, truncations, concatenations and
    oversized or random datagrams. The stranger's are valid commands (ignored) and garbage.
    An undecodable datagram's outcome is what the reference decoder makes of it.
    """
    def garbage_outcome(data):
        result = P.FrameDecoder().datagram_result(data)
        if isinstance(result, P.Frame) or result.header is not None:
            return None  # decodes (or has a good CRC): not garbage, not used
        return "crc" if result.reason == "crc" else "malformed"

    items = []
    seq = peer_seq
    while len(items) < count:
        seq += 1
        volts = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
        items.append((0, P.encode(P.SetVoltages(*volts), seq), "applied"))
        for _ in range(9):
            kind = rng.randrange(10)
            good = P.encode(P.SetVoltages(rng.uniform(-0.5, 0.5), 0.0), seq)  # seq already used: a duplicate
            if kind == 0:
                items.append((0, good, "stale"))
            elif kind == 1:
                seq += 1
                items.append((0, set_voltages_raw(seq, math.nan, 0.0), "bad_value"))
            elif kind in (2, 3):  # 1 to 4 flipped bits
                data = bytearray(good)
                for _ in range(rng.randint(1, 4)):
                    data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
                items.append((0, bytes(data), garbage_outcome(bytes(data))))
            elif kind == 4:
                cut = good[:rng.randrange(0, len(good) - 1)]
                items.append((0, cut, garbage_outcome(cut)))
            elif kind == 5:
                items.append((0, good + good, "malformed"))
            elif kind == 6:
                size = rng.choice([rng.randint(1, 300), rng.randint(259, 65000)])
                data = bytes(rng.randrange(256) for _ in range(min(size, 600))) * (size // 600 + 1)
                items.append((rng.randrange(2), data[:size], garbage_outcome(data[:size])))
            elif kind == 7:  # the stranger's commands, and its HELLO: the owner's session is held
                message = rng.choice([P.SetVoltages(24.0, -24.0), P.Enable(1000), P.ZeroEncoders(), P.Hello(nonce=7)])
                items.append((1, P.encode(message, rng.randrange(65536)),
                              "busy" if isinstance(message, P.Hello) else "foreign"))
            else:
                data = bytes(rng.randrange(1, 256) for _ in range(rng.randint(1, 40)))
                items.append((1, data, garbage_outcome(data)))
    return [item for item in items if item[2] is not None], seq


def test_fuzzed_datagrams_from_two_peers_never_reach_the_drives(rig):
    owner = session(rig, seq=1000)
    stranger = Peer(rig.address)
    before = Counter(rig.outcomes)
    items, last_seq = _fuzz_datagrams(random.Random(20261215), 1001, 3000)
    peers = (owner, stranger)
    to_owner, to_stranger = [], []
    for start in range(0, len(items), 10):  # 10 datagrams per cycle: no socket buffer fills
        for sender, data, _ in items[start:start + 10]:
            peers[sender].send(data)
        cycles(rig)
        to_owner += owner.messages()
        to_stranger += stranger.messages()
        assert rig.enabled, f"disabled after datagram {start}: {rig.outcomes - before}"
    expected = Counter(outcome for _, _, outcome in items)
    received = rig.outcomes - before
    assert rig.datagrams == owner.sent + stranger.sent  # nothing lost on the way
    assert received == expected
    telemetry = [m for m in to_owner if isinstance(m, P.Telemetry)]
    assert len(telemetry) == len(range(0, len(items), 10))  # one per cycle, to the owner
    assert telemetry[-1].rx_crc_errors == expected["crc"] and telemetry[-1].rx_malformed == expected["malformed"]
    assert telemetry[-1].rx_stale == expected["stale"]
    assert expected["busy"] > 10  # the stranger's HELLOs during the enabled session, all refused
    assert to_stranger and all(isinstance(m, P.Nack) for m in to_stranger)  # NO_SESSION, SESSION_BUSY
    # what reached the drives: the owner's half volts (0 V after each NaN), never the stranger's 24 V
    assert max(abs(v) for pair in rig.history for v in pair) <= 0.5
    # and a DISABLE is obeyed at once, right after more garbage
    owner.command(P.SetVoltages(0.5, -0.5), last_seq + 1)
    cycles(rig)
    assert rig.applied == (0.5, -0.5)
    owner.send(bytes([0x42]) * 65000)
    stranger.send(b"\x03\x01\x02")
    owner.command(P.Disable(), last_seq + 2)
    cycles(rig)
    assert rig.applied == (0.0, 0.0) and not rig.enabled
    last = [m for m in owner.messages() if isinstance(m, P.Telemetry)][-1]
    assert (last.voltage_x, last.voltage_y) == (0.0, 0.0) and not last.status & P.STATUS_ENABLED
    stranger.close()
    owner.close()


def test_fuzzed_signed_frames_forged_replayed_and_a_second_peers_hello_never_reach_the_drives(fmu_paths, tmp_path):
    """A rig with a key (docs/protocol.md 17), bursts of hostile frames: replays of the
    owner's recorded frames, forgeries (a signed byte changed, the CRC made good again),
    frames signed with another key, unsigned ones, and a second peer that has the key and
    says HELLO, ENABLE, SET_VOLTAGES(24, 24) during the enabled session. After every burst
    the owner still commands the drives, and its DISABLE is obeyed at once."""
    import itertools

    from ip3d.hardware_io.signing import KEY_SIZE, Signer, make_key_file, read_key_file

    path = tmp_path / "rig.key"
    make_key_file(path)
    key = read_key_file(path)
    rig = make_rig(key_file=path)
    endpoints = rig.open()
    host, port = endpoints["udp"][len("udp://"):].rsplit(":", 1)
    clock = itertools.count(time.time(), 1e-3).__next__  # one clock for both key holders: 1 ms per frame signed
    owner_signer, stranger_signer, wrong = Signer(key, clock), Signer(key, clock), Signer(bytes(KEY_SIZE), clock)
    owner, stranger = Peer((host, int(port))), Peer((host, int(port)))
    rng = random.Random(20261223)
    seq, recorded, expected = 100, [], Counter()

    def signed(message, signer=owner_signer):
        nonlocal seq
        seq += 1
        return P.encode(message, seq, signer=signer)

    def forged(data):
        raw = bytearray(P.cobs_decode(data[:-1]))
        raw[rng.randrange(6, len(raw) - 2)] ^= 1 << rng.randrange(8)  # payload, timestamp or tag
        raw[-2:] = P.crc16(bytes(raw[:-2])).to_bytes(2, "little")
        return P.cobs_encode(bytes(raw)) + b"\x00"

    try:
        owner.send(signed(P.Hello(nonce=1)))
        cycles(rig)
        owner.send(signed(P.Enable(1000)))
        cycles(rig)
        assert rig.enabled and rig.peer == ("udp", owner.socket.getsockname())
        before = Counter(rig.outcomes)
        for burst in range(40):
            volts = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
            recorded.append(signed(P.SetVoltages(*volts)))
            owner.send(recorded[-1])
            expected["applied"] += 1
            items = []
            for _ in range(12):
                kind = rng.randrange(6)
                if kind == 0:  # a replay of a recorded frame of the owner: its tag is good, its time old
                    items.append((owner, rng.choice(recorded), "replayed"))
                elif kind == 1:
                    items.append((rng.choice((owner, stranger)), forged(signed(P.SetVoltages(24.0, 24.0))),
                                  "unauthenticated"))
                elif kind == 2:  # another key
                    items.append((rng.choice((owner, stranger)), signed(P.SetVoltages(24.0, 24.0), wrong),
                                  "unauthenticated"))
                elif kind == 3:  # unsigned
                    items.append((rng.choice((owner, stranger)), P.encode(P.SetVoltages(24.0, 24.0), seq + 1000),
                                  "unauthenticated"))
                elif kind == 4:  # a second peer with the key: its HELLO during the enabled session
                    items.append((stranger, signed(P.Hello(nonce=burst), stranger_signer), "busy"))
                else:
                    message = rng.choice([P.Enable(1000), P.SetVoltages(24.0, 24.0)])
                    items.append((stranger, signed(message, stranger_signer), "foreign"))
            for sender, data, outcome in items:
                sender.send(data)
                expected[outcome] += 1
            cycles(rig)
            assert rig.enabled and rig.peer == ("udp", owner.socket.getsockname()), burst
            assert rig.applied == tuple(float(np.float32(v)) for v in volts), burst  # the owner's, not 24 V
            # the owner still commands the drives, and its DISABLE is obeyed at once
            volts = (rng.uniform(-0.5, 0.5), 0.25)
            owner.send(signed(P.SetVoltages(*volts)))
            cycles(rig)
            assert rig.applied == tuple(float(np.float32(v)) for v in volts), burst
            owner.send(bytes([0x42]) * 1000)
            owner.send(signed(P.Disable()))
            cycles(rig)
            assert not rig.enabled and rig.applied == (0.0, 0.0), burst
            owner.send(signed(P.Enable(1000)))
            cycles(rig)
            assert rig.enabled, burst
            expected["applied"] += 3
            expected["malformed"] += 1
        received = rig.outcomes - before
        assert received == expected, (received, expected)
        assert max(abs(v) for pair in rig.history for v in pair) <= 0.5  # never the 24 V of a forged frame
        telemetry = [m for m in owner.messages() if isinstance(m, P.Telemetry)]
        assert telemetry[-1].rx_replayed == expected["replayed"]
        assert telemetry[-1].rx_auth_errors == expected["unauthenticated"]
    finally:
        owner.close()
        stranger.close()
        rig.close()


# ---- no traceback: rig options ------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["--udp-port", "99999"], "--udp-port must be 0..65535 (an integer), got 99999"),
    (["--camera-port", "-1"], "--camera-port must be 0..65535 (an integer), got -1"),
    (["--udp-port", "9500", "--camera-port", "9500"], "--udp-port and --camera-port must differ"),
    (["--max-voltage", "-24"], "--max-voltage must be positive and at most 1000 (a finite number), got -24.0"),
    (["--max-voltage", "nan"], "--max-voltage must be positive"),
    (["--counts-per-m", "0"], "--counts-per-m must be positive"),
    (["--drop-rate", "2"], "--drop-rate must be 0..1"),
    (["--duration", "inf"], "--duration must be positive"),
    (["--set", "psi_0=nan"], "--set 'psi_0=nan': the value must be finite"),
    (["--set", "psi_0"], "--set 'psi_0': expected NAME=NUMBER"),
    (["--camera-pause", "x"], "--camera-pause must be START,DURATION in seconds, got 'x'"),
    (["--silence", "1,-1"], "--silence '1,-1': START must be >= 0 and DURATION > 0"),
    (["--fault", "bogus,1,1"], "--fault 'bogus,1,1': the fault is one of estop, drive-x, drive-y, supply"),
    (["--fault", "estop,1"], "--fault estop must be START,DURATION in seconds"),
    (["--travel-limit-m", "0"], "--travel-limit-m must be positive"),
    (["--seed", "-5"], "--seed must be at least 0 (an integer), got -5"),
    (["--set", "V_max=-5"], "--set V_max: the drives' limit is --max-voltage"),
])
def test_rig_options_are_refused_with_exit_2(capsys, argv, message):
    assert main(["rig", "--no-serial", "--no-camera", *argv]) == 2
    err = capsys.readouterr().err
    assert f"error: {message}" in err and "Traceback" not in err


def test_rig_plant_must_be_a_plant_fmu(tmp_path, capsys, fmu_paths):
    not_fmu = tmp_path / "plant.fmu"
    not_fmu.write_text("not a zip")
    for plant, message in [
        (not_fmu, f"--plant {not_fmu}: not an FMU (BadZipFile"),
        (tmp_path / "missing.fmu", f"--plant {tmp_path / 'missing.fmu'}: no such file"),
        (tmp_path, f"--plant {tmp_path}: not a file"),
        (FMUS / "LQRController.fmu", f"--plant {FMUS / 'LQRController.fmu'}: not a plant FMU: it has no input Vx, "
                                     "input Vy, output x, output y"),
    ]:
        assert main(["rig", "--no-serial", "--no-camera", "--plant", str(plant)]) == 2
        assert f"error: {message}" in capsys.readouterr().err
    assert main(["rig", "--no-serial", "--no-camera", "--set", "nope=1"]) == 2
    assert "has no variable nope" in capsys.readouterr().err


# ---- no traceback: bridge options ---------------------------------------------------

OPEN_LOOP = ["--voltage-steps", "0.1:1:0"]


@pytest.mark.parametrize("argv, message", [
    (["--rig", "udp://127.0.0.1:99999", *OPEN_LOOP], "--rig udp://127.0.0.1:99999: a UDP URL is udp://HOST:PORT with "
                                                     "PORT 1..65535"),
    (["--rig", "udp://127.0.0.1:port", *OPEN_LOOP], "a UDP URL is udp://HOST:PORT"),
    (["--rig", "serial:///dev/ttyUSB0?baud=-5", *OPEN_LOOP], "baud must be one integer 1..2147483647, got -5"),
    (["--rig", "serial:///dev/ttyUSB0?baud=99999999999999999", *OPEN_LOOP], "baud must be one integer"),
    (["--rig", "serial:///dev/ttyUSB0?speed=9600", *OPEN_LOOP], "unknown parameter 'speed'"),
    (["--rig", "ftp://rig", *OPEN_LOOP], "unknown scheme 'ftp'"),
    (["--rig", "udp://127.0.0.1:9", "--voltage-steps", "bad"], "--voltage-steps item 'bad' is not TIME:VX:VY"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--v-max", "nan"], "--v-max must be positive"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--duration", "nan"], "--duration must be positive"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--rate", "inf"], "--rate must be positive"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--set", "V_max=nan"], "--set 'V_max=nan': the value must be finite"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--set", "V_max=inf"], "the value must be finite"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--camera-position", "0,0"], "--camera-position is X,Y,H"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--camera-position", "0,nan,1"], "--camera-position is X,Y,H"),
    (["--rig", "udp://127.0.0.1:9"], "give --fmu and --camera (closed loop), or --voltage-steps"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--rate", "10"], "--rate 10 sends a command every 100 ms: the rig's "
                                                                  "watchdog (--watchdog-ms 50) would stop every run"),
    (["--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--set", "V_max=30"], "--set V_max: the controller's limit is --v-max"),
])
def test_bridge_options_are_refused_with_exit_2(capsys, argv, message):
    assert main(["bridge", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ") and "Traceback" not in err


@pytest.mark.parametrize("argv, message", [
    (["rig", "--udp-port", "abc"], "argument --udp-port: invalid int value: 'abc'"),
    (["rig", "--max-voltage", "lots"], "argument --max-voltage: invalid float value: 'lots'"),
    (["bridge", "--rig", "udp://127.0.0.1:9", *OPEN_LOOP, "--watchdog-ms", "5.5"],
     "argument --watchdog-ms: invalid int value: '5.5'"),
])
def test_options_that_are_not_numbers_exit_2(capsys, argv, message):
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2 and message in capsys.readouterr().err


def test_bridge_files_are_checked_before_connecting(tmp_path, capsys, calibration):  # noqa: F811
    rig = ["--rig", "udp://127.0.0.1:9"]
    closed = [*rig, "--camera", "udp://127.0.0.1:9101", "--calibration", str(calibration)]
    controller = str(FMUS / "LQRController.fmu")
    not_fmu = tmp_path / "c.fmu"
    not_fmu.write_text("x")
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{")
    missing_field = tmp_path / "missing.json"
    fields = json.loads(calibration.read_text())
    dropped = sorted(fields)[0]
    del fields[dropped]
    missing_field.write_text(json.dumps(fields))
    cases = [
        ([*closed, "--fmu", str(not_fmu)], f"--fmu {not_fmu}: not an FMU (BadZipFile"),
        ([*closed, "--fmu", str(tmp_path / "no.fmu")], f"--fmu {tmp_path / 'no.fmu'}: no such file"),
        ([*closed, "--fmu", str(tmp_path)], f"--fmu {tmp_path}: not a file"),
        ([*closed, "--fmu", str(FMUS / "Rig.fmu")], f"--fmu {FMUS / 'Rig.fmu'}: not a controller FMU: it has no "
                                                    "input psi_m, input x_m"),
        ([*closed, "--fmu", controller, "--set", "nope=1"], "not a controller FMU: it has no variable nope"),
        ([*rig, "--camera", "udp://127.0.0.1:9101", "--fmu", controller, "--calibration", str(bad_json)],
         f"--calibration {bad_json}: not valid JSON"),
        ([*rig, "--camera", "udp://127.0.0.1:9101", "--fmu", controller, "--calibration", str(missing_field)],
         f"--calibration {missing_field}"),  # and names the field: below
        ([*rig, "--camera", "udp://127.0.0.1:9101", "--fmu", controller, "--calibration", str(tmp_path / "no.json")],
         "no such calibration file"),
        ([*rig, "--camera", "ftp://cam", "--fmu", controller, "--calibration", str(calibration)],
         "--camera ftp://cam: not udp://HOST:PORT, a directory of frames"),
        ([*rig, "--camera", "udp://127.0.0.1:99999", "--fmu", controller, "--calibration", str(calibration)],
         "--camera udp://127.0.0.1:99999: a UDP URL is udp://HOST:PORT"),
        ([*rig, *OPEN_LOOP, "--log", str(tmp_path)], f"--log {tmp_path}: cannot write it"),
        ([*rig, *OPEN_LOOP, "--log", str(not_fmu / "run.csv")], f"--log {not_fmu / 'run.csv'}: cannot write it"),
        ([*rig, *OPEN_LOOP, "--fmu", controller], "--voltage-steps (open loop) takes neither --fmu nor --camera"),
    ]
    for argv, message in cases:
        assert main(["bridge", *argv]) == 2, (argv, capsys.readouterr())
        err = capsys.readouterr().err
        assert message in err and err.startswith("error: ") and "Traceback" not in err, (argv, err)
    assert main(["bridge", *rig, "--camera", "udp://127.0.0.1:9101", "--fmu", controller,
                 "--calibration", str(missing_field)]) == 2
    assert dropped in capsys.readouterr().err


def test_bridge_refuses_a_watchdog_the_rig_does_not_offer(fmu_paths, capsys):
    with running_rig() as (rig, url):
        code = main(["bridge", "--rig", url, *OPEN_LOOP, "--watchdog-ms", "2000", "--duration", "0.5"])
        time.sleep(0.05)
    out = capsys.readouterr()
    assert code == 1 and "error" not in out.err
    assert "--watchdog-ms 2000 is outside the rig's range 5..1000 ms" in out.out
    assert not rig.released and max(abs(v) for pair in rig.history for v in pair) == 0.0


# ---- the PC side: the link and the camera take only the rig's datagrams, each on its own ----

def test_the_bridge_link_takes_datagrams_from_the_rig_only_each_on_its_own():
    from ip3d.hardware_io.transport import open_link

    fake_rig = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake_rig.bind(("127.0.0.1", 0))
    link = open_link(f"udp://127.0.0.1:{fake_rig.getsockname()[1]}")
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        link.send(P.encode(P.Hello(nonce=1), 0))
        _, bridge_address = fake_rig.recvfrom(64)
        telemetry = P.Telemetry(time_us=1, counts_x=0, counts_y=0, voltage_x=0.0, voltage_y=0.0, last_seq=0, status=1)
        stranger.sendto(P.encode(telemetry, 1), bridge_address)  # forged telemetry from another socket
        fake_rig.sendto(b"\x55" * 65000, bridge_address)          # then garbage without a delimiter
        fake_rig.sendto(P.encode(telemetry, 2)[:-1], bridge_address)  # and a frame without its 0x00
        time.sleep(0.05)
        frames = link.receive(0.5)
        assert frames == [P.Frame(2, telemetry)]
        assert link.foreign == 1 and link.decoder.malformed == 1
    finally:
        for closable in (link, fake_rig, stranger):
            closable.close()


def test_the_camera_stream_takes_fragments_from_the_rig_only():
    import numpy as np

    from ip3d.hardware_io.camera_source import CameraSource

    fake_camera = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake_camera.bind(("127.0.0.1", 0))
    source = CameraSource(f"udp://127.0.0.1:{fake_camera.getsockname()[1]}")
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert source.poll(0.0) == []
        _, subscriber = fake_camera.recvfrom(64)
        forged = np.full((600, 800), 7, np.uint8)
        for datagram in split_camera_frame(1, 1000, forged):
            stranger.sendto(datagram, subscriber)
        time.sleep(0.05)
        assert source.poll(0.01) == [] and source.foreign == 8
        image = np.full((600, 800), 9, np.uint8)
        for datagram in split_camera_frame(2, 2000, image):
            fake_camera.sendto(datagram, subscriber)
        time.sleep(0.05)
        (number, got), = source.poll(0.02)
        assert number == 2 and int(got[0, 0]) == 9
    finally:
        source.close()
        fake_camera.close()
        stranger.close()
