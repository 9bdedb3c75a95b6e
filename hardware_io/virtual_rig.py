"""``ip3d rig``: a virtual rig that emulates the hardware for development and tests.

It runs the plant FMU (``Rig.fmu``, or ``Cart.fmu`` for an identification run with the rod
removed) in real time at 1 kHz (the rod is held at its start position until the first
ENABLE, as a hand holds it until the controller takes over), speaks the wire protocol of ``docs/protocol.md`` over UDP
on localhost and over a pseudo-terminal (a serial line), streams rendered 800x600 camera
frames at 123 frames/s over UDP to whoever subscribed, and enforces the watchdog: when no
command arrives for the configured time, the drives go to 0 V and are disabled.

Faults can be injected for tests: corrupted or dropped outgoing packets, a camera pause,
a disconnect (the rig stops answering for a while).
"""
from __future__ import annotations

import collections
import dataclasses
import enum
import json
import logging
import math
import os
import random
import signal
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.camera_stream import split_camera_frame
from ip3d.hardware_io.pacing import (AUTO_PRIORITY, enter_realtime, hold_cpu_wakeup_latency, leave_realtime, realtime_allowed,
                     release_cpu_wakeup_latency, reschedule)

LOG = logging.getLogger("ip3d.rig")

__all__ = ["RigConfig", "VirtualRig", "INJECTABLE_FAULTS", "OUTCOMES", "check_plant"]


@dataclass
class RigConfig:
    """Settings of the virtual rig (defaults: the project's nominal rig) [assumptions]."""

    plant: Path | None = None  # the plant FMU (default build/fmus/Rig.fmu)
    parameters: dict = field(default_factory=dict)  # plant FMU parameters (psi_0, a_x, ...)
    udp_port: int = 9100
    camera_port: int = 9101
    serial: bool = True
    counts_per_m: float = 20000.0  # encoder resolution [counts/m] (50 um per count)
    max_voltage: float | None = None  # the drives' limit [V]; None: the plant FMU's V_max (Plant.drive_limit)
    step: float = 1e-3
    duration: float | None = None  # [s] of real time, None: until stopped
    camera: bool = True
    # the camera sees the calibration sheet (laid in the plane of the upright sphere, as the
    # paper calibrates) instead of the rod: for `ip3d calibrate --camera`
    calibration_sheet: bool = False
    seed: int = 0
    drop_rate: float = 0.0  # fraction of outgoing protocol packets dropped
    corrupt_rate: float = 0.0  # fraction of outgoing protocol packets with a flipped byte
    # fault windows (start, duration) [s], counted from the first ENABLE
    camera_pause: tuple[float, float] | None = None  # no frames
    silence: tuple[float, float] | None = None  # the rig neither reads nor answers (a disconnect)
    # (name, start, duration): a persisting fault cause, one of INJECTABLE_FAULTS
    faults: list = field(default_factory=list)
    travel_limit_m: float = 0.3  # the limit switches close at +-this on both axes [m]
    ready_file: Path | None = None  # JSON with the ports and the pty path, written when serving
    # the rig's pre-shared key (ip3d rig-key): every frame signed and checked (docs/protocol.md 17); None: no key
    key_file: Path | None = None
    # SCHED_FIFO priority of the served rig's loop, as the bridge's (it stands in for real-time
    # hardware: a starved rig would show as a late bridge); "auto": if permitted; 0: the normal class
    realtime_priority: int | str = "auto"
    view: str | None = None  # [HOST:]PORT of the live view in the browser (ip3d.hardware_io.view); None: none

    def check(self) -> None:
        """Refuse values the rig cannot work with (OptionError names the option)."""
        from ip3d.hardware_io.options import OptionError, require_number, require_port, require_realtime_priority

        if self.view is not None:
            from ip3d.hardware_io.view import parse_address

            parse_address(self.view)

        for name in ("udp_port", "camera_port"):
            require_port(name, getattr(self, name))
        require_realtime_priority("realtime_priority", self.realtime_priority)
        if self.calibration_sheet and not self.camera:
            raise OptionError("--calibration-sheet shows the sheet to the camera: it cannot go with --no-camera")
        if self.udp_port and self.udp_port == self.camera_port:
            raise OptionError(f"--udp-port and --camera-port must differ, both are {self.udp_port}")
        # positive: a negative limit would make the clip drive the plant the wrong way
        if self.max_voltage is not None:  # an explicit experiment choice over the plant's own limit
            require_number("max_voltage", self.max_voltage, 0, MAX_VOLTAGE_LIMIT, low_open=True)
        require_number("counts_per_m", self.counts_per_m, 0, MAX_COUNTS_PER_M, low_open=True)
        require_number("step", self.step, 0, MAX_STEP_S, low_open=True)
        require_number("travel_limit_m", self.travel_limit_m, 0, 10, low_open=True)
        require_number("seed", self.seed, 0, integer=True)  # numpy's seeds are non-negative
        if self.duration is not None:
            require_number("duration", self.duration, 0, low_open=True)
        for name in ("drop_rate", "corrupt_rate"):
            require_number(name, getattr(self, name), 0, 1)
        for name in ("camera_pause", "silence"):
            window = getattr(self, name)
            if window is not None:
                require_number(name, window[0], 0)
                require_number(name, window[1], 0, low_open=True)
        for name, start, duration in self.faults:
            if name not in INJECTABLE_FAULTS:
                raise OptionError(f"--fault {name!r}: the fault is one of {', '.join(INJECTABLE_FAULTS)}")
            require_number("fault", start, 0)
            require_number("fault", duration, 0, low_open=True)
        for name, value in self.parameters.items():
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise OptionError(f"--set {name}={value!r}: the value must be finite")
        if "V_max" in self.parameters:  # one source: the drives' limit is --max-voltage
            raise OptionError("--set V_max: the drives' limit is --max-voltage")
        self.key()

    def key(self) -> bytes | None:
        """The key of ``key_file`` (None without one); OptionError names --key-file."""
        from ip3d.hardware_io.options import OptionError
        from ip3d.hardware_io.signing import KeyFileError, read_key_file

        try:
            return read_key_file(self.key_file) if self.key_file is not None else None
        except KeyFileError as error:
            raise OptionError(f"--key-file {error}") from None


MAX_STEP_S = 0.02  # [s] the longest control cycle taken: a real rig's is 1 ms; 50 Hz is still a rig
NACK_INTERVAL_S = 0.01  # [s] at most one NACK per reason this often (docs/protocol.md section 7): a flood
#                         of bad frames must not become a flood of NACKs
STALL_S = 0.02  # [s] a cycle this late means the process did not run (the machine is not real-time)
MAX_CLOCK_STEP_S = 0.02  # [s] the most the rig's clock advances in one cycle: after a stall of this process it
#                          catches up over a few cycles, so that the stall does not count against the
#                          bridge's commands (a real rig's firmware does not stall with the PC)
FALLEN_TILT_RAD = 1.4  # [rad] the rod lies on the table (80 deg from the vertical, in any direction): the
#                        plant is held from then on (before the model's singularity at theta = 90 deg; a
#                        rod fallen along psi would otherwise swing round, frictionless, and stand up again)
CAMERA_SEND_BUFFER = 4 << 20  # [bytes] a frame is 480 kB in 8 datagrams: room for a few in the kernel's buffer
MAX_DATAGRAM = 65536  # [bytes] read at once: more than any UDP datagram (or a serial burst within a cycle)
MAX_VOLTAGE_LIMIT = 1000.0  # [V] the largest --max-voltage taken (a plausible drive) [assumption]
MAX_COUNTS_PER_M = 1e7  # [counts/m] the finest encoder taken: +-214 m still fit the i32 counts


# the fault causes --fault can inject: (live status bit, latched fault bit); all persist
# while injected, so that ENABLE is refused meanwhile (docs/protocol.md section 8)
INJECTABLE_FAULTS = {
    "estop": (P.STATUS_ESTOP, P.FAULT_ESTOP),
    "drive-x": (P.STATUS_DRIVE_FAULT, P.FAULT_DRIVE_X),
    "drive-y": (P.STATUS_DRIVE_FAULT, P.FAULT_DRIVE_Y),
    "supply": (0, P.FAULT_SUPPLY),
}
_LIVE = P.STATUS_LIMIT_X | P.STATUS_LIMIT_Y | P.STATUS_DRIVE_FAULT | P.STATUS_ESTOP


SERIAL_PEER = ("serial", None)  # the pseudo-terminal: one line, one peer
# what became of each received frame (VirtualRig.outcomes): applied, or why it was dropped
OUTCOMES = ("applied", "crc", "malformed", "stale", "foreign", "no_session", "bad_value", "not_enabled",
            "wrong_state", "fault_active", "version_mismatch", "busy", "unauthenticated", "replayed")


class RigPhase(enum.Enum):
    """The rod's phase on the virtual rig."""

    HELD = "held"          # standing at its start position, held as by a hand, until the first ENABLE
    RELEASED = "released"  # the plant runs
    FALLEN = "fallen"      # it lies on the table: the plant is held, the drives stay off


class VirtualRig:
    """The emulated hardware: plant, drives, encoders, watchdog, camera, protocol endpoint.

    ``open()`` binds the sockets and starts the plant, ``cycle(elapsed)`` runs one control
    cycle (docs/protocol.md section 10), ``close()`` stops; ``serve()`` does all three in
    real time. Every frame received is counted in ``outcomes`` by what became of it (one
    of :data:`OUTCOMES`), every UDP datagram in ``datagrams``.

    Raises
    ------
    OptionError
        A config value out of range, or a plant FMU without the interface of a plant.
    """

    def __init__(self, config: RigConfig):
        from ip3d.cosim.blocks import FmuBlock
        from ip3d.fmus.build import FMU_DIR

        config.check()
        self.config = config
        plant = Path(config.plant or FMU_DIR / "Rig.fmu")
        plant_limit = check_plant(plant, config.parameters)
        self.max_voltage = plant_limit if config.max_voltage is None else config.max_voltage  # [V]
        self.plant = FmuBlock("plant", plant, {"V_max": self.max_voltage, **config.parameters})
        self.has_rod = "psi" in self.plant.outputs
        # [m] for the fall in any direction; a rod plant without l falls by theta alone
        self.rod_length = plant_rod_length(self.plant) if self.has_rod and "l" in self.plant.variables else math.nan
        # the rig's limits as HELLO_REPLY reports them (its watchdog range: the protocol's defaults)
        self.limits = P.HelloReply(version=P.PROTOCOL_VERSION, nonce=0, counts_per_m_x=config.counts_per_m,
                                   counts_per_m_y=config.counts_per_m, max_voltage=self.max_voltage,
                                   telemetry_period_us=round(config.step * 1e6), firmware_id="ip3d virtual rig")
        self.enabled = False
        self.watchdog_ms = P.DEFAULT_WATCHDOG_MS
        self.status = P.STATUS_VIRTUAL
        self.faults = 0
        self.voltages = (0.0, 0.0)  # the newest accepted SET_VOLTAGES (after the max-voltage clip)
        self.clipped = False  # that command was beyond the max voltage
        self.applied = (0.0, 0.0)  # what the drives get this cycle (0 when disabled, limit switches)
        self.switches = 0  # the limit switches pressed (STATUS_LIMIT_* bits)
        self.persisting = 0  # fault causes present now (FAULT_* bits): ENABLE is refused
        self.last_command = 0.0
        # the rig time [s] of the newest frame of the session's peer that passed the sequence
        # check: while it is within the watchdog, nobody else's HELLO takes the session
        self.last_heard = -math.inf
        self.last_seq = 0
        self.offset_counts = (0, 0)
        self.seq_out = 0
        # a serial line is a byte stream; a UDP datagram is decoded on its own (no buffer)
        self.serial_decoder = P.FrameDecoder()
        self.udp_decoder = P.FrameDecoder()
        # never resynchronised: the rig must not apply an older command after a newer one;
        # a PC that restarted says HELLO
        self.tracker = P.SequenceTracker(resync_after=None)
        self.rx_crc_errors = self.rx_malformed = self.rx_stale = 0  # this session's (TELEMETRY)
        self.outcomes = collections.Counter()
        self.datagrams = 0  # UDP datagrams received
        self.telemetry_sent = 0  # TELEMETRY packets sent (while running, not after a fall)
        self.telemetry_span = [0.0, 0.0]  # perf_counter() [s] of the first and the last telemetry sent
        self.rng = random.Random(config.seed)
        # signed frames (docs/protocol.md 17): the newest PC timestamp is kept across sessions (a
        # recorded session replayed later is refused); at the start, nothing older than the window
        from ip3d.hardware_io.signing import REPLAY_WINDOW, Signer, Verifier, timestamp_now

        key = config.key()
        self.signer = Signer(key) if key is not None else None
        self.verifier = Verifier(key, newest=max(0, timestamp_now() - REPLAY_WINDOW))
        self.rx_auth_errors = self.rx_replayed = 0  # this session's (TELEMETRY)
        self._auth_told: set = set()  # (peer, problem) said once each
        self.peer = None  # the session's peer, ("udp", address) or SERIAL_PEER; None: no session
        self.camera_peer = None
        self._last_nack: dict = {}
        self._busy_told: set = set()  # the peers told this session that it is held (said once each)
        self.phase = RigPhase.HELD
        self.released_at = None  # the rig's time of the first ENABLE
        self.stalls, self.longest_stall, self.longest_stall_at = 0, 0.0, 0.0  # cycles this process did not run for > STALL_S
        self.udp = self.cam = self.renderer = None  # the sockets of the protocol and the camera, its renderer
        # the pseudo-terminal (the serial line); the slave end is kept open so that the line
        # exists before a client opens it
        self.pty_master = self.pty_slave = None
        self.time = 0.0  # the rig's clock (telemetry timestamps)
        self.plant_time = 0.0  # the plant's, which starts when the rod is released
        self.view = None  # the live view (ip3d.hardware_io.view.rig_view) with --view
        self.outputs = None  # the plant's outputs after the last cycle (with a rod)

    # ---- protocol handling (docs/protocol.md section 9.2) ----
    def _send(self, message, peer) -> None:
        data = P.encode(message, self.seq_out, signer=self.signer)
        self.seq_out = (self.seq_out + 1) & 0xFFFF
        if self.rng.random() < self.config.drop_rate:
            return
        if self.rng.random() < self.config.corrupt_rate and len(data) > 2:
            index = self.rng.randrange(len(data) - 1)
            data = data[:index] + bytes([data[index] ^ 0x5A or 1]) + data[index + 1:]
        transport, address = peer
        if transport == "udp" and self.udp is not None:
            try:
                self.udp.sendto(data, address)
            except OSError:
                pass  # e.g. the peer's host is unreachable: the rig goes on
        elif transport == "serial" and self.pty_master is not None:
            try:
                os.write(self.pty_master, data)
            except OSError:
                pass  # nobody has the line open

    def _nack(self, reason, msg_type, seq, peer, now, detail=0) -> None:
        if msg_type == P.MsgType.DISABLE:  # a DISABLE is never NACKed
            return
        if now - self._last_nack.get(reason, -1.0) < NACK_INTERVAL_S:
            return
        self._last_nack[reason] = now
        self._send(P.Nack(reason=int(reason), rejected_type=msg_type, rejected_seq=seq, detail=detail), peer)

    def _drives_off(self) -> None:
        self.enabled = False
        self.voltages = (0.0, 0.0)
        self.clipped = False
        self.status &= ~P.STATUS_ENABLED

    def receive_datagram(self, data: bytes, address, now: float) -> str:
        """One UDP datagram: one frame on its own (docs/protocol.md section 3). Returns its outcome."""
        self.datagrams += 1
        return self._receive_result(self.udp_decoder.datagram_result(data), ("udp", address), now)

    def receive_serial(self, data: bytes, now: float) -> list[str]:
        """Bytes of the serial line (a stream of 0x00-terminated frames). Returns the outcomes."""
        return [self._receive_result(result, SERIAL_PEER, now) for result in self.serial_decoder.results(data)]

    def _receive_result(self, result, peer, now: float) -> str:
        outcome = self._process(result, peer, now)
        self.outcomes[outcome] += 1
        return outcome

    def _process(self, result, peer, now: float) -> str:
        """Steps 1 to 13 of docs/protocol.md section 9.2 for one frame (or the error that
        dropped it); returns the outcome (one of OUTCOMES)."""
        error = result if isinstance(result, P.FrameError) else None
        if error is not None and error.header is None:  # 1, 2: nothing of it can be trusted
            if error.reason == "crc":
                self.rx_crc_errors += 1
                return "crc"
            self.rx_malformed += 1
            return "malformed"
        if error is not None:
            version, msg_type, seq = error.header.version, error.header.msg_type, error.header.seq
            message = None
        else:
            version, msg_type, seq, message = result.version, int(result.message.TYPE), result.seq, result.message
        if msg_type == P.MsgType.DISABLE:  # 3: obeyed whenever its CRC is good
            self._drives_off()
        if error is not None and error.reason == "length":  # 4
            self.rx_malformed += 1
            self._nack(P.NackReason.BAD_LENGTH, msg_type, seq, peer, now, detail=error.carried)
            return "malformed"
        # 4a: authentication (docs/protocol.md 17); the timestamp counts once the frame is the session's
        problem = self.verifier.check(result.signature, advance=False)
        if problem is not None:
            return self._unauthenticated(problem, msg_type, seq, peer, now)
        if msg_type == P.MsgType.HELLO:  # 5
            return self._hello(message, seq, peer, now, result.signature)
        if self.peer is None or peer != self.peer:  # 6: only the session's peer commands the rig
            self._nack(P.NackReason.NO_SESSION, msg_type, seq, peer, now, detail=self._holder_port())
            return "no_session" if self.peer is None else "foreign"
        self.verifier.advance(result.signature)
        if version != P.PROTOCOL_VERSION:  # 7
            self.rx_malformed += 1
            self._nack(P.NackReason.VERSION_MISMATCH, msg_type, seq, peer, now,
                       detail=P.PROTOCOL_VERSION | P.PROTOCOL_VERSION << 8)
            return "malformed"
        if not self.tracker.update(seq).accepted:  # 8: never an older command after a newer one
            self.rx_stale += 1
            self._nack(P.NackReason.STALE_SEQUENCE, msg_type, seq, peer, now, detail=self.tracker.last)
            return "stale"
        self.last_heard = now  # the owner is alive: its session is held (docs/protocol.md 6.2)
        if (error is not None and error.reason == "type") or msg_type & 0x80:  # 9: unknown, or rig -> PC
            self.rx_malformed += 1
            self._nack(P.NackReason.UNKNOWN_TYPE, msg_type, seq, peer, now)
            return "malformed"
        if error is not None:  # 10: the payload size for the type
            self.rx_malformed += 1
            self._nack(P.NackReason.BAD_LENGTH, msg_type, seq, peer, now, detail=P.payload_size(msg_type))
            return "malformed"
        return self._apply(message, seq, peer, now)  # 11 .. 13

    def _unauthenticated(self, problem: str, msg_type: int, seq: int, peer, now: float) -> str:
        """Step 4a failed: count, NACK AUTH_FAILED (its detail says why), say it once per
        peer and problem; the frame has no effect (a DISABLE has had its own at step 3)."""
        if problem == "old":
            self.rx_replayed += 1
        else:
            self.rx_auth_errors += 1
        if (peer, problem) not in self._auth_told:
            self._auth_told.add((peer, problem))
            why = {"unsigned": "unsigned, and this rig has a key (--key-file)",
                   "tag": "signed with another key than this rig's (a key mismatch, or forged)",
                   "old": "replayed (its timestamp is not newer than the newest taken)",
                   "unexpected": "signed, and this rig has no key (start it with --key-file)"}[problem]
            LOG.warning(f"virtual rig: frames from {_peer_text(peer)} refused: {why}")
        self._nack(P.NackReason.AUTH_FAILED, msg_type, seq, peer, now, detail=P.AUTH_PROBLEMS[problem])
        return "replayed" if problem == "old" else "unauthenticated"

    def _holder_port(self) -> int:
        """The NACK detail naming who holds the session: its peer's UDP port (0: none, or the serial line)."""
        return self.peer[1][1] if self.peer is not None and self.peer[0] == "udp" else 0

    def held(self, now: float) -> bool:
        """Whether the session is held: its peer's frames keep arriving within the watchdog
        (docs/protocol.md 6.2). Once the peer has been silent for longer, the watchdog has
        stopped the drives, and a HELLO of another peer may open a new session."""
        return self.peer is not None and (now - self.last_heard) * 1e3 <= self.watchdog_ms

    def _hello(self, message, seq, peer, now, signature=None) -> str:
        """Step 5: a HELLO of another peer while the session is held is refused (NACK
        SESSION_BUSY, no effect at all); else every HELLO ends the session (0 V, disabled),
        then opens one if it can."""
        if peer != self.peer and self.held(now):
            if peer not in self._busy_told:  # said once per peer and session: a flood of HELLOs is no flood of lines
                self._busy_told.add(peer)
                LOG.warning(f"virtual rig: HELLO from {_peer_text(peer)} refused: the session of {_peer_text(self.peer)} "
                            f"is live (its commands arrive within the {self.watchdog_ms} ms watchdog)")
            self._nack(P.NackReason.SESSION_BUSY, P.MsgType.HELLO, seq, peer, now, detail=self._holder_port())
            return "busy"
        self._drives_off()
        self.peer = None
        self.verifier.advance(signature)  # a HELLO that ends the session is the next one's
        if message is None:  # a HELLO of the wrong payload size
            self.rx_malformed += 1
            self._nack(P.NackReason.BAD_LENGTH, P.MsgType.HELLO, seq, peer, now, detail=P.payload_size(P.MsgType.HELLO))
            return "malformed"
        if message.min_version > message.max_version:
            self._nack(P.NackReason.BAD_VALUE, P.MsgType.HELLO, seq, peer, now)
            return "bad_value"
        if not message.min_version <= P.PROTOCOL_VERSION <= message.max_version:
            self._nack(P.NackReason.VERSION_MISMATCH, P.MsgType.HELLO, seq, peer, now,
                       detail=P.PROTOCOL_VERSION | P.PROTOCOL_VERSION << 8)
            return "version_mismatch"
        self.peer = peer  # the session belongs to whoever said HELLO; telemetry goes there only
        self.last_heard = now
        self.watchdog_ms = P.DEFAULT_WATCHDOG_MS  # until the session's ENABLE sets its own
        self._busy_told = set()
        LOG.debug(f"virtual rig: a session opened by {peer} at t = {now:.3f} s")
        self.tracker.reset()
        self.tracker.update(seq)  # the HELLO's number is the baseline
        self.last_seq = seq
        self.rx_crc_errors = self.rx_malformed = self.rx_stale = self.rx_auth_errors = self.rx_replayed = 0
        self.seq_out = 0
        self._send(dataclasses.replace(self.limits, nonce=message.nonce), peer)
        return "applied"

    def _apply(self, message, seq, peer, now) -> str:
        """Steps 11 to 13: the values, the state, then the command takes effect."""
        msg_type = int(message.TYPE)
        if isinstance(message, P.Enable):
            if not self.limits.watchdog_min_ms <= message.watchdog_ms <= self.limits.watchdog_max_ms:
                self._nack(P.NackReason.BAD_VALUE, msg_type, seq, peer, now)
                return "bad_value"
            if not self.enabled:
                if self.persisting:
                    self._nack(P.NackReason.FAULT_ACTIVE, msg_type, seq, peer, now, detail=self.persisting)
                    return "fault_active"
                self.faults = 0
                self.voltages, self.clipped = (0.0, 0.0), False  # enabled at 0 V
                self.enabled = True
                self.status = (self.status | P.STATUS_ENABLED) & ~P.STATUS_WATCHDOG
            self.watchdog_ms = message.watchdog_ms
            self.last_command = now
        elif isinstance(message, P.SetVoltages):
            for offset, value in ((0, message.vx), (4, message.vy)):
                if not math.isfinite(value):  # a broken controller: 0 V, the watchdog is not fed
                    self.voltages, self.clipped = (0.0, 0.0), False
                    self._nack(P.NackReason.BAD_VALUE, msg_type, seq, peer, now, detail=offset)
                    return "bad_value"
            if not self.enabled:
                self._nack(P.NackReason.NOT_ENABLED, msg_type, seq, peer, now)
                return "not_enabled"
            limit = self.max_voltage
            vx, vy = (min(limit, max(-limit, v)) for v in (message.vx, message.vy))  # finite: checked above
            self.voltages = (vx, vy)
            self.clipped = (vx, vy) != (message.vx, message.vy)
            self.last_command = now  # only accepted commands feed the watchdog
        elif isinstance(message, P.ZeroEncoders):
            if self.enabled:
                self._nack(P.NackReason.WRONG_STATE, msg_type, seq, peer, now)
                return "wrong_state"
            x, y = self._positions()
            self.offset_counts = (round(x * self.config.counts_per_m), round(y * self.config.counts_per_m))
            self.status |= P.STATUS_ZEROED
        self.last_seq = seq  # 13 (a DISABLE has taken effect at step 3 already)
        return "applied"

    def _positions(self):
        out = self.plant.get_outputs(self.plant_time)
        return out["x"], out["y"]

    def telemetry(self) -> P.Telemetry:
        x, y = self._positions()
        c = self.config.counts_per_m
        status = (self.status & ~P.STATUS_FAULT) | (P.STATUS_FAULT if self.faults else 0)
        wrap = 0xFFFF  # the counters are u16 and wrap (docs/protocol.md section 7)
        return P.Telemetry(time_us=int(self.time * 1e6), counts_x=round(x * c) - self.offset_counts[0],
                           counts_y=round(y * c) - self.offset_counts[1], voltage_x=self.applied[0],
                           voltage_y=self.applied[1], last_seq=self.last_seq, status=status, faults=self.faults,
                           rx_crc_errors=self.rx_crc_errors & wrap, rx_malformed=self.rx_malformed & wrap,
                           rx_lost=self.tracker.lost & wrap, rx_stale=self.rx_stale & wrap,
                           rx_auth_errors=self.rx_auth_errors & wrap, rx_replayed=self.rx_replayed & wrap)

    # ---- the rig's inputs: limit switches, drive fault lines, e-stop, supply ----
    def read_inputs(self, now: float, since: float) -> None:
        """Step 2 of the rig's cycle (docs/protocol.md section 10): the switches and fault
        lines now, faults latched, the drives disabled on a fault event while enabled."""
        x, y = self._positions()
        limit = self.config.travel_limit_m
        switches = ((P.STATUS_LIMIT_X_NEG if x <= -limit else 0) | (P.STATUS_LIMIT_X_POS if x >= limit else 0)
                    | (P.STATUS_LIMIT_Y_NEG if y <= -limit else 0) | (P.STATUS_LIMIT_Y_POS if y >= limit else 0))
        closed = switches & ~self.switches  # limit switches trip on the edge
        self.switches = switches
        live, persisting = 0, 0
        for name, start, duration in self.config.faults:
            if start <= since < start + duration:
                live |= INJECTABLE_FAULTS[name][0]
                persisting |= INJECTABLE_FAULTS[name][1]
        self.persisting = persisting
        self.status = (self.status & ~_LIVE) | switches | live
        events = persisting
        if self.enabled and closed & P.STATUS_LIMIT_X:
            events |= P.FAULT_LIMIT_X
        if self.enabled and closed & P.STATUS_LIMIT_Y:
            events |= P.FAULT_LIMIT_Y
        new = events & ~self.faults
        self.faults |= events
        if new and self.enabled:
            self._drives_off()
            LOG.warning(f"virtual rig: fault {', '.join(P.describe_faults(new))} at t = {now:.3f} s: drives off")

    def drive_voltages(self) -> tuple[float, float]:
        """Step 4: the voltages the drives get; towards a pressed limit switch, 0."""
        self.status &= ~P.STATUS_VOLTAGE_LIMITED
        if not self.enabled:
            return 0.0, 0.0
        vx, vy = self.voltages
        sw = self.switches
        if (vx < 0 and sw & P.STATUS_LIMIT_X_NEG) or (vx > 0 and sw & P.STATUS_LIMIT_X_POS):
            vx = 0.0
        if (vy < 0 and sw & P.STATUS_LIMIT_Y_NEG) or (vy > 0 and sw & P.STATUS_LIMIT_Y_POS):
            vy = 0.0
        if self.clipped or (vx, vy) != self.voltages:
            self.status |= P.STATUS_VOLTAGE_LIMITED
        return vx, vy

    # ---- the real-time loop ----
    def open(self) -> dict:
        """Bind the sockets (port 0: one the system picks), open the pty, start the plant,
        warm the renderer. Returns the endpoints (URLs, and the pid)."""
        cfg = self.config
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(("127.0.0.1", cfg.udp_port))
        self.udp.setblocking(False)
        self.cam = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.cam.bind(("127.0.0.1", cfg.camera_port))
        self.cam.setblocking(False)
        self.cam.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, CAMERA_SEND_BUFFER)
        pty_path = None
        if cfg.serial:
            self.pty_master, self.pty_slave = os.openpty()
            pty_path = os.ttyname(self.pty_slave)
            os.set_blocking(self.pty_master, False)
        self.plant.start(0.0)
        if cfg.camera and (self.has_rod or cfg.calibration_sheet):
            from ip3d.cosim.vision.camera import Camera

            stream = _SheetStream if cfg.calibration_sheet else _CameraStream
            self.renderer = stream(Camera(), self.plant, cfg.seed)
            self.renderer.warm_up()
        udp_port, camera_port = self.udp.getsockname()[1], self.cam.getsockname()[1]
        return {"udp": f"udp://127.0.0.1:{udp_port}", "camera": f"udp://127.0.0.1:{camera_port}",
                "serial": f"serial://{pty_path}?baud=115200" if pty_path else None, "pid": os.getpid()}

    def close(self) -> None:
        """Stop the plant, close the sockets and the pty."""
        self.plant.stop()
        for sock in (self.udp, self.cam):
            if sock is not None:
                sock.close()
        if self.pty_master is not None:
            os.close(self.pty_master)
            os.close(self.pty_slave)
        self.udp = self.cam = self.pty_master = self.pty_slave = None

    def cycle(self, elapsed: float) -> bool:
        """One control cycle over ``elapsed`` seconds of rig time (docs/protocol.md section
        10): receive, inputs, watchdog, drives, plant, telemetry and camera. Returns False
        when the rod has fallen (the plant is held from then on)."""
        cfg = self.config
        now = self.time + elapsed
        # fault windows count from the first ENABLE (the start of control)
        since = now - self.released_at if self.released_at is not None else -1.0
        silent = cfg.silence is not None and cfg.silence[0] <= since < cfg.silence[0] + cfg.silence[1]
        if not silent:
            self.receive(now)
        self.read_inputs(now, since)
        # watchdog: commands stopped -> drives off
        if self.enabled and (now - self.last_command) * 1e3 > self.watchdog_ms:
            self._drives_off()
            self.status |= P.STATUS_WATCHDOG
            LOG.warning(f"virtual rig: watchdog tripped at t = {now:.3f} s (no command for {self.watchdog_ms} ms)")
        if self.enabled and self.phase is RigPhase.HELD:
            self.phase = RigPhase.RELEASED
            self.released_at = now
        applied = self.applied = self.drive_voltages()
        # the plant steps over the time since the last cycle (a late cycle, e.g. one that
        # rendered a frame, is a longer step, not lost time)
        if (self.released or not self.has_rod) and elapsed > 0:
            self.plant.set_inputs(self.plant_time, {"Vx": applied[0], "Vy": applied[1]})
            self.plant.step(self.plant_time, elapsed)
            self.plant_time += elapsed
        self.time = now
        if self.has_rod:
            out = self.outputs = self.plant.get_outputs(self.plant_time)  # kept for the live view
            # the sphere's height over the joint is l cos(tilt), whichever way the rod tilts (so
            # the tilt is at least |theta|); a plant without l: theta alone
            tilt = (math.acos(max(-1.0, min(1.0, out["Z_B"] / self.rod_length))) if self.rod_length > 0
                    else abs(out["theta"]))
            if tilt > FALLEN_TILT_RAD:
                self.phase = RigPhase.FALLEN
                LOG.warning(f"virtual rig: the rod fell ({math.degrees(tilt):.0f} deg from the vertical: psi = "
                            f"{math.degrees(out['psi']):.0f}, theta = {math.degrees(out['theta']):.0f} deg) at t = "
                            f"{self.time:.3f} s; holding the plant")
                return False
        if not silent:
            if self.peer is not None:
                self._send(self.telemetry(), self.peer)
                self.telemetry_sent += 1
                self.telemetry_span[self.telemetry_sent > 1] = time.perf_counter()
            paused = cfg.camera_pause is not None and cfg.camera_pause[0] <= since < sum(cfg.camera_pause)
            if self.renderer is not None and self.camera_peer is not None and not paused:
                self.renderer.maybe_send(self.time, self.cam, self.camera_peer)
        return True

    @property
    def released(self) -> bool:
        """Whether the rod has been let go (the first ENABLE came)."""
        return self.phase is not RigPhase.HELD

    def serve(self) -> int:
        """Open, announce, run in real time until SIGTERM/SIGINT or ``duration``, close. Returns 0."""
        ready = self.open()
        if self.config.view is not None:
            from ip3d.hardware_io.view.rig_view import open_view

            try:
                self.view = open_view(self)
            except BaseException:
                self.close()
                raise
            ready["view"] = self.view.live.url
        self._announce(ready)
        stop = threading.Event()
        for number in (signal.SIGTERM, signal.SIGINT):
            signal.signal(number, lambda *_: stop.set())
        previous = self._enter_realtime()
        # as the bridge (not with --realtime-priority 0): idle CPUs that wake late would stall the rig
        wakeup_request = hold_cpu_wakeup_latency() if self.config.realtime_priority != 0 else None
        try:
            self.run(stop.is_set)
        finally:
            release_cpu_wakeup_latency(wakeup_request)
            if previous is not None:
                leave_realtime(previous)
            self.close()
            self._print_counts()
            if self.view is not None:
                from ip3d.hardware_io.view.rig_view import close_view

                close_view(self.view)
                self.view = None
        return 0

    def _enter_realtime(self):
        """The served loop into SCHED_FIFO (``realtime_priority``); returns what to give back
        (None: the normal class). An explicit priority that is not permitted is a warning
        here, not a stop: the rig is a test stand-in. SIGXCPU (the loop stopped sleeping)
        drops it back to the normal class, with a warning."""
        requested = self.config.realtime_priority
        priority = realtime_allowed(AUTO_PRIORITY if requested == "auto" else requested)
        if not priority:
            if requested not in ("auto", 0):
                LOG.warning(f"virtual rig: --realtime-priority {requested}: not permitted; the loop runs in the "
                            "normal class")
            return None
        previous = enter_realtime(priority)

        def on_cpu_limit(_number, _frame):
            leave_realtime(previous)
            LOG.warning("virtual rig: the loop ran too long in SCHED_FIFO without sleeping (RLIMIT_RTTIME); "
                        "it continues in the normal class")

        signal.signal(signal.SIGXCPU, on_cpu_limit)
        LOG.debug(f"virtual rig: loop in SCHED_FIFO at priority {priority}")
        return previous

    def _announce(self, ready: dict) -> None:
        """Say where the rig listens, and write ``--ready-file``."""
        LOG.info(f"virtual rig: protocol on {ready['udp']}" + (f" and {ready['serial']}" if ready["serial"] else "")
                 + (f", camera on {ready['camera']}" if self.renderer else ""))
        if self.config.ready_file:  # whole or not at all: a reader polls for the file and reads it at once
            from ip3d.cosim.files import atomic_write

            with atomic_write(Path(self.config.ready_file), "ready file") as partial:
                Path(partial).write_text(json.dumps(ready))

    def run(self, stopped) -> None:
        """The real-time loop of an opened rig, until ``stopped()`` is true or ``duration``
        has passed (also in a thread: it installs no signal handlers)."""
        from ip3d.hardware_io.view.rig_view import publish_cycle

        cfg = self.config
        start = time.perf_counter()
        next_tick = start
        last_wall = 0.0
        while not stopped():
            wall = time.perf_counter() - start
            if cfg.duration is not None and wall >= cfg.duration:
                break
            if wall - last_wall > STALL_S:
                self.stalls += 1
                if wall - last_wall > self.longest_stall:
                    self.longest_stall, self.longest_stall_at = wall - last_wall, last_wall
            last_wall = wall
            # the rig's clock (plant, watchdog, fault windows, telemetry) follows real time
            running = self.cycle(min(max(wall - self.time, 0.0), MAX_CLOCK_STEP_S))
            if self.view is not None:  # a copy into shared memory: never waits
                publish_cycle(self.view, self, wall)
            if not running:
                self._hold_fallen(stopped, start)
                break
            next_tick += cfg.step
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            else:
                next_tick = reschedule(next_tick, time.perf_counter())
        if self.stalls:
            LOG.warning(f"virtual rig: this process stalled {self.stalls} times for more than {STALL_S * 1e3:.0f} ms (longest "
                        f"{self.longest_stall * 1e3:.0f} ms, {self.longest_stall_at:.3f} s after the start): the "
                        "machine is not real-time")

    def _print_counts(self) -> None:
        span = self.telemetry_span[1] - self.telemetry_span[0]
        if span > 0:  # what the rig itself achieved while it had a session: not the bridge's figures
            # the camera streams to a subscriber with or without a session: its rate over its own span
            camera = self.renderer
            frames, frame_span = (camera.sent, camera.sent_span[1] - camera.sent_span[0]) if camera else (0, 0.0)
            frame_rate = (frames - 1) / frame_span if frame_span > 0 else 0.0
            LOG.info(f"virtual rig: sent {self.telemetry_sent} telemetry packets in {span:.1f} s of sessions and "
                     f"{frames} camera frames ({(self.telemetry_sent - 1) / span:.0f} and {frame_rate:.1f} per second)")
        dropped = {k: n for k, n in self.outcomes.items() if k != "applied" and n}
        if dropped:
            LOG.info(f"virtual rig: received {sum(self.outcomes.values())} frames, {self.outcomes['applied']} applied; "
                     "dropped: " + ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in sorted(dropped.items())))

    def _hold_fallen(self, stopped, start):
        """After a fall, keep receiving (a DISABLE, a new HELLO) and reporting until stopped:
        the drives stay off and the plant is held, but telemetry and camera frames go on, as
        a real rig's encoders and camera do (a new bridge run then sees the fallen rod and
        refuses to start, instead of waiting for telemetry that never comes)."""
        while not stopped():
            now = time.perf_counter() - start
            if self.config.duration is not None and now >= self.config.duration:
                return
            self.receive(now)
            self._drives_off()
            self.applied = self.drive_voltages()
            self.time += min(max(now - self.time, 0.0), MAX_CLOCK_STEP_S)  # the rig's clock, as in run()
            if self.peer is not None:
                self._send(self.telemetry(), self.peer)
            if self.renderer is not None and self.camera_peer is not None:
                self.renderer.maybe_send(self.time, self.cam, self.camera_peer)
            time.sleep(self.config.step)

    def receive(self, now: float) -> None:
        """Everything that arrived: each UDP datagram on its own, the serial line's bytes,
        camera subscriptions."""
        while True:
            try:
                data, address = self.udp.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, ConnectionRefusedError):
                break
            self.receive_datagram(data, address, now)
        if self.pty_master is not None:
            try:
                data = os.read(self.pty_master, MAX_DATAGRAM)
            except (BlockingIOError, OSError):
                data = b""
            if data:
                self.receive_serial(data, now)
        try:
            while True:
                _, address = self.cam.recvfrom(64)  # a subscription datagram: stream to its sender
                self.camera_peer = address
        except (BlockingIOError, ConnectionRefusedError):
            pass


def _peer_text(peer) -> str:
    """A peer as a person reads it: ``127.0.0.1:50123`` or ``the serial line``."""
    return f"{peer[1][0]}:{peer[1][1]}" if peer[0] == "udp" else "the serial line"


def check_plant(path: Path, parameters: dict) -> float:
    """Refuse a plant FMU without the interface the virtual rig drives (OptionError names
    what is missing): inputs Vx, Vy, outputs x, y, a V_max parameter, the parameters set;
    with a rod (output psi), also theta and the sphere's position for the camera.

    Returns the plant's drive limit, its V_max default [V] (positive and finite, or refused)."""
    from ip3d.hardware_io.options import fmu_interface

    description = fmu_interface(path, "--plant", inputs=("Vx", "Vy"), outputs=("x", "y"),
                                variables=("V_max", *parameters), what="plant FMU")
    if any(v.name == "psi" and v.causality == "output" for v in description.modelVariables):
        fmu_interface(path, "--plant", outputs=("theta", "X_B", "Y_B", "Z_B"), what="plant FMU with a rod")
    from ip3d.hardware_io.options import OptionError

    start = next(v.start for v in description.modelVariables if v.name == "V_max")
    try:
        limit = float(start)
    except (TypeError, ValueError):
        limit = math.nan
    if not (math.isfinite(limit) and 0 < limit <= MAX_VOLTAGE_LIMIT):
        raise OptionError(f"--plant {path}: its V_max default {start!r} is not a drive limit in (0, "
                          f"{MAX_VOLTAGE_LIMIT:g}] V; give --max-voltage")
    return limit


def plant_rod_length(plant) -> float:
    """The rod length [m] of a plant block: its ``l`` as set (``--set l=...``), else the FMU's
    default (``Plant.rod_length``)."""
    return float(plant.parameters.get("l", plant.variables["l"].start))


class _CameraStream:
    """Renders the sphere where the plant is, at the camera's frame rate, and sends it."""

    def __init__(self, camera, plant, seed):
        from ip3d.cosim.vision.render import Scene

        self.camera, self.plant, self.seed = camera, plant, seed
        # the plant's rod (its l, as set) puts the upright sphere at the origin (camera.py's
        # frame); a plant without a rod (Cart.fmu) only shows the calibration sheet
        self.scene = Scene(rod_length=plant_rod_length(plant)) if "l" in plant.variables else Scene()
        from ip3d.cosim.blocks import SampleHold

        # the camera's exposures, at t0 + k / frame_rate (the co-simulation's sampling rule)
        self.schedule = SampleHold(1.0 / camera.frame_rate, 0.0, "camera")
        self.number = 0  # the next frame's number: +1 per exposure, also one the rig was too late to render
        self.sent = 0  # frames rendered and sent
        self.sent_span = (0.0, 0.0)  # rig times [s] of the first and the last frame sent
        self.last_image = None  # the newest frame rendered

    def render(self, t):
        from ip3d.cosim.vision.render import render_sphere_frame

        out = self.plant.get_outputs(t)
        centre = np.array([out["X_B"], out["Y_B"], out["Z_B"] - self.scene.rod_length])
        return render_sphere_frame(self.camera, centre, self.scene, cart=(out["x"], out["y"]),
                                   rng=np.random.default_rng([self.seed, self.number]))

    def warm_up(self) -> None:
        """Render one frame before serving: the first one builds the renderer's noise bank
        (150 ms), which in the loop would be a stall of the rig."""
        self.render(0.0)

    def maybe_send(self, t, sock, peer) -> None:
        """Render and send the frame of an exposure due at ``t`` [s]. Exposures the rig was
        too late for (a stall of its loop) are not rendered late with the plant of now: their
        frame numbers are skipped, so the receiver sees the gap, as from a camera that
        dropped frames."""
        due = self.schedule.update(t, lambda exposure: exposure)
        if not due:
            return
        self.number += len(due) - 1
        image = self.last_image = self.render(t)  # kept for the live view
        for datagram in split_camera_frame(self.number, int(t * 1e6), image):
            try:
                sock.sendto(datagram, peer)
            except OSError:
                break
        self.number += 1
        self.sent += 1
        self.sent_span = (self.sent_span[0] if self.sent > 1 else t, t)


class _SheetStream(_CameraStream):
    """The calibration sheet as the rig's camera sees it, at the camera's frame rate.

    The sheet lies in the plane of the upright sphere (z = 0), its centre circle at the
    origin, its rows along x. A few noisy frames are rendered once (one takes about
    0.1 s) and sent in turn: each frame has its own sensor noise, as a real camera's.
    """

    BANK = 4

    def __init__(self, camera, plant, seed):
        super().__init__(camera, plant, seed)
        self.frames = []

    def render(self, t):
        return self.frames[self.number % len(self.frames)]

    def warm_up(self) -> None:
        from ip3d.cosim.vision.render import render_calibration_sheet

        self.frames = [render_calibration_sheet(self.camera, rng=np.random.default_rng([self.seed, k]))
                       for k in range(self.BANK)]
