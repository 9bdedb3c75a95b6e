"""The hardware bridge against the virtual rig, as separate processes in real time."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.identify import identify_log
from ip3d.hardware_io.log import partial_path, read_log
from tests.conftest import ROOT

IP3D = [sys.executable, "-m", "ip3d.cli"]
START = ["--set", "psi_0=0.02", "--set", "theta_0=-0.01"]


@pytest.fixture(scope="module")
def calibration(tmp_path_factory, fmu_paths):
    """The calibration of the virtual rig's camera, made as a rig owner makes it."""
    folder = tmp_path_factory.mktemp("calibration")
    sheet = folder / "sheet.png"
    from ip3d.cosim.vision.calibration import calibrate
    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.images import write_png
    from ip3d.cosim.vision.render import render_calibration_sheet

    write_png(sheet, render_calibration_sheet(Camera(), rng=np.random.default_rng(11)))
    calibrate(sheet).save(folder / "calibration.json")
    return folder / "calibration.json"


# fixed ports of the rigs of this process: a range of 100 per pytest-xdist worker (several
# processes import this module: tests/test_rig_sessions.py, tests/test_hostile_hardware.py)
_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or 0)
_PORTS = iter(range(9300 + 100 * _WORKER, 9400 + 100 * _WORKER, 2))


class Rig:
    """``ip3d rig`` in a subprocess; stopped (SIGTERM) on exit."""

    def __init__(self, tmp_path, *extra):
        self.port = next(_PORTS)
        self.ready = tmp_path / f"ready-{self.port}.json"
        self.output = tmp_path / f"rig-{self.port}.log"
        command = [*IP3D, "rig", "--udp-port", str(self.port), "--camera-port", str(self.port + 1),
                   "--ready-file", str(self.ready), "--duration", "60", *extra]
        self.process = subprocess.Popen(command, cwd=ROOT, stdout=self.output.open("w"), stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while not self.ready.exists():
            assert self.process.poll() is None, self.output.read_text()
            assert time.monotonic() < deadline, "the virtual rig did not start"
            time.sleep(0.05)
        self.endpoints = json.loads(self.ready.read_text())

    def stop(self) -> str:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            self.process.wait(10)
        return self.output.read_text()


# The rig and the bridge share this machine, which is not real-time: its virtual CPUs stop
# now and then for up to about 100 ms (measured with a bare 1 ms sleep loop: 2 stops of 30
# to 95 ms in 40 s on an idle machine). A real rig's firmware and camera go on while the PC
# stops, the virtual rig cannot; with the defaults (50 ms watchdog, 60 ms camera timeout)
# such a stop would end a run. The tests give the safety timeouts a margin above it; the
# timeouts' behaviour is tested with gaps longer than these.
MARGINS = ["--watchdog-ms", "250", "--camera-timeout-s", "0.25", "--telemetry-timeout-s", "0.3"]


def bridge(rig, tmp_path, *extra, link="udp", fmu="LQRController", duration="10", calibration=None, timeout=60,
           log=None):
    log = log or tmp_path / f"bridge-{rig.port}-{time.monotonic_ns()}.csv"
    command = [*IP3D, "bridge", "--rig", rig.endpoints[link], "--duration", duration, "--log", str(log), *MARGINS,
               *extra]
    if fmu:
        command += ["--fmu", str(ROOT / "build" / "fmus" / f"{fmu}.fmu"), "--camera", rig.endpoints["camera"],
                    "--calibration", str(calibration)]
    completed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    return completed, log


@pytest.mark.parametrize("fmu, link", [("LQRController", "udp"), ("MRACController", "serial")])
def test_controller_fmu_keeps_the_rod_up_for_10_s_of_real_time(tmp_path, calibration, fmu, link):
    rig = Rig(tmp_path, *START)
    try:
        completed, log = bridge(rig, tmp_path, fmu=fmu, link=link, calibration=calibration)
    finally:
        rig_output = rig.stop()
    assert completed.returncode == 0, completed.stdout + completed.stderr + rig_output
    assert "end of the run (10 s)" in completed.stdout
    data = read_log(log)
    assert data["time"][-1] - data["time"][0] > 9.9 and len(data["time"]) > 9000
    assert np.nanmax(np.abs(data["psi_m"])) < math.radians(5) and np.nanmax(np.abs(data["theta_m"])) < math.radians(5)
    assert np.nanmax(np.abs(data["x_m"])) < 0.05
    assert "fell" not in rig_output and "watchdog" not in rig_output
    assert "period p50" in completed.stdout  # timing printed at exit


def test_identification_recovers_the_cart_parameters(tmp_path, fmu_paths):
    # a rig whose cart differs from the paper's: the fit must find these, not the defaults
    rig = Rig(tmp_path, "--plant", str(fmu_paths["Cart"]), "--set", "a_x=12.0", "--set", "b_x=0.40",
              "--set", "a_y=22.0", "--set", "b_y=0.55", "--no-camera")
    steps = "0.2:3:0,0.7:-2:4,1.2:4:-3,1.7:0:2,2.2:-3:0"
    try:
        completed, log = bridge(rig, tmp_path, "--voltage-steps", steps, fmu=None, duration="2.8")
    finally:
        rig.stop()
    assert completed.returncode == 0, completed.stdout + completed.stderr
    fits = identify_log(read_log(log))
    assert fits["x"].a == pytest.approx(12.0, rel=0.01) and fits["x"].b == pytest.approx(0.40, rel=0.01)
    assert fits["y"].a == pytest.approx(22.0, rel=0.01) and fits["y"].b == pytest.approx(0.55, rel=0.01)
    cli = subprocess.run([*IP3D, "identify", str(log)], cwd=ROOT, capture_output=True, text=True)
    assert cli.returncode == 0
    printed = float(cli.stdout.split("a_x = ")[1].split()[0])
    assert printed == pytest.approx(12.0, rel=0.01)


def test_corrupted_and_dropped_packets_are_survived_and_counted(tmp_path, calibration):
    rig = Rig(tmp_path, *START, "--corrupt-rate", "0.05", "--drop-rate", "0.05")
    try:
        completed, log = bridge(rig, tmp_path, duration="4", calibration=calibration)
    finally:
        rig.stop()
    assert completed.returncode == 0, completed.stdout + completed.stderr
    crc = int(completed.stdout.split(" CRC errors")[0].rsplit(", ", 1)[-1])
    assert crc > 10  # the decoder saw them and threw them away
    data = read_log(log)
    assert np.nanmax(np.abs(data["psi_m"])) < math.radians(5)


def _longest_rig_stall_ms(rig_output: str) -> float:
    if "stalled" not in rig_output:
        return 0.0
    return float(rig_output.split("(longest ")[1].split(" ms")[0])


def test_camera_frames_missing_for_100_ms_stop_the_motors(tmp_path, calibration):
    # the default camera timeout (60 ms) against a 100 ms gap 1 s into the run. A stall of
    # the virtual rig's process looks like a gap too, so a run that did not stop in the gap
    # while the rig reports a stall longer than the timeout is repeated, at most three times
    for attempt in range(3):
        rig = Rig(tmp_path, *START, "--camera-pause", "1,0.1")
        try:
            completed, log = bridge(rig, tmp_path, "--camera-timeout-s", "0.06", calibration=calibration, duration="3")
        finally:
            rig_output = rig.stop()
        assert completed.returncode == 1, completed.stdout
        data = read_log(log)  # complete and readable up to the stop
        # the bridge's times count from its start; the gap from the first ENABLE, just
        # before the first logged cycle
        stop_time = (float(completed.stdout.split(" at t = ")[1].split(" s")[0]) - data["time"][0]
                     if len(data["time"]) else math.nan)
        # within the gap: 60 ms after the last frame before it (up to one frame period, 8 ms,
        # before the gap began), and before the frames come back
        in_gap = 1.0 + 0.06 - 1 / 123 - 0.003 <= stop_time < 1.1 + 0.03
        if not in_gap and _longest_rig_stall_ms(rig_output) > 60:
            continue  # the machine, not the camera: see MARGINS
        break
    assert "no usable camera frame for" in completed.stdout and "motors at 0 V and disabled" in completed.stdout
    assert in_gap, (stop_time, completed.stdout, rig_output)
    assert len(data["time"]) > 900 and np.isfinite(data["Vx_cmd"]).all()
    assert "watchdog" not in rig_output  # the bridge disabled the drives itself


def test_rig_disconnect_stops_the_bridge_and_a_new_run_reconnects(tmp_path, calibration):
    rig = Rig(tmp_path, *START, "--silence", "5,1.0")
    try:
        completed, log = bridge(rig, tmp_path, calibration=calibration)
        # after the silence the rig answers again: a new bridge run connects (and refuses to
        # start, the rod having fallen while nobody drove it)
        time.sleep(1.5)
        again, _ = bridge(rig, tmp_path, calibration=calibration, duration="2")
    finally:
        rig_output = rig.stop()
    # a silent rig sends neither telemetry nor frames: whichever timeout comes first stops
    assert completed.returncode == 1
    assert "no telemetry for" in completed.stdout or "no usable camera frame" in completed.stdout, completed.stdout
    stop_time = float(completed.stdout.split(" at t = ")[1].split(" s")[0])
    assert stop_time > 5.0, completed.stdout + rig_output  # not before the disconnect (5 s into the run)
    assert "watchdog tripped" in rig_output  # the rig stopped the motors itself
    assert len(read_log(log)["time"]) > 1000
    assert "connected to 'ip3d virtual rig'" in again.stdout
    # the rod falls once nobody drives it: the new run refuses to start, or (when it comes
    # while the rod is still within 5 degrees) starts and stops safely at the tilt limit
    outcome = again.stdout + again.stderr
    assert again.returncode == 1 and any(reason in outcome for reason in ("not starting", "no camera frame", "tilt limit")), outcome
    assert "motors at 0 V and disabled" in outcome


def test_a_failing_controller_fmu_stops_the_motors(tmp_path, calibration):
    rig = Rig(tmp_path, *START)
    try:
        # an observer mode that grows at 1e308 /s: its states overflow in the first step (a
        # huge observer gain L is a stable stiff mode, which Rodas4 integrates: no failure)
        completed, log = bridge(rig, tmp_path, "--set", "A[1,1]=1e308", calibration=calibration, duration="3")
    finally:
        rig_output = rig.stop()
    assert completed.returncode == 1
    assert "controller: fmi2DoStep failed" in completed.stdout and "motors at 0 V and disabled" in completed.stdout
    assert "watchdog" not in rig_output
    # the controller failed in the first cycle: no row to keep, so no log replaces one of that name
    assert "no cycle ran, no log written" in completed.stdout and not log.exists()


def test_sigterm_sends_zero_and_disable_before_exit(tmp_path, calibration):
    rig = Rig(tmp_path, *START)
    log = tmp_path / "sigterm.csv"
    command = [*IP3D, "bridge", "--rig", rig.endpoints["udp"], "--fmu", str(ROOT / "build/fmus/LQRController.fmu"),
               "--camera", rig.endpoints["camera"], "--calibration", str(calibration), "--log", str(log), *MARGINS]
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30
        partial = partial_path(log)  # where the log is written while the run goes on
        while not (partial.exists() and len(partial.read_text().splitlines()) > 1500):
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=10)
        time.sleep(0.6)  # longer than the watchdog: it would have tripped if the drives were left on
    finally:
        rig_output = rig.stop()
    assert process.returncode == 0 and "stopped by SIGTERM" in output
    assert "watchdog" not in rig_output
    assert len(read_log(log)["time"]) > 1500 and not partial.exists()  # renamed into place at the end


def test_start_condition_refuses_a_tilted_rod(tmp_path, calibration):
    from ip3d.hardware_io.bridge import LOG_COLUMNS
    from ip3d.hardware_io.log import CycleLog

    earlier = CycleLog(tmp_path / "run.csv", LOG_COLUMNS)  # an earlier run's log of the same name
    earlier.write([0.5] * len(LOG_COLUMNS))
    earlier.close()
    before = {p.name: p.read_bytes() for p in tmp_path.glob("run*")}
    rig = Rig(tmp_path, "--set", "psi_0=0.2")  # 11 degrees
    try:
        completed, _ = bridge(rig, tmp_path, calibration=calibration, duration="2", log=tmp_path / "run.csv")
    finally:
        rig.stop()
    assert completed.returncode == 1 and "not starting: the rod is at psi = 11" in completed.stdout
    # the usual cause of an upright rod seen tilted, with the calibration the bridge used
    assert (f"the usual cause is a camera calibration made with another camera or another camera pose "
            f"({calibration})") in completed.stdout
    # the refused run logged no cycle: the earlier log is as it was, and nothing is left beside it
    assert f"no cycle ran, no log written ({tmp_path / 'run.csv'} left as it was)" in completed.stdout
    assert {p.name: p.read_bytes() for p in tmp_path.glob("run*")} == before


def test_limit_switch_stops_the_run_and_the_cart_can_be_driven_off_it(tmp_path, fmu_paths):
    # open loop at 12 V with the bridge's travel limit out of the way: the rig's switch at 0.3 m
    rig = Rig(tmp_path, "--plant", str(fmu_paths["Cart"]), "--no-camera")
    try:
        hit, log = bridge(rig, tmp_path, "--voltage-steps", "0.1:12:0", "--travel-limit-m", "1.0", fmu=None,
                          duration="4")
        towards, towards_log = bridge(rig, tmp_path, "--voltage-steps", "0.1:6:0", "--travel-limit-m", "1.0",
                                      fmu=None, duration="1")
        away, away_log = bridge(rig, tmp_path, "--voltage-steps", "0.1:-6:0", "--travel-limit-m", "1.0", fmu=None,
                                duration="1")
    finally:
        rig_output = rig.stop()
    assert hit.returncode == 1 and "rig fault at t = " in hit.stdout and "LIMIT_X" in hit.stdout, hit.stdout
    assert "fault LIMIT_X" in rig_output
    data = read_log(log)
    assert 0.29 < np.nanmax(data["x_m"]) < 0.35
    # ENABLE is allowed on the switch; the voltage towards it is held at 0, away from it applied
    assert towards.returncode == 0 and away.returncode == 0, towards.stdout + away.stdout
    pushed = read_log(towards_log)
    after_step = pushed["time"] - pushed["time"][0] > 0.12  # the 6 V command from 0.1 s on
    assert np.all(pushed["Vx_applied"] == 0) and np.all(pushed["status"][after_step].astype(int) & P.STATUS_VOLTAGE_LIMITED)
    settled = pushed["time"] - pushed["time"][0] > 0.5  # after the coast from the first run
    assert np.ptp(pushed["x_m"][settled]) <= 1.5e-4  # 3 encoder counts: not driven further
    backed = read_log(away_log)
    assert backed["Vx_applied"][-1] == -6 and backed["x_m"][-1] < backed["x_m"][0] - 0.05


@pytest.mark.parametrize("fault, name", [("estop", "ESTOP"), ("drive-y", "DRIVE_Y")])
def test_a_rig_fault_stops_the_run_and_enable_is_refused_while_it_persists(tmp_path, fmu_paths, fault, name):
    rig = Rig(tmp_path, "--plant", str(fmu_paths["Cart"]), "--no-camera", "--fault", f"{fault},1,30")
    try:
        first, log = bridge(rig, tmp_path, "--voltage-steps", "0.1:2:1", fmu=None, duration="3")
        second, _ = bridge(rig, tmp_path, "--voltage-steps", "0.1:2:1", fmu=None, duration="3")
    finally:
        rig_output = rig.stop()
    assert first.returncode == 1 and f"rig fault at t = " in first.stdout and name in first.stdout, first.stdout
    assert "motors at 0 V and disabled" in first.stdout and f"fault {name}" in rig_output
    data = read_log(log)
    assert 0.9 < data["time"][-1] - data["time"][0] < 1.2  # stopped when the fault came, 1 s in
    assert second.returncode == 1, second.stdout
    assert f"the rig refused ENABLE: FAULT_ACTIVE ({name} still present)" in second.stdout


@pytest.mark.parametrize("option, value, message", [
    ("--watchdog-ms", "0", "--watchdog-ms must be 1..65535"),
    ("--watchdog-ms", "70000", "--watchdog-ms must be 1..65535"),
    ("--camera-timeout-s", "-1", "--camera-timeout-s must be positive"),
    ("--rate", "0", "--rate must be positive"),
    ("--realtime-priority", "100", "--realtime-priority must be 0..99"),
])
def test_bridge_options_out_of_range_are_refused_before_connecting(option, value, message):
    completed = subprocess.run([*IP3D, "bridge", "--rig", "udp://127.0.0.1:9", "--voltage-steps", "0.1:1:0",
                                option, value], cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert completed.returncode == 2 and message in completed.stderr


def test_realtime_priority_runs_the_loop_in_sched_fifo_or_says_why_not(tmp_path, fmu_paths):
    import os

    rig = Rig(tmp_path, "--plant", str(fmu_paths["Cart"]), "--no-camera")
    try:
        completed, _ = bridge(rig, tmp_path, "--voltage-steps", "0.1:1:0", "--realtime-priority", "10", fmu=None,
                              duration="0.5")
    finally:
        rig.stop()
    try:  # whether this machine lets us: the same call the bridge makes, undone at once
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        permitted = True
    except PermissionError:
        permitted = False
    if permitted:
        assert completed.returncode == 0 and "control loop in SCHED_FIFO at priority 10" in completed.stdout
    else:
        assert completed.returncode == 1 and "not permitted (needs root or CAP_SYS_NICE" in completed.stderr


def test_plot_log(tmp_path):
    from ip3d.hardware_io.log import CycleLog

    from ip3d.hardware_io.log import LOG_COLUMNS

    log = CycleLog(tmp_path / "run.csv", LOG_COLUMNS)
    for k in range(100):
        log.write([k * 1e-3, k, 1e-3, 0, 0.01, 0.0, 0.0, 0.0, 1.0, 0.002, 0.01, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1, 0,
                   0.002, k * 1e-3, k])
    with pytest.raises(ValueError, match="a row of 3 values for 23 columns"):
        log.write([0.1, 100, 0.001])
    log.close()
    with (tmp_path / "run.csv").open("a") as handle:
        handle.write("0.1,100,0.001")  # a torn last line, as a crash leaves it
    completed = subprocess.run([*IP3D, "plot-log", str(tmp_path / "run.csv")], cwd=ROOT, capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert (tmp_path / "run.png").stat().st_size > 10000
    assert len(read_log(tmp_path / "run.csv")["time"]) == 100


def test_camera_sources_video_directory_and_errors(tmp_path):
    import cv2

    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.detect import detect_sphere
    from ip3d.cosim.vision.images import write_png
    from ip3d.cosim.vision.render import render_sphere_frame
    from ip3d.hardware_io.camera_source import CameraSource
    from ip3d.hardware_io.transport import LinkError

    camera = Camera()
    centres = [[0.01 * k, -0.005 * k, 0.0] for k in range(8)]
    frames = [render_sphere_frame(camera, c, rng=np.random.default_rng(k)) for k, c in enumerate(centres)]
    video = tmp_path / "run.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 123, (800, 600))
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    (tmp_path / "frames").mkdir()
    for k, frame in enumerate(frames):
        write_png(tmp_path / "frames" / f"{k:04d}.png", frame)
    for source in (str(video), str(tmp_path / "frames")):
        stream = CameraSource(source)
        got, started = [], time.monotonic()
        while len(got) < len(frames) and time.monotonic() - started < 5:
            got += stream.poll(time.monotonic() - started)
            time.sleep(0.005)
        stream.close()
        assert [n for n, _ in got] == list(range(len(frames))), source
        for (number, image), centre in zip(got, centres):
            found = detect_sphere(image)
            assert found.found and abs(found.u - camera.project(centre)[0]) < 0.5  # JPEG in the video
    with pytest.raises(LinkError, match="OpenCV cannot open it"):
        CameraSource("/dev/video97")
    with pytest.raises(LinkError, match="no such video file"):
        CameraSource(str(tmp_path / "missing.mp4"))
    with pytest.raises(LinkError, match="not udp://HOST:PORT, a directory"):
        CameraSource("ftp://camera")


def test_vision_process_measures_frames_and_reports_a_bad_source(tmp_path, calibration):
    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.images import write_png
    from ip3d.cosim.vision.render import render_sphere_frame
    from ip3d.hardware_io.transport import LinkError
    from ip3d.hardware_io.vision_process import VisionProcess

    camera = Camera()
    centres = [[0.02 * k - 0.05, 0.01 * k, 0.0] for k in range(6)]
    (tmp_path / "frames").mkdir()
    for k, centre in enumerate(centres):
        write_png(tmp_path / "frames" / f"{k:04d}.png", render_sphere_frame(camera, centre, rng=np.random.default_rng(k)))
    vision = VisionProcess(str(tmp_path / "frames"), calibration)
    try:
        got, started = [], time.monotonic()
        while len(got) < len(centres) and time.monotonic() - started < 10:
            got += vision.poll()
            time.sleep(0.005)
    finally:
        vision.close()
    assert [s.frame_number for s in got] == list(range(len(centres)))
    for sighting, centre in zip(got, centres):  # the sphere centre on the sheet plane, within 0.5 mm
        assert sighting.found and abs(sighting.X - centre[0]) < 5e-4 and abs(sighting.Y - centre[1]) < 5e-4
    assert all(a < b for a, b in zip([s.arrival for s in got], [s.arrival for s in got][1:]))
    assert not vision.process.is_alive()
    with pytest.raises(LinkError, match="OpenCV cannot open it"):
        VisionProcess("/dev/video97", calibration)
    with pytest.raises(LinkError, match="not udp://HOST:PORT, a directory"):
        VisionProcess("ftp://camera", calibration)


def test_virtual_rig_follows_the_rig_side_protocol_rules(tmp_path):
    from ip3d.hardware_io import protocol as P
    from ip3d.hardware_io.transport import open_link

    rig = Rig(tmp_path, "--no-camera")
    link = open_link(rig.endpoints["udp"])

    def exchange(message, seq, wait=0.05):
        link.send(P.encode(message, seq))
        deadline, frames = time.monotonic() + wait, []
        while time.monotonic() < deadline:
            frames += link.receive(0.005)
        return [f.message for f in frames]

    def nacks(messages):
        return [P.NackReason(m.reason) for m in messages if isinstance(m, P.Nack)]

    try:
        assert P.NackReason.NO_SESSION in nacks(exchange(P.SetVoltages(1.0, 0.0), 1))
        replies = exchange(P.Hello(nonce=42), 2, wait=0.3)
        hello = next(m for m in replies if isinstance(m, P.HelloReply))
        assert hello.nonce == 42 and hello.version == P.PROTOCOL_VERSION
        assert P.NackReason.NOT_ENABLED in nacks(exchange(P.SetVoltages(1.0, 0.0), 3))
        exchange(P.Enable(watchdog_ms=300), 4)
        assert P.NackReason.STALE_SEQUENCE in nacks(exchange(P.SetVoltages(1.0, 0.0), 4))  # a duplicate
        telemetry = [m for m in exchange(P.SetVoltages(1.0, 0.0), 5, wait=0.01) if isinstance(m, P.Telemetry)]
        assert telemetry and telemetry[-1].status & P.STATUS_ENABLED
        time.sleep(0.4)  # no command for longer than the watchdog
        late = [m for m in exchange(P.ZeroEncoders(), 6) if isinstance(m, P.Telemetry)]
        assert late[-1].status & P.STATUS_WATCHDOG and not late[-1].status & P.STATUS_ENABLED
        assert late[-1].voltage_x == 0.0
        assert late[-1].rx_stale >= 1
    finally:
        link.close()
        rig.stop()
