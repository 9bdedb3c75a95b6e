"""The README's hardware-bridge sequence, run as written (so the two cannot drift apart).

The block is taken from README.md's "Hardware bridge" section and run by bash in a fresh
folder that holds the clone's ``.venv`` and ``build`` (symlinks), with three changes a
shared test machine needs, each checked to apply: free ports instead of 9100/9101 (other
tests run rigs at the same time), no pseudo-terminal, and the bridge's timeouts that the
other real-time tests use (this machine is not real-time, docs/bridge.md).
"""
from __future__ import annotations

import csv
import functools
import json
import os
import re
import socket

from tests.conftest import ROOT, run_script

RELAXED = " --watchdog-ms 250 --camera-timeout-s 0.25 --telemetry-timeout-s 0.3"


def readme_block(section: str = "## Hardware bridge") -> list[str]:
    """The first indented code block of a README section, continuation lines joined."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    body = text.split(section + "\n", 1)[1].split("\n## ", 1)[0]
    lines, block = body.splitlines(), []
    for line in lines:
        if line.startswith("    "):
            block.append(line[4:])
        elif block and line.strip():
            break
    joined = "\n".join(block).replace("\\\n", " ")
    return [re.sub(r"\s+", " ", line).strip() for line in joined.splitlines() if line.strip()]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def adapted(lines: list[str], rig_port: int, camera_port: int) -> str:
    script = []
    for line in lines:
        original = line
        line = line.replace("127.0.0.1:9100", f"127.0.0.1:{rig_port}").replace("127.0.0.1:9101",
                                                                               f"127.0.0.1:{camera_port}")
        if line.startswith("ip3d rig"):
            line = line.replace("ip3d rig", f"ip3d rig --udp-port {rig_port} --camera-port {camera_port} --no-serial", 1)
        if line.startswith("ip3d bridge"):
            command, comment = (line.split(" #", 1) + [""])[:2]
            line = command.rstrip() + RELAXED + (f" #{comment}" if comment else "")
        assert ("9100" not in line and "9101" not in line), original
        script.append(line)
    return "set -e\n" + "\n".join(script) + "\n"


def test_the_readme_rig_sequence_runs_as_written(tmp_path, fmu_paths):
    lines = readme_block()
    commands = [line.split()[1] for line in lines if line.startswith("ip3d ")]
    assert commands == ["build", "rig", "calibrate", "rig", "bridge", "plot-log"], commands
    assert sum("--calibration-sheet" in line for line in lines) == 1
    for name in (".venv", "build"):
        (tmp_path / name).symlink_to(ROOT / name)
    script = adapted(lines, free_udp_port(), free_udp_port())
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    completed = run_script(script, tmp_path, env, timeout=600)  # 4 min were not enough at load 18
    said = completed.stdout + completed.stderr
    assert completed.returncode == 0, said
    assert "Traceback" not in said

    calibration = json.loads((tmp_path / "calibration.json").read_text())
    assert calibration["rms_mm"] < 0.1, calibration  # the rig's own camera: a sharp fit
    assert (tmp_path / "results" / "overlay.png").stat().st_size > 0  # the outputs under results/, which git ignores
    with open(tmp_path / "results" / "run.csv", newline="") as log:
        rows = list(csv.DictReader(log))
    header = list(rows[0])
    psi = [float(row[next(h for h in header if h.startswith("psi_m"))]) for row in rows]
    theta = [float(row[next(h for h in header if h.startswith("theta_m"))]) for row in rows]
    seconds = float(rows[-1][next(h for h in header if h.startswith("time"))])
    assert seconds > 4.5, seconds  # the whole --duration 5: the rod was balanced throughout
    # the calibrated camera sees the rod upright (the bug: 7 degrees at the start)
    assert abs(psi[0]) < 0.01 and abs(theta[0]) < 0.01, (psi[0], theta[0])
    assert max(map(abs, psi + theta)) < 0.1
    assert (tmp_path / "results" / "run.png").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [".venv", "build", "calibration.json", "results"]


# ---- ip3d calibrate --camera: every kind of camera source the bridge takes ----

@functools.lru_cache(maxsize=None)
def _sheet_frames(count: int):
    """Rendered frames of the sheet seen by the default camera (rendered once per count)."""
    import numpy as np

    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.render import render_calibration_sheet

    clean = render_calibration_sheet(Camera()).astype(float)  # one render; each frame its own sensor noise
    noise = Camera().noise_std
    return [np.clip(np.rint(clean + np.random.default_rng(k).normal(0, noise, clean.shape)), 0, 255).astype(np.uint8)
            for k in range(count)]


def _calibrate(capsys, *argv):
    from ip3d.cli import main

    status = main(["calibrate", *argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_calibrate_from_a_directory_of_frames_averages_them(capsys, tmp_path):
    from ip3d.cosim.vision.images import write_png

    frames = tmp_path / "frames"
    frames.mkdir()
    for k, image in enumerate(_sheet_frames(4)[:3]):
        write_png(frames / f"{k:03d}.png", image)
    out = tmp_path / "calibration.json"
    status, stdout, err = _calibrate(capsys, "--camera", str(frames), "--frames", "3", "--out", str(out))
    assert status == 0, err
    assert f"49 circles found in {frames} (3 frames averaged)" in stdout
    assert json.loads(out.read_text())["rms_mm"] < 0.1


def test_calibrate_from_a_video_file(capsys, tmp_path):
    import cv2

    video = tmp_path / "sheet.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (800, 600), isColor=False)
    for image in _sheet_frames(4):
        writer.write(image)
    writer.release()
    out = tmp_path / "calibration.json"
    status, stdout, err = _calibrate(capsys, "--camera", str(video), "--frames", "4", "--out", str(out))
    assert status == 0, err
    assert json.loads(out.read_text())["rms_mm"] < 0.2


def test_calibrate_camera_refusals_and_a_silent_camera(capsys, tmp_path):
    out = tmp_path / "calibration.json"
    status, _, err = _calibrate(capsys, "--camera", str(tmp_path / "nosuch.avi"), "--out", str(out))
    assert (status, err) == (2, f"error: --camera {tmp_path / 'nosuch.avi'}: no such video file\n")
    status, _, err = _calibrate(capsys, "sheet.png", "--camera", "udp://127.0.0.1:9", "--out", str(out))
    assert (status, err) == (2, "error: give either IMAGE or --camera SOURCE, not both\n")
    status, _, err = _calibrate(capsys, "--camera", "udp://127.0.0.1:9", "--frames", "0", "--out", str(out))
    assert (status, err) == (2, "error: --frames must be 1..1000, got 0\n")
    port = free_udp_port()  # nobody streams there
    status, _, err = _calibrate(capsys, "--camera", f"udp://127.0.0.1:{port}", "--camera-wait-s", "0.3",
                                "--out", str(out))
    assert status == 1
    assert err == (f"error: --camera udp://127.0.0.1:{port}: 0 of 8 frames came within 0.3 s (--camera-wait-s); "
                   "is the camera streaming?\n")
    assert not out.exists()
