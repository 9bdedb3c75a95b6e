"""``ip3d bridge``: the controller FMU in a fixed-rate real-time loop against the rig.

Every cycle (default 1 kHz): read the rig's telemetry (encoder counts -> cart position),
take the camera frames that arrived (sphere detection, calibration, tilt angles), check
the safety limits, feed the measurements to exactly the FMU the co-simulation uses, step
it, clamp its voltages at V_max and send them; every cycle is logged. See docs/bridge.md
for the behaviour on faults, and docs/protocol.md for the wire protocol.
"""
from __future__ import annotations

import collections
import enum
import gc
import logging
import math
import os
import secrets
import select
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ip3d.paths import CALIBRATION_FILE

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.camera_source import CameraSource
from ip3d.hardware_io.log import LOG_COLUMNS, CycleLog
from ip3d.hardware_io.pacing import (AUTO_PRIORITY, CPU_LATENCY_DEVICE, RT_TIME_LIMIT_S, enter_realtime, hold_cpu_wakeup_latency,
                     leave_realtime, realtime_allowed, release_cpu_wakeup_latency)
from ip3d.hardware_io.pacing import reschedule
from ip3d.hardware_io.signing import Signer, Verifier
from ip3d.hardware_io.transport import LinkError, open_link
from ip3d.hardware_io.vision_process import VisionProcess

__all__ = ["BridgeConfig", "Bridge", "BridgeState", "BridgeStop", "drive_voltage"]

LOG = logging.getLogger("ip3d.bridge")


def _reason_name(reason: int) -> str:
    try:
        return P.NackReason(reason).name
    except ValueError:
        return f"reason {reason}"


def _type_name(message_type: int) -> str:
    try:
        return P.MsgType(message_type).name
    except ValueError:
        return f"type 0x{message_type:02x}"


def _nack_text(nack, causes_suffix: str = "") -> str:
    """'REASON' and, for FAULT_ACTIVE, the fault causes it names."""
    causes = (f" ({', '.join(P.describe_faults(nack.detail))}{causes_suffix})"
              if nack.reason == P.NackReason.FAULT_ACTIVE else
              f" (the rig is in the session of {_holder(nack)})"
              if nack.reason in (P.NackReason.NO_SESSION, P.NackReason.SESSION_BUSY) and nack.detail else "")
    return f"{_reason_name(nack.reason)}{causes}"


def _holder(nack) -> str:
    """Who holds the rig, as a NACK SESSION_BUSY or NO_SESSION names it (its detail)."""
    return f"the peer at UDP port {nack.detail}" if nack.detail else "another peer"


class BridgeStop(Exception):
    """The loop stops: ``reason`` says why (a limit, a fault, the end of the run)."""

    def __init__(self, reason: str, ok: bool = False):
        self.reason, self.ok = reason, ok
        super().__init__(reason)


@dataclass
class BridgeConfig:
    """Settings of a bridge run; the limits are [assumptions] documented in docs/bridge.md."""

    fmu: Path | None
    rig: str
    camera: str | None
    calibration: Path | None = CALIBRATION_FILE  # where ip3d calibrate writes it
    duration: float | None = None
    log: Path | None = None
    rate: float = 1000.0
    # the clamp [V]; None: the controller FMU's V_max default (Plant.drive_limit), in open
    # loop the built Rig FMU's; a number is an explicit experiment choice
    v_max: float | None = None
    tilt_limit_deg: float = 20.0
    travel_limit_m: float = 0.25
    start_tilt_deg: float = 5.0
    start_travel_m: float = 0.08
    camera_timeout_s: float = 0.06
    telemetry_timeout_s: float = 0.1
    watchdog_ms: int = 50
    # the rod, joint to sphere centre [m], for the tilt angles; None: the built Rig FMU's l
    # (Plant.rod_length); a number states the rig's own rod
    rod_length: float | None = None
    camera_position: tuple | None = None
    voltage_steps: list = field(default_factory=list)  # (time, vx, vy): open loop, no controller
    # SCHED_FIFO priority of the loop while the drives are enabled (1..99, refused if not permitted);
    # "auto": pacing.AUTO_PRIORITY if permitted (root, CAP_SYS_NICE or an rtprio limit), else the
    # normal class, said at the start; either way the CPUs' wake-up latency is held at 0 where
    # permitted (pacing.hold_cpu_wakeup_latency); 0: the normal class and no latency request
    realtime_priority: int | str = "auto"
    vision: str = "loop"  # "loop": camera and detection in the loop; "process": beside it (docs/bridge.md)
    parameters: dict = field(default_factory=dict)  # controller FMU parameters
    # the rig's pre-shared key (ip3d rig-key): every frame signed and checked (docs/protocol.md 17); None: no key
    key_file: Path | None = None

    def key(self) -> bytes | None:
        """The key of ``key_file`` (None without one); OptionError names --key-file."""
        from ip3d.hardware_io.options import OptionError
        from ip3d.hardware_io.signing import KeyFileError, read_key_file

        try:
            return read_key_file(self.key_file) if self.key_file is not None else None
        except KeyFileError as error:
            raise OptionError(f"--key-file {error}") from None
    view: str | None = None  # [HOST:]PORT of the live view in the browser (ip3d.hardware_io.view); None: none

    def check(self) -> None:
        """Refuse what the run cannot use, before anything is opened (OptionError names
        the option): numbers out of range or not finite, a bad rig URL or camera source,
        a controller FMU without the controller's interface, a bad calibration file."""
        from ip3d.hardware_io.options import OptionError, fmu_interface, require_number, require_realtime_priority
        from ip3d.hardware_io.transport import parse_url

        for name in ("v_max", "rod_length"):  # None: the models' value, taken below
            if getattr(self, name) is not None:
                require_number(name, getattr(self, name), 0, low_open=True)
        for name in ("rate", "tilt_limit_deg", "travel_limit_m", "start_tilt_deg", "start_travel_m",
                     "camera_timeout_s", "telemetry_timeout_s"):
            require_number(name, getattr(self, name), 0, low_open=True)
        require_number("watchdog_ms", self.watchdog_ms, 1, 65535, integer=True)  # a u16 on the wire; 0 is no watchdog
        if 1e3 / self.rate >= self.watchdog_ms:
            raise OptionError(f"--rate {self.rate:g} sends a command every {1e3 / self.rate:g} ms: the rig's watchdog "
                              f"(--watchdog-ms {self.watchdog_ms}) would stop every run")
        require_realtime_priority("realtime_priority", self.realtime_priority)
        if self.duration is not None:
            require_number("duration", self.duration, 0, low_open=True)
        if self.view is not None:
            from ip3d.hardware_io.view import parse_address

            parse_address(self.view)
        if self.vision not in ("loop", "process"):
            raise OptionError(f"--vision must be loop or process, got {self.vision!r}")
        if self.camera_position is not None:
            if len(self.camera_position) != 3 or not all(math.isfinite(v) for v in self.camera_position):
                raise OptionError(f"--camera-position is X,Y,H in metres (finite), got {self.camera_position!r}")
        for name, value in self.parameters.items():
            if not math.isfinite(value):
                raise OptionError(f"--set {name}={value!r}: the value must be finite")
        if "V_max" in self.parameters:  # one source: the loop's clamp sets the FMU's V_max too
            raise OptionError("--set V_max: the controller's limit is --v-max")
        if self.v_max is None and self.voltage_steps:  # open loop: the models' limit, the Rig FMU's V_max
            self.v_max = _model_default("V_max", "--v-max", "drive limit")
        for t, vx, vy in self.voltage_steps:
            if not (math.isfinite(t) and t >= 0 and math.isfinite(vx) and math.isfinite(vy)):
                raise OptionError(f"--voltage-steps {t:g}:{vx:g}:{vy:g}: the time must be >= 0 and every value "
                                  "finite")
            if self.v_max is not None and max(abs(vx), abs(vy)) > self.v_max:
                raise OptionError(f"--voltage-steps {t:g}:{vx:g}:{vy:g}: beyond --v-max {self.v_max:g} V")
        if self.voltage_steps and (self.fmu is not None or self.camera is not None):
            raise OptionError("--voltage-steps (open loop) takes neither --fmu nor --camera")
        if not self.voltage_steps and (self.fmu is None or self.camera is None):
            raise OptionError("give --fmu and --camera (closed loop), or --voltage-steps (open loop)")
        try:
            parse_url(self.rig)
        except LinkError as error:
            raise OptionError(f"--rig {error}") from None
        if self.camera is not None:
            check_camera_source(self.camera)
            description = fmu_interface(self.fmu, "--fmu", inputs=CONTROLLER_INPUTS, outputs=CONTROLLER_OUTPUTS,
                                        variables=tuple(self.parameters), what="controller FMU")
            if self.v_max is None:
                self.v_max = _drive_limit(description, self.fmu)
            if self.rod_length is None:  # the controller FMU has no rod: the plant model's
                self.rod_length = _model_default("l", "--rod-length", "rod length")
            _load_calibration(self.calibration)
        self.key()


def _drive_limit(description, fmu) -> float:
    """The controller FMU's V_max default [V] (OptionError unless positive and finite)."""
    return _start_value(description, fmu, "V_max", "--v-max")


def _start_value(description, fmu, name: str, option: str) -> float:
    """The FMU's default of parameter ``name`` (OptionError unless positive and finite,
    naming ``option``, the setting to give instead)."""
    from ip3d.hardware_io.options import OptionError

    start = next((v.start for v in description.modelVariables if v.name == name), None)
    try:
        value = float(start)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise OptionError(f"{fmu}: no positive {name} default ({start!r}); give {option}")
    return value


def _model_default(name: str, option: str, what: str) -> float:
    """The models' value of the Rig's parameter ``name`` (``l``, ``V_max``), from the built
    Rig FMU: the default of a setting the run needs but no FMU it runs carries."""
    from ip3d.fmus.build import FMU_DIR

    from ip3d.hardware_io.options import OptionError, fmu_interface

    rig_fmu = FMU_DIR / "Rig.fmu"
    if not rig_fmu.is_file():
        raise OptionError(f"{option}: no {rig_fmu} to take the models' {what} from: give {option} "
                          "(or ip3d build Rig)")
    return _start_value(fmu_interface(rig_fmu, f"{option} (default)", variables=(name,), what="Rig FMU"),
                        rig_fmu, name, option)


# the controller FMU's interface the loop feeds and reads (the co-simulation's controllers)
CONTROLLER_INPUTS = ("psi_m", "x_m", "theta_m", "y_m", "x_ref", "y_ref")
CONTROLLER_OUTPUTS = ("Vx", "Vy", "psi_hat", "theta_hat", "x_hat", "y_hat")
SETPOINT = (0.0, 0.0)  # [m] x_ref, y_ref given to the controller: the table's centre


def _load_calibration(path):
    """The camera calibration (OptionError naming the file and what is wrong)."""
    from ip3d.cosim.vision.calibration import Calibration, CalibrationError

    from ip3d.hardware_io.options import OptionError

    if path is None:
        raise OptionError("--calibration: a calibration file is needed with --camera (run ip3d calibrate IMAGE)")
    try:
        return Calibration.from_json(path)
    except (CalibrationError, ValueError, TypeError, KeyError) as error:
        raise OptionError(f"--calibration {error}") from None


def check_camera_source(source: str) -> None:
    """Refuse a camera source that cannot be one (OptionError); devices are tried at open."""
    from ip3d.hardware_io.options import OptionError

    try:
        CameraSource.check(source)
    except LinkError as error:
        raise OptionError(f"--camera {error}") from None


def drive_voltage(name: str, value: float, limit: float, t: float) -> float:
    """A voltage for the drives [V]: ``value`` clamped to +-``limit``.

    Raises
    ------
    BridgeStop
        ``value`` is NaN or infinite: nothing is sent, the motors stop (a clamp alone would
        turn NaN into +limit: ``max(-v, min(v, nan))`` is ``v``).
    """
    if not math.isfinite(value):
        raise BridgeStop(f"the command {name} = {value} at t = {t:.3f} s is not finite: not sent")
    return min(limit, max(-limit, value))


# ---- the timeouts and limits of a run, and why each value ----
HELLO_ATTEMPTS = 10  # HELLOs sent before giving up: rides out lost datagrams and a rig still starting (3 s in all)
HELLO_REPLY_TIMEOUT_S = 0.3  # [s] for the reply to one HELLO: a rig answers within a cycle (1 ms); the rest is
#                              room for a loaded PC, and short enough that a lost HELLO costs little
HANDSHAKE_POLL_S = 0.02  # [s] receive timeout while waiting for HELLO_REPLY: nothing else to do meanwhile
START_TIMEOUT_S = 3.0  # [s] for the first telemetry and (closed loop) the first frame showing the sphere:
#                        telemetry comes every 1 ms and frames every 8 ms; the rest covers a camera stream that
#                        starts on subscription and a first frame read from a file or a device
WAIT_POLL_S = 0.002  # [s] receive timeout while waiting for the start or for ENABLE: short, the camera's
#                       frames are taken in between
ENABLE_TIMEOUT_S = 0.5  # [s] for the telemetry to show the drives enabled: the next telemetry (1 ms) does; the
#                         rest is room for lost packets. The drives are at 0 V until the loop's first command
DEADLINE_MISS_FACTOR = 1.5  # a cycle longer than this many periods is a deadline miss (half a period late)
MIN_CONTROLLER_STEP = 0.1  # [periods] the controller's step when a cycle ran past the next deadline (> 0:
#                            an FMU refuses a zero step)
SAFE_STOP_REPEATS = 3  # 0 V and DISABLE are sent this often: a packet may be lost; the watchdog is the backstop
SAFE_STOP_CONFIRM_S = 0.5  # [s] for a telemetry showing the drives disabled after the DISABLE: the next one (1 ms)
#                            does; the rest is room for a loaded PC. Without it the bridge does not claim 0 V
SAFE_STOP_RESEND_S = 0.02  # [s] DISABLE is sent again this often while no telemetry confirms it
VISION_COST_START_S = 3e-4  # [s] a measurement's cost until the run has measured some (a typical 800x600 frame)
VISION_COST_WINDOW = 32  # measurements whose median is the cost: one that was preempted does not count
VISION_SLACK_MARGIN_S = 1e-4  # [s] kept free before a deadline when a frame is measured in the slack


class BridgeState(enum.Enum):
    """Where a run is; :meth:`Bridge.run` goes through them in this order, or stops."""

    IDLE = "idle"              # nothing opened
    CONNECTED = "connected"    # the link (and the camera) open, no session: HELLOs are sent
    SESSION = "session"        # the rig answered HELLO: waiting for telemetry and (closed loop) the sphere
    ENABLED = "enabled"        # ENABLE sent: from here on every way out sends 0 V and DISABLE
    RUNNING = "running"        # the fixed-rate loop
    STOPPED = "stopped"        # everything closed (and 0 V and DISABLE sent, if it was enabled)


class Bridge:
    """One run of the bridge (see the module docstring): :meth:`run` connects, shakes hands,
    waits for the start, enables the drives, runs the loop and stops (:class:`BridgeState`)."""

    def __init__(self, config: BridgeConfig, echo=None):
        """``echo``: a callable taking each message line instead of the ``ip3d.bridge`` logger."""
        self.config = config
        self._echo = echo
        self.view = None  # the live view's channel (ip3d.hardware_io.view.ViewChannel) with --view
        self.state = BridgeState.IDLE
        self.clock = time.perf_counter  # [s]; the same clock as the vision process's times
        self.start = 0.0  # clock() at the start of run(): every time of the run counts from it
        self.link = None  # the link to the rig (transport.open_link)
        self.camera = None  # CameraSource (vision in the loop), VisionProcess (beside it), None (open loop)
        self.calibration = None  # with the vision in the loop: the camera calibration ...
        self.detector = None  # ... and the sphere detector
        self.controller_block = None  # the controller FMU (ip3d.cosim.blocks.FmuBlock) once started
        self.stop_requested = None  # the name of the signal that asked to stop
        self._previous_handlers: dict = {}  # the signal handlers before the run's own
        self._previous_scheduling = None  # what pacing.enter_realtime changed, to give back at the stop
        self.realtime = 0  # the SCHED_FIFO priority the loop takes when the drives are enabled (0: none)
        self._wakeup_request = None  # the open PM QoS request of the CPUs' wake-up latency while enabled
        self.seq = 0
        self.signer = None  # signs every frame sent when the run has a key (signing.Signer)
        self.verifier = Verifier(None)  # checks every frame received (with run()'s key; without one: refuses signed ones)
        self.auth_problem = None  # why a frame of the rig failed authentication during the handshake
        self.tracker = P.SequenceTracker()
        self.nonce = None  # of the HELLO sent last
        self.reply = None
        self.telemetry = None
        self.telemetry_time = -1e9
        self.telemetry_seq = -1  # the frame sequence number of that telemetry (tells lost packets)
        self.measurement = None  # (psi, theta, arrival time)
        self.fresh = False  # a measurement not yet used by a command
        self.periods: list[float] = []
        self.latencies: list[float] = []
        self.misses = 0
        self.loop_start = 0.0  # [s] from the start of run(), when the control loop began
        self.controller_time = 0.0  # [s] the controller FMU's time: how far it has stepped
        self.nacks: dict = {}  # (reason, rejected type) -> count
        self.enable_refused = None
        self.busy = None  # the NACK SESSION_BUSY of our last HELLO: another peer's session is live
        self.session_lost = None  # a NACK NO_SESSION of one of our commands: the rig no longer takes them
        self.disable_seq = None  # the seq of the first DISABLE of the stop (what confirming telemetry includes)
        self.confirmed_off = False  # a telemetry after that DISABLE showed the drives disabled
        self.unmeasured = None  # (image, arrival [s from the start]): the newest frame not yet measured
        self.frames_skipped = 0  # frames a newer one replaced before they were measured
        self.vision_cost = VISION_COST_START_S  # [s] a measurement's cost, learnt as the run goes
        self._vision_costs = collections.deque(maxlen=VISION_COST_WINDOW)  # [s] the last measurements' costs
        self.frames_in_slack = self.frames_in_cycle = 0  # frames measured while waiting, in a cycle

    @property
    def state(self) -> BridgeState:
        return self._state

    @state.setter
    def state(self, state: BridgeState) -> None:
        self._state = state
        if self.view is not None:
            self.view.set_state(state.value)

    def echo(self, line: str, level: int = logging.INFO) -> None:
        """Say ``line`` (to ``echo`` if one was given, else to the ``ip3d.bridge`` logger)."""
        if self.view is not None:
            self.view.say(line)
        if self._echo is not None:
            self._echo(line)
        else:
            LOG.log(level, line)

    # ---- link ----
    def send(self, message) -> None:
        self.link.send(P.encode(message, self.seq, signer=self.signer))
        self.seq = (self.seq + 1) & 0xFFFF

    def receive(self, timeout: float, now: float) -> None:
        for frame in self.link.receive(timeout):
            message = frame.message
            problem = self.verifier.check(frame.signature)
            if problem is not None:  # dropped, counted (docs/protocol.md 17); explained if no session comes
                if self.reply is None:
                    self.auth_problem = problem
                continue
            if self.reply is None:  # until the reply to our HELLO, everything else is stale
                if isinstance(message, P.HelloReply) and message.nonce == self.nonce:
                    self._connected(message, frame.seq)
                elif isinstance(message, P.Nack) and message.rejected_type == P.MsgType.HELLO:
                    self._refused(message)
                    self.busy = message if message.reason == P.NackReason.SESSION_BUSY else None
                    if message.reason == P.NackReason.AUTH_FAILED:
                        self.auth_problem = {P.AUTH_UNSIGNED: "rig_keyed", P.AUTH_UNEXPECTED: "rig_unkeyed",
                                             P.AUTH_OLD: "rig_old", P.AUTH_BAD_TAG: "rig_tag"}.get(message.detail)
                    if message.reason == P.NackReason.VERSION_MISMATCH:  # final (docs/protocol.md 6.1)
                        raise BridgeStop(f"the rig speaks protocol versions {message.detail & 0xFF}.."
                                         f"{message.detail >> 8}, this bridge {P.PROTOCOL_VERSION}")
                continue
            if not self.tracker.update(frame.seq).accepted:  # older than what we have: dropped
                continue
            if isinstance(message, P.Telemetry):
                self.telemetry = message
                self.telemetry_time = now
                self.telemetry_seq = frame.seq
                if (self.disable_seq is not None and not message.status & P.STATUS_ENABLED
                        and (message.last_seq - self.disable_seq) & 0xFFFF < 0x8000):
                    self.confirmed_off = True
            elif isinstance(message, P.Nack):
                if message.reason == P.NackReason.NO_SESSION and message.rejected_type != P.MsgType.DISABLE:
                    self.session_lost = message
                self._refused(message)

    def _connected(self, reply, seq: int) -> None:
        """The HELLO_REPLY: refuse limits the run cannot use, take its seq as the baseline."""
        bad = [name for name in ("counts_per_m_x", "counts_per_m_y")
               if not (math.isfinite(getattr(reply, name)) and getattr(reply, name) != 0)]
        if not (math.isfinite(reply.max_voltage) and reply.max_voltage > 0):
            bad.append("max_voltage")
        if bad:
            raise BridgeStop("the rig's HELLO_REPLY is unusable: " + ", ".join(
                f"{name} = {getattr(reply, name)}" for name in bad))
        if not reply.watchdog_min_ms <= self.config.watchdog_ms <= reply.watchdog_max_ms:
            raise BridgeStop(f"--watchdog-ms {self.config.watchdog_ms} is outside the rig's range "
                             f"{reply.watchdog_min_ms}..{reply.watchdog_max_ms} ms")
        self.reply = reply
        self.state = BridgeState.SESSION
        self.tracker.reset()
        self.tracker.update(seq)

    def _refused(self, nack) -> None:
        """A NACK: said once per (reason, command), counted; a refused ENABLE is kept."""
        if nack.rejected_type == P.MsgType.ENABLE:
            self.enable_refused = nack
        key = (nack.reason, nack.rejected_type)
        self.nacks[key] = self.nacks.get(key, 0) + 1
        if self.nacks[key] == 1:
            self.echo(f"bridge: the rig refused {_type_name(nack.rejected_type)}: {_nack_text(nack)}", logging.WARNING)

    def position(self):
        t = self.telemetry
        return t.counts_x / self.reply.counts_per_m_x, t.counts_y / self.reply.counts_per_m_y

    # ---- measurement ----
    def take_frames(self, now: float) -> None:
        """The sphere sightings since the last cycle -> the tilt angles (``self.measurement``).

        In the loop (``--vision loop``), the newest frame not yet measured is measured now;
        :meth:`wait` measures most frames in the slack before a cycle instead."""
        if isinstance(self.camera, VisionProcess):
            try:
                sightings = self.camera.poll()
            except LinkError as error:
                raise BridgeStop(f"camera: {error}") from None
            for sighting in sightings:
                if sighting.found:
                    self._measure(sighting.X, sighting.Y, sighting.arrival - self.start)
            return
        self._receive_frames()
        if self.unmeasured is not None:
            self._measure_frame()
            self.frames_in_cycle += 1

    def _receive_frames(self) -> None:
        """The frames that arrived: the newest waits to be measured; an older one still
        waiting is dropped (counted), a late frame is worth less than a fresh one."""
        for _number, image in self.camera.poll(self.clock() - self.start):
            if self.unmeasured is not None:
                self.frames_skipped += 1
            self.unmeasured = (image, self.clock() - self.start)

    def _measure_frame(self) -> None:
        """Detect the sphere in the waiting frame, map it, and take the angles."""
        image, arrival = self.unmeasured
        self.unmeasured = None
        began = self.clock()
        searched = self.detector.last  # the tracking window's centre (None: a full search)
        found = self.detector.detect(image)
        if self.view is not None and self.view.wants_frame(arrival):
            from ip3d.hardware_io.view.bridge_view import search_window

            self.view.offer_frame(arrival, image, found.found, found.u, found.v, search_window(self.detector, searched))
        if found.found:
            X, Y = self.calibration.to_world(found.u, found.v)
            self._measure(float(X), float(Y), arrival)
        # what a measurement costs, for wait(): the median of the last VISION_COST_WINDOW
        self._vision_costs.append(self.clock() - began)
        self.vision_cost = sorted(self._vision_costs)[len(self._vision_costs) // 2]

    def wait(self, deadline: float) -> None:
        """Sleep until ``deadline`` (a ``clock()`` value). With a UDP camera in the loop, the
        frames' datagrams are received while waiting, and a complete frame is measured at
        once if that fits before the deadline: the cycles stay short and the command that
        follows uses the frame (sensor-to-command latency)."""
        socket = getattr(self.camera, "socket", None) if isinstance(self.camera, CameraSource) else None
        while True:
            remaining = deadline - self.clock()
            if remaining <= 0:
                return
            if socket is None:
                time.sleep(remaining)
                return
            readable, _, _ = select.select([socket], [], [], remaining)
            if readable:
                self._receive_frames()
                if self.unmeasured is not None and deadline - self.clock() > 2 * self.vision_cost + VISION_SLACK_MARGIN_S:
                    self._measure_frame()
                    self.frames_in_slack += 1

    def _measure(self, X: float, Y: float, seen: float) -> None:
        from ip3d.cosim.vision.angles import tilt_angles

        if self.telemetry is None:
            return
        x, y = self.position()
        tilt = tilt_angles(X, Y, x, y, self.config.rod_length, self.config.camera_position)
        if tilt.ok:
            self.measurement = (tilt.psi, tilt.theta, seen)
            self.fresh = True

    # ---- the run: connect, handshake, wait for the start, enable, loop, stop ----
    def run(self) -> int:
        """The run: checks, connects, controls until a stop; returns 0 (a requested stop) or 1.

        Raises
        ------
        OptionError
            A config value or file the run cannot use (before anything is opened).
        """
        from ip3d.hardware_io.options import OptionError

        cfg = self.config
        cfg.check()
        key = cfg.key()
        self.signer = Signer(key) if key is not None else None
        self.verifier = Verifier(key)
        self.start = self.clock()
        live = None
        if cfg.view is not None:  # before the log and the link: a port in use is refused before either
            from ip3d.hardware_io.view.bridge_view import open_view

            live = open_view(self, SETPOINT, _load_calibration(cfg.calibration) if cfg.camera is not None else None)
        try:
            try:  # before the link: a log that cannot be written is refused before connecting
                log = CycleLog(cfg.log, LOG_COLUMNS) if cfg.log else None
            except OSError as error:
                raise OptionError(f"--log {cfg.log}: cannot write it ({error.strerror or error})") from None
            try:
                return self._run(log)
            finally:
                if log is not None:
                    if log.close():
                        self.echo(f"bridge: log written: {cfg.log} ({log.rows} rows)")
                    else:  # nothing to replace an earlier log of that name with
                        self.echo(f"bridge: no cycle ran, no log written ({cfg.log} left as it was)")
        finally:
            if live is not None:
                self.view = None
                live.close()

    def _run(self, log) -> int:
        """The steps after the checks; every way out after :meth:`connect` goes through :meth:`stop`."""
        self._plan_realtime()
        self.connect()
        reason, ok = "", False
        enabled = False  # whether the drives may have been enabled by this run (ENABLE sent)
        try:
            self._catch_stop_signals()
            self.handshake()
            controller = self.wait_for_start()
            self.enable()
            self.loop(controller, log)
        except BridgeStop as stop:
            reason, ok = stop.reason, stop.ok
        except LinkError as error:
            reason = f"link to the rig failed: {error}"
        except Exception as error:  # the controller FMU or anything else: stop safely, say what
            reason = f"{type(error).__name__}: {error}"
        finally:
            enabled = self.state in (BridgeState.ENABLED, BridgeState.RUNNING)
            self.stop()
        if self.view is not None:
            self.view.set_state(self.state.value, reason, ok)
        confirmed = self._drives_text(enabled)
        self.echo(f"bridge: stopped: {reason}; {confirmed}",
                  logging.INFO if ok and (self.confirmed_off or not enabled) else logging.WARNING)
        self._print_link_counts()
        self._print_timing()
        return 0 if ok else 1

    def _plan_realtime(self) -> None:
        """``--realtime-priority``: the SCHED_FIFO priority the loop will run at (``realtime``),
        tried now so that a refusal stops the run before anything is opened; the loop enters
        it at :meth:`enable` and leaves it at :meth:`stop`."""
        requested = self.config.realtime_priority
        if requested == "auto":
            self.realtime = realtime_allowed(AUTO_PRIORITY)
            if self.realtime:
                self.echo(f"bridge: control loop in SCHED_FIFO at priority {self.realtime} (auto)")
            else:
                self.echo("bridge: control loop in the normal scheduling class: SCHED_FIFO is not permitted "
                          "here (root, CAP_SYS_NICE or an rtprio limit; see docs/bridge.md), so cycles will be "
                          "late while other processes keep the CPU busy")
            return
        if requested and realtime_allowed(requested) != requested:
            raise BridgeStop(f"--realtime-priority {requested}: not permitted (needs root or "
                             "CAP_SYS_NICE, or an rtprio limit: ulimit -r)")
        self.realtime = requested
        if requested:
            self.echo(f"bridge: control loop in SCHED_FIFO at priority {requested}")

    def connect(self) -> None:
        """Open the link to the rig and the camera (state CONNECTED); on a failure close what
        was opened and give the scheduling class back."""
        cfg = self.config
        try:
            self.link = open_link(cfg.rig)
            if cfg.camera and cfg.vision == "process":
                idle = not self.realtime
                self.echo("bridge: starting the vision process" + (
                    " (idle class: it needs an otherwise idle machine)" if idle else " (normal class)"))
                self.camera = VisionProcess(cfg.camera, cfg.calibration, idle=idle)
            elif cfg.camera:
                from ip3d.cosim.vision.detect import SphereDetector

                self.calibration = _load_calibration(cfg.calibration)
                self.detector = SphereDetector()
                self.camera = CameraSource(cfg.camera)
        except BaseException:
            if self.link is not None:
                self.link.close()
            self._restore_scheduling()
            self.state = BridgeState.STOPPED
            raise
        self.state = BridgeState.CONNECTED

    def _catch_stop_signals(self) -> None:
        """SIGINT and SIGTERM ask the loop to stop (``stop_requested``); SIGXCPU (the loop in
        SCHED_FIFO stopped sleeping, RLIMIT_RTTIME) stops it where it is; :meth:`stop` puts
        the previous handlers back."""
        def on_signal(number, _frame):
            self.stop_requested = signal.Signals(number).name

        def on_cpu_limit(_number, _frame):
            raise BridgeStop(f"the control loop ran {RT_TIME_LIMIT_S * 1e3:.0f} ms in SCHED_FIFO without "
                             "sleeping (RLIMIT_RTTIME): a loop that does not sleep would keep a core from "
                             "everything else")

        for number, handler in ((signal.SIGINT, on_signal), (signal.SIGTERM, on_signal),
                                (signal.SIGXCPU, on_cpu_limit)):
            self._previous_handlers[number] = signal.getsignal(number)
            signal.signal(number, handler)

    def handshake(self) -> None:
        """HELLO until the rig answers (state SESSION), at most :data:`HELLO_ATTEMPTS` times."""
        clock = self.clock
        for attempt in range(HELLO_ATTEMPTS):
            self.nonce = secrets.randbits(32)  # random (docs/protocol.md 6.1): an old reply cannot answer it
            self.send(P.Hello(nonce=self.nonce))
            deadline = clock() + HELLO_REPLY_TIMEOUT_S
            while clock() < deadline and self.reply is None:
                self.receive(HANDSHAKE_POLL_S, clock() - self.start)
            if self.reply is not None:
                if self.reply.version != P.PROTOCOL_VERSION:
                    raise BridgeStop(f"the rig speaks protocol version {self.reply.version}, this bridge "
                                     f"{P.PROTOCOL_VERSION}")
                self.echo(f"bridge: connected to '{self.reply.firmware_id}' (protocol {self.reply.version}, "
                          f"{self.reply.counts_per_m_x:g} counts/m, max {self.reply.max_voltage:g} V)"
                          + (", frames signed" if self.signer is not None else ""))
                return
            if self.auth_problem is not None:  # a key mismatch does not go away with another HELLO
                raise BridgeStop(self._auth_text())
        if self.busy is not None:
            raise BridgeStop(f"the rig at {self.config.rig} is in the session of another peer ({_holder(self.busy)}) "
                             "whose commands keep arriving: it takes a new session once that peer has been silent "
                             f"for its watchdog ({HELLO_ATTEMPTS} HELLO refused with SESSION_BUSY)")
        raise BridgeStop(f"no answer from the rig at {self.config.rig} ({HELLO_ATTEMPTS} HELLO sent)")

    def _auth_text(self) -> str:
        """Why the handshake failed authentication (docs/protocol.md 17), as the frames showed it."""
        key = f"--key-file {self.config.key_file}"
        return {
            "tag": f"key mismatch: the rig's frames do not verify with {key} (the rig has another key)",
            "rig_tag": f"key mismatch: the rig refused this bridge's HELLO, signed with {key} (the rig has another key)",
            "old": "the rig's frames carry timestamps not newer than ones taken before (replayed frames?)",
            "unsigned": f"the rig does not sign its frames: it has no key, but {key} was given "
                        "(start the rig with the same key file)",
            "rig_unkeyed": f"the rig has no key and refused this bridge's signed HELLO ({key} given; start the rig "
                           "with the same key file)",
            "unexpected": "the rig signs its frames and this bridge has no key: give --key-file with the rig's key",
            "rig_keyed": "the rig refused this bridge's unsigned HELLO: the rig has a key; give --key-file with it",
            "rig_old": "the rig refused this bridge's HELLO as replayed: its newest timestamp is ahead of this PC's "
                       "clock (another PC's clock runs ahead; docs/protocol.md section 17)",
        }[self.auth_problem]

    def wait_for_start(self):
        """Telemetry and (closed loop) a first measurement of the rod within
        :data:`START_TIMEOUT_S`, inside the start limits; returns the controller's step
        function (None: open loop)."""
        cfg, clock = self.config, self.clock
        deadline = clock() + START_TIMEOUT_S
        while clock() < deadline and (self.telemetry is None or (self.camera is not None and self.measurement is None)):
            self.receive(WAIT_POLL_S, clock() - self.start)
            if self.camera is not None:
                self.take_frames(clock() - self.start)
            if self.view is not None and self.view.stop_asked():
                self.stop_requested = "the view's Stop button"
            if self.stop_requested:
                raise BridgeStop(f"stopped by {self.stop_requested} before the start", ok=True)
        if self.telemetry is None:
            raise BridgeStop(f"no telemetry from the rig within {START_TIMEOUT_S:g} s")
        if self.camera is None:
            return None
        if self.measurement is None:
            raise BridgeStop(f"no camera frame with the sphere within {START_TIMEOUT_S:g} s (check --camera and the "
                             "lighting)")
        x, y = self.position()
        psi, theta, _ = self.measurement
        if max(abs(psi), abs(theta)) > math.radians(cfg.start_tilt_deg) or max(abs(x), abs(y)) > cfg.start_travel_m:
            raise BridgeStop(f"not starting: the rod is at psi = {math.degrees(psi):.1f}, theta = "
                             f"{math.degrees(theta):.1f} deg and the cart at ({x * 100:.1f}, {y * 100:.1f}) cm; "
                             f"start within {cfg.start_tilt_deg:g} deg and {cfg.start_travel_m * 100:g} cm"
                             + (f". A rod standing upright that is measured tilted: the usual cause is a camera "
                                f"calibration made with another camera or another camera pose ({cfg.calibration}); "
                                "calibrate again with the camera where it is (ip3d calibrate --camera ...)"
                                if max(abs(psi), abs(theta)) > math.radians(cfg.start_tilt_deg) else ""))
        return self._controller(psi, x, theta, y)

    def enable(self) -> None:
        """ENABLE (state ENABLED), then wait for the telemetry to show the drives enabled (or a NACK)."""
        self.state = BridgeState.ENABLED  # from here on, every way out sends 0 V and DISABLE
        _steady_state()  # before ENABLE: its full collection takes tens of milliseconds
        if self.realtime:  # after the start-up work: RLIMIT_RTTIME counts CPU time without sleeping
            self._previous_scheduling = enter_realtime(self.realtime)
        if self.config.realtime_priority != 0:  # with the real-time class goes the latency request
            self._wakeup_request = hold_cpu_wakeup_latency()
            self.echo(f"bridge: CPU wake-up latency held at 0 ({CPU_LATENCY_DEVICE})" if self._wakeup_request is not None
                      else f"bridge: {CPU_LATENCY_DEVICE} is not writable here: idle CPUs may wake the loop late "
                           "(docs/bridge.md, Timing)", logging.DEBUG)
        self.enable_refused = None
        self.send(P.Enable(watchdog_ms=self.config.watchdog_ms))
        deadline = self.clock() + ENABLE_TIMEOUT_S
        while self.clock() < deadline:
            self.receive(WAIT_POLL_S, self.clock() - self.start)
            if self.enable_refused is not None:
                raise BridgeStop(f"the rig refused ENABLE: {_nack_text(self.enable_refused, ' still present')}")
            if self.telemetry is not None and self.telemetry.status & P.STATUS_ENABLED:
                return
        raise BridgeStop(f"the rig did not enable its drives within {ENABLE_TIMEOUT_S:g} s of ENABLE")

    def loop(self, controller, log) -> None:
        """The fixed-rate loop (state RUNNING) until a :class:`BridgeStop`: the end of the run,
        a signal, a limit or a fault. ``controller``: the step function of :meth:`_controller`,
        None for the open-loop voltage steps."""
        cfg, clock, start = self.config, self.clock, self.start
        dt = 1.0 / cfg.rate
        t0 = clock()  # the loop's start; every time below is measured from ``start``
        t_loop = self.loop_start = t0 - start
        next_deadline = t0 + dt
        last = t0
        cycle = 0
        self.state = BridgeState.RUNNING
        self.echo(f"bridge: running at {cfg.rate:g} Hz" + (f" for {cfg.duration:g} s" if cfg.duration else ""))
        while True:
            now = clock()
            t = now - start
            if cfg.duration is not None and t - t_loop >= cfg.duration:
                raise BridgeStop(f"end of the run ({cfg.duration:g} s)", ok=True)
            if self.stop_requested:
                raise BridgeStop(f"stopped by {self.stop_requested}", ok=True)
            self.receive(0.0, t)
            if self.camera is not None:
                self.take_frames(t)
            self._check(t)
            x, y = self.position()
            vx, vy, (psi, theta, seen), estimates = self._command(controller, t, x, y, next_deadline - t0, dt)
            vx, vy = (drive_voltage(name, v, cfg.v_max, t) for name, v in (("Vx", vx), ("Vy", vy)))
            self.send(P.SetVoltages(vx, vy))
            latency = math.nan
            if controller is not None and self.fresh:  # frame received -> its command sent
                latency = clock() - start - seen
                self.fresh = False
            period = now - last
            last = now
            miss = self._count_cycle(cycle, period, latency, dt)
            if log is not None or self.view is not None:
                tel = self.telemetry
                row = [t, cycle, period, miss, psi, theta, x, y, float(controller is not None),
                       t - seen if controller is not None else math.nan, *estimates, vx, vy,
                       tel.voltage_x, tel.voltage_y, tel.status, tel.faults, latency, tel.time_us * 1e-6,
                       self.telemetry_seq]
                if log is not None:
                    log.write(row)
                if self.view is not None and self.view.publish(row):  # never waits (a copy into memory)
                    self.stop_requested = "the view's Stop button"
            cycle += 1
            next_deadline += dt
            if next_deadline > clock():
                self.wait(next_deadline)
            else:
                next_deadline = reschedule(next_deadline, clock())

    def _command(self, controller, t: float, x: float, y: float, until: float, dt: float):
        """The cycle's voltages [V] (not yet clamped), the measurement they use (psi, theta
        [rad], its arrival [s]; NaN in open loop) and the controller's estimates.

        ``until`` [s from the loop's start]: the next deadline. The controller steps over the
        real time up to it, so that its clock follows the plant's even when a cycle runs late.
        """
        if controller is None:
            vx, vy = self._program(t - self.loop_start)  # step times count from the start of the run
            return vx, vy, (math.nan,) * 3, (math.nan,) * 4
        psi, theta, seen = self.measurement
        step = max(until - self.controller_time, MIN_CONTROLLER_STEP * dt)
        vx, vy, estimates = controller(self.controller_time, step, psi, x, theta, y)
        self.controller_time += step
        return vx, vy, (psi, theta, seen), estimates

    def _count_cycle(self, cycle: int, period: float, latency: float, dt: float) -> int:
        """Keep a cycle's period and latency [s] for the timing summary; 1 if it was a
        deadline miss. The first cycle has no period."""
        if not cycle:
            return 0
        self.periods.append(period)
        self.latencies.append(latency)
        miss = int(period > DEADLINE_MISS_FACTOR * dt)
        self.misses += miss
        return miss

    def stop(self) -> None:
        """Every way out after :meth:`connect` (state STOPPED): 0 V and DISABLE if the drives may
        be on, the controller FMU and the camera stopped, the signal handlers and the
        scheduling class given back, the link closed."""
        if self.state in (BridgeState.ENABLED, BridgeState.RUNNING):
            _steady_state(False)
            self._safe_stop()
        if self.controller_block is not None:
            self.controller_block.stop()
        if self.camera is not None:
            self.camera.close()
        for number, handler in self._previous_handlers.items():
            signal.signal(number, handler)
        self._previous_handlers.clear()
        self._restore_scheduling()
        self.link.close()
        self.state = BridgeState.STOPPED

    def _print_link_counts(self) -> None:
        d, q = self.link.decoder, self.tracker
        self.echo(f"bridge: link: {d.frames} frames, {d.crc_errors} CRC errors, {d.malformed} malformed, "
                  f"{q.lost} lost by sequence" + "".join(
                      f", {n} {what}" for n, what in (
                          (self.verifier.bad_tags, "with a bad tag"), (self.verifier.replayed, "replayed (old timestamp)"),
                          (self.verifier.unsigned, "unsigned"), (self.verifier.unexpected, "signed without a key"))
                      if n) + (f", {self.link.foreign} datagrams from other hosts ignored"
                                                   if self.link.foreign else "") + "".join(
                      f", {n} NACK {_reason_name(r)} of {_type_name(m)}" for (r, m), n in self.nacks.items()))

    def _restore_scheduling(self) -> None:
        if self._previous_scheduling is not None:  # the caller's own class back (run() as a library)
            leave_realtime(self._previous_scheduling)
            self._previous_scheduling = None
        release_cpu_wakeup_latency(self._wakeup_request)
        self._wakeup_request = None

    def _safe_stop(self) -> None:
        """0 V and DISABLE, then the telemetry that shows the drives disabled (``confirmed_off``),
        DISABLE again meanwhile, for at most :data:`SAFE_STOP_CONFIRM_S`."""
        try:
            for _ in range(SAFE_STOP_REPEATS):
                self.send(P.SetVoltages(0.0, 0.0))
                if self.disable_seq is None:
                    self.disable_seq = self.seq
                self.send(P.Disable())
            deadline = self.clock() + SAFE_STOP_CONFIRM_S
            resend = self.clock() + SAFE_STOP_RESEND_S
            while not self.confirmed_off and self.clock() < deadline:
                self.receive(WAIT_POLL_S, self.clock() - self.start)
                if self.clock() >= resend and not self.confirmed_off:
                    self.send(P.Disable())
                    resend = self.clock() + SAFE_STOP_RESEND_S
        except (LinkError, BridgeStop):
            pass  # nothing more to do than what is said: not confirmed

    def _drives_text(self, enabled: bool) -> str:
        """What the bridge knows of the drives after its stop (docs/bridge.md, Faults): never
        more than the rig's telemetry showed."""
        if enabled and self.confirmed_off:
            return "motors at 0 V and disabled (the rig's telemetry confirms it)"
        if not enabled:
            if self.telemetry is not None and not self.telemetry.status & P.STATUS_ENABLED:
                return "motors at 0 V and disabled (never enabled by this bridge)"
            return "this bridge never enabled the drives"
        holder = (f"; the rig is in the session of {_holder(self.session_lost)}"
                  if self.session_lost is not None and self.session_lost.detail else "")
        watchdog = self.config.watchdog_ms
        return (f"0 V and DISABLE sent, but no telemetry confirmed them within {SAFE_STOP_CONFIRM_S:g} s: the drives "
                f"are no longer under this bridge's control{holder}; what stops them is the rig's own watchdog "
                f"({watchdog} ms after the last command it took) and its e-stop")

    def _check(self, t: float) -> None:
        cfg = self.config
        if self.session_lost is not None:
            raise BridgeStop(f"the rig no longer takes this bridge's commands at t = {t:.3f} s (NACK NO_SESSION of "
                             f"{_type_name(self.session_lost.rejected_type)}): its session ended"
                             + (f"; the rig is in the session of {_holder(self.session_lost)}"
                                if self.session_lost.detail else ""))
        if t - self.telemetry_time > cfg.telemetry_timeout_s and t > cfg.telemetry_timeout_s:
            raise BridgeStop(f"no telemetry for {(t - self.telemetry_time) * 1e3:.0f} ms at t = {t:.3f} s "
                             "(the rig disconnected, reset, or its session went to another peer)")
        tel = self.telemetry
        if tel.status & P.STATUS_WATCHDOG:
            raise BridgeStop(f"the rig's watchdog tripped at t = {t:.3f} s (commands late or lost)")
        if tel.faults:
            raise BridgeStop(f"rig fault at t = {t:.3f} s: {', '.join(P.describe_faults(tel.faults))}")
        if not tel.status & P.STATUS_ENABLED:
            raise BridgeStop(f"the rig's drives are disabled at t = {t:.3f} s (status "
                             f"{', '.join(P.describe_status(tel.status)) or 'none'}; a reset of the rig?)")
        x, y = self.position()
        if max(abs(x), abs(y)) > cfg.travel_limit_m:
            raise BridgeStop(f"travel limit: cart at ({x * 100:.1f}, {y * 100:.1f}) cm, limit "
                             f"{cfg.travel_limit_m * 100:g} cm, at t = {t:.3f} s")
        if self.camera is not None:
            psi, theta, seen = self.measurement
            # counted from the loop's start at the earliest: loading the FMU and enabling the
            # drives after the first frame is not a gap of the camera
            seen = max(seen, self.loop_start)
            if t - seen > cfg.camera_timeout_s:
                raise BridgeStop(f"no usable camera frame for {(t - seen) * 1e3:.0f} ms at t = {t:.3f} s "
                                 f"(limit {cfg.camera_timeout_s * 1e3:.0f} ms)")
            if max(abs(psi), abs(theta)) > math.radians(cfg.tilt_limit_deg):
                raise BridgeStop(f"tilt limit: psi = {math.degrees(psi):.1f}, theta = {math.degrees(theta):.1f} deg "
                                 f"(limit {cfg.tilt_limit_deg:g}) at t = {t:.3f} s")

    def _controller(self, psi, x, theta, y):
        """The controller FMU, started at the first measurement; returns step(t, dt, ...)."""
        from ip3d.cosim.blocks import FmuBlock
        from ip3d.cosim.interfaces import observer_start

        path = Path(self.config.fmu)
        block = FmuBlock("controller", path, self.config.parameters)
        start = observer_start({"psi": psi, "x": x, "theta": theta, "y": y})
        block.parameters.update({k: v for k, v in start.items() if k in block.variables})
        if "V_max" in block.variables:
            block.parameters["V_max"] = self.config.v_max
        block.start(0.0)
        self.controller_block = block
        set_inputs = block.bind_inputs(["psi_m", "x_m", "theta_m", "y_m", "x_ref", "y_ref"])
        get = block.bind_outputs()
        index = {n: block.outputs.index(n) for n in ("Vx", "Vy", "psi_hat", "theta_hat", "x_hat", "y_hat")}

        def step(t, dt, psi, x, theta, y):
            set_inputs(t, [psi, x, theta, y, *SETPOINT])
            out = get(t)
            values = (out[index["Vx"]], out[index["Vy"]],
                      (out[index["psi_hat"]], out[index["theta_hat"]], out[index["x_hat"]], out[index["y_hat"]]))
            block.step(t, dt)
            return values

        return step

    def _program(self, t):
        vx = vy = 0.0
        for time_, x_, y_ in self.config.voltage_steps:
            if t >= time_:
                vx, vy = x_, y_
        return vx, vy

    def timing(self) -> dict:
        periods = np.array(self.periods) if self.periods else np.array([math.nan])
        latency = np.array([v for v in self.latencies if not math.isnan(v)]) if self.latencies else np.array([])
        stats = {"cycles": len(self.periods), "period_p50_ms": float(np.percentile(periods, 50) * 1e3),
                 "period_p99_ms": float(np.percentile(periods, 99) * 1e3), "period_max_ms": float(periods.max() * 1e3),
                 "deadline_misses": self.misses}
        if len(latency):
            stats.update(latency_p50_ms=float(np.percentile(latency, 50) * 1e3),
                         latency_p99_ms=float(np.percentile(latency, 99) * 1e3))
        return stats

    def _print_timing(self) -> None:
        if not self.periods:
            return
        s = self.timing()
        line = (f"bridge: {s['cycles']} cycles; period p50 {s['period_p50_ms']:.3f} ms, p99 {s['period_p99_ms']:.3f} ms, "
                f"max {s['period_max_ms']:.3f} ms; {s['deadline_misses']} deadline misses")
        if "latency_p50_ms" in s:
            line += f"; sensor-to-command p50 {s['latency_p50_ms']:.2f} ms, p99 {s['latency_p99_ms']:.2f} ms"
        self.echo(line)
        if isinstance(self.camera, CameraSource):
            self.echo(f"bridge: camera frames measured in the loop: {self.frames_in_slack} while waiting for a cycle, "
                      f"{self.frames_in_cycle} in a cycle, {self.frames_skipped} skipped for a newer one; a measurement "
                      f"took {self.vision_cost * 1e3:.2f} ms (the median of the last {VISION_COST_WINDOW})", logging.DEBUG)


def _steady_state(on: bool = True) -> None:
    """Prepare the process for the fixed-rate loop (``on``) or undo it.

    The objects made at the start (FMU, imports, buffers) are frozen out of the garbage
    collector and automatic collection is off while the loop runs: a collection of the
    whole heap takes milliseconds, more than a cycle. What little cyclic garbage the loop
    makes waits for the end of the run. The timer slack (Linux: 50 us by default, added to
    every sleep) is cut to 1 us so that the wake-ups keep the period.
    """
    if on:
        gc.collect()
        gc.freeze()
        gc.disable()
    else:
        gc.enable()
        gc.unfreeze()
    _set_timer_slack(1000 if on else 50000)


def _set_timer_slack(nanoseconds: int) -> None:
    """prctl(PR_SET_TIMERSLACK) of this thread; nothing where there is no such call."""
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(29, ctypes.c_ulong(nanoseconds), 0, 0, 0)
    except (OSError, AttributeError):
        pass
