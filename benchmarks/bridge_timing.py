"""Part 7: the bridge's real-time loop against the virtual rig (separate processes).

Runs ``ip3d rig`` and ``ip3d bridge`` with the LQR controller for a few seconds and reads
the timing the bridge prints at exit: loop period p50, p99 and max, deadline misses (a
period over 1.5 times the nominal) and the sensor-to-command latency (camera frame
received to the command computed from it). Three times, side by side: with the camera frames
measured in the loop (``--vision loop``, the default), in a process of their own
(``--vision process``), and in their own process with the loop in SCHED_FIFO
(``--realtime-priority 50``).
"""
from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["run_bridge", "run_both", "format_part"]

ROOT = Path(__file__).resolve().parent.parent


def run_bridge(seconds: float = 5.0, fmu: str = "LQRController", vision: str = "process", priority: int = 0) -> dict:
    """One bridge run against a fresh virtual rig; the figures it printed."""
    import numpy as np

    from cosim.vision.calibration import calibrate
    from cosim.vision.camera import Camera
    from cosim.vision.render import render_calibration_sheet

    with tempfile.TemporaryDirectory(prefix="ip3d-bench-bridge-") as folder:
        folder = Path(folder)
        calibrate(render_calibration_sheet(Camera(), rng=np.random.default_rng(1))).save(folder / "calibration.json")
        ready = folder / "ready.json"
        rig = subprocess.Popen([sys.executable, "-m", "ip3d.cli", "rig", "--udp-port", "9480", "--camera-port", "9481",
                                "--set", "psi_0=0.02", "--ready-file", str(ready), "--duration", str(seconds + 30)],
                               cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 30
            while not ready.exists():
                if rig.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the virtual rig did not start")
                time.sleep(0.05)
            endpoints = json.loads(ready.read_text())
            out = subprocess.run([sys.executable, "-m", "ip3d.cli", "bridge", "--rig", endpoints["udp"], "--camera",
                                  endpoints["camera"], "--fmu", str(ROOT / "build" / "fmus" / f"{fmu}.fmu"),
                                  "--calibration", str(folder / "calibration.json"), "--duration", str(seconds),
                                  "--vision", vision, "--realtime-priority", str(priority)],
                                 cwd=ROOT, capture_output=True, text=True, timeout=seconds + 60).stdout
        finally:
            rig.send_signal(signal.SIGTERM)
            rig.wait(10)
    figures = {"output": out}
    for key, pattern in (("cycles", r"(\d+) cycles"), ("p50", r"period p50 ([\d.]+) ms"), ("p99", r"p99 ([\d.]+) ms, max"),
                         ("max", r"max ([\d.]+) ms"), ("misses", r"(\d+) deadline misses"),
                         ("latency_p50", r"sensor-to-command p50 ([\d.]+) ms"),
                         ("latency_p99", r"sensor-to-command p50 [\d.]+ ms, p99 ([\d.]+) ms")):
        match = re.search(pattern, out)
        figures[key] = float(match.group(1)) if match else float("nan")
    figures["ok"] = "end of the run" in out
    figures["refused"] = "not permitted" in out
    return figures


PLACEMENTS = (("loop", "loop", 0), ("process", "process", 0), ("process, FIFO 50", "process", 50))


def run_both(seconds: float = 5.0) -> dict:
    """The vision work in the loop (default), in its own process, and in its own process
    with the loop in SCHED_FIFO (needs root: shown as refused otherwise), one after the other."""
    return {label: run_bridge(seconds, vision=vision, priority=priority) for label, vision, priority in PLACEMENTS}


def format_part(runs: dict, seconds: float) -> list[str]:
    labels = [label for label, _, _ in PLACEMENTS]
    base = runs["loop"]

    def cell(f, key, ratio):
        text = f"{f[key]:.3f} {ratio}".strip() if f[key] == f[key] else "-"
        return f"{text:>18}"

    lines = [f"7. Bridge real-time loop: LQRController against the virtual rig, {seconds:g} s at 1 kHz, "
             "separate processes, camera frames over UDP; where the vision work runs",
             f"  {'ms':<32}" + "".join(f"{label:>18}" for label in labels),
             ]
    for label, key in (("loop period p50", "p50"), ("loop period p99", "p99"), ("loop period max", "max"),
                       ("sensor-to-command latency p50", "latency_p50"),
                       ("sensor-to-command latency p99", "latency_p99")):
        row = f"  {label:<32}"
        for name in labels:
            f = runs[name]
            ratio = f"({f[key] / base[key]:.2f}x)" if name != "loop" and f[key] == f[key] and base[key] else ""
            row += cell(f, key, ratio)
        lines.append(row)
    for name in labels:
        f = runs[name]
        if f["refused"]:
            lines.append(f"  {name:<18} not permitted here (SCHED_FIFO needs root or CAP_SYS_NICE)")
            continue
        lines.append(f"  {name:<18} deadline misses (period > 1.5 ms): {f['misses']:.0f} of {f['cycles']:.0f} cycles "
                     f"({100 * f['misses'] / max(f['cycles'], 1):.1f} %); rod kept up: {'yes' if f['ok'] else 'NO'}")
    lines.append("  (x): ratio to the default, loop")
    return lines + [""]
