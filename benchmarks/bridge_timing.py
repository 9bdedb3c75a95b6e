"""Part 7: the bridge's real-time loop against the virtual rig (separate processes).

Runs ``ip3d rig`` and ``ip3d bridge`` with the LQR controller for a few seconds and reads
the timing the bridge prints at exit: loop period p50, p99 and max, deadline misses (a
period over 1.5 times the nominal) and the sensor-to-command latency (camera frame
received to the command computed from it). Four times, side by side: with the camera frames
measured in the loop (``--vision loop``, the default), the same with one CPU-bound process
beside the rig and the bridge, in a process of their own (``--vision process``), and in
their own process with the loop in SCHED_FIFO (``--realtime-priority 50``). The rig's own
rates (telemetry packets and camera frames it sent per second) are printed next to the
bridge's, to tell a slow rig from a slow bridge. Then (7b) the default options without the
live view, with ``--view`` served to no page, and with a headless Chromium on the page for
the whole run: the loop's figures side by side, and the page's plot frames per second.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ip3d.paths import FMU_DIR, SOURCE_ROOT

__all__ = ["run_bridge", "run_both", "format_part"]

TARGETS = {"late_pct": 0.5, "p99": 1.20, "latency_p50": 0.8, "latency_p99": 1.5, "hog_late_pct": 2.0}
"""Issue 12's targets for the default options (late cycles and period on an idle machine;
``hog_late_pct`` with one CPU-bound process beside the rig and the bridge)."""


@contextlib.contextmanager
def virtual_rig(folder: Path, seconds: float, hog: bool = False, priority="auto"):
    """A fresh virtual rig (and a CPU hog beside it if ``hog``) for a run of ``seconds``,
    its loop at ``--realtime-priority priority``; yields its endpoints (``udp``, ``camera``
    URLs) and the path of its output."""
    ready, rig_log = folder / "ready.json", folder / "rig.log"
    ready.unlink(missing_ok=True)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if hog else None
    rig = subprocess.Popen([sys.executable, "-m", "ip3d.cli", "rig", "--udp-port", "0", "--camera-port", "0",
                            "--no-serial", "--set", "psi_0=0.02", "--ready-file", str(ready), "--duration",
                            str(seconds + 30), "--realtime-priority", str(priority)], cwd=SOURCE_ROOT, stdout=rig_log.open("w"), stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while not ready.exists():
            if rig.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the virtual rig did not start: " + rig_log.read_text())
            time.sleep(0.05)
        yield json.loads(ready.read_text()), rig_log
    finally:
        rig.send_signal(signal.SIGTERM)
        rig.wait(10)
        if busy is not None:
            busy.kill()
            busy.wait(10)


def _rig_rates(figures: dict, rig_out: str) -> None:
    match = re.search(r"\(([\d.]+) and ([\d.]+) per second\)", rig_out)
    figures["rig_telemetry_rate"], figures["rig_frame_rate"] = (
        (float(match.group(1)), float(match.group(2))) if match else (float("nan"), float("nan")))


def run_bridge(seconds: float = 5.0, fmu: str = "LQRController", vision: str = "loop", priority="auto",
               hog: bool = False, view: str = "") -> dict:
    """One bridge run against a fresh virtual rig; the figures it and the rig printed.

    ``hog``: a CPU-bound process (a busy loop) runs beside them for the whole run;
    ``priority``: the ``--realtime-priority`` of both (the default ``auto``: SCHED_FIFO where
    permitted; 0: the normal class, as for a user without the permission); ``view``:
    "served" runs the bridge with ``--view`` (the server, no page), "browser" also keeps a
    headless Chromium on the page for the whole run (its plot frames per second are kept).
    """
    import numpy as np

    from ip3d.cosim.vision.calibration import calibrate
    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.render import render_calibration_sheet

    with tempfile.TemporaryDirectory(prefix="ip3d-bench-bridge-") as folder:
        folder = Path(folder)
        calibrate(render_calibration_sheet(Camera(), rng=np.random.default_rng(1))).save(folder / "calibration.json")
        with virtual_rig(folder, seconds, hog, priority) as (endpoints, rig_log):
            command = [sys.executable, "-m", "ip3d.cli", "bridge", "--rig", endpoints["udp"], "--camera",
                       endpoints["camera"], "--fmu", str(FMU_DIR / f"{fmu}.fmu"),
                       "--calibration", str(folder / "calibration.json"), "--duration", str(seconds),
                       "--vision", vision, "--realtime-priority", str(priority)]
            page = (float("nan"), float("nan"))
            if view:
                out, page = _run_with_view(command + ["--view", "127.0.0.1:0"], seconds, view == "browser")
            else:
                out = subprocess.run(command, cwd=SOURCE_ROOT, capture_output=True, text=True,
                                     timeout=seconds + 60).stdout
        rig_out = rig_log.read_text()
    figures = {"output": out, "rig_output": rig_out, "page_fps": page[0], "page_cpu_ms": page[1] * 1e3}
    for key, pattern in (("cycles", r"(\d+) cycles"), ("p50", r"period p50 ([\d.]+) ms"), ("p99", r"p99 ([\d.]+) ms, max"),
                         ("max", r"max ([\d.]+) ms"), ("misses", r"(\d+) deadline misses"),
                         ("latency_p50", r"sensor-to-command p50 ([\d.]+) ms"),
                         ("latency_p99", r"sensor-to-command p50 [\d.]+ ms, p99 ([\d.]+) ms"),
                         ("telemetry", r"link: (\d+) frames")):
        match = re.search(pattern, out)
        figures[key] = float(match.group(1)) if match else float("nan")
    _rig_rates(figures, rig_out)
    figures["telemetry_rate"] = figures["telemetry"] / seconds
    figures["late_pct"] = 100 * figures["misses"] / figures["cycles"] if figures["cycles"] else float("nan")
    figures["ok"] = "end of the run" in out
    figures["refused"] = "not permitted" in out and priority != "auto"
    figures["fifo"] = "SCHED_FIFO at priority" in out
    return figures


CHROMIUM = "/usr/bin/chromium"  # Debian's (make bench installs it when missing)


def _run_with_view(command: list, seconds: float, browser: bool) -> tuple[str, float]:
    """Run the bridge ``command`` (with ``--view``); with ``browser``, a headless Chromium
    opens the page as soon as it is served and stays on it until the run ends. Returns the
    bridge's output and the page's plot frames per second over the run (NaN without a page)."""
    import queue
    import threading

    lines: queue.Queue = queue.Queue()
    output: list = []

    def read(stream):
        for line in stream:
            output.append(line)
            lines.put(line)

    if not browser:
        process = subprocess.Popen(command, cwd=SOURCE_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True)
        out, _ = process.communicate(timeout=seconds + 60)
        return out, (float("nan"), float("nan"))
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        process = subprocess.Popen(command, cwd=SOURCE_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True)
        threading.Thread(target=read, args=(process.stdout,), daemon=True).start()
        try:
            deadline = time.monotonic() + 60
            url = None
            while url is None and time.monotonic() < deadline and process.poll() is None:
                try:
                    match = re.search(r"live view at (http://\S+)", lines.get(timeout=0.2))
                except queue.Empty:
                    continue
                url = match.group(1) if match else None
            fps = cpu_per_frame = float("nan")
            if url is not None:
                page = chromium.new_page(viewport={"width": 1280, "height": 800})
                page.goto(url)
                # the frame rate of the plots while the loop runs (not while the page loads or the
                # bridge waits for the start, when there is nothing new to draw)
                running = "ip3dView.state !== null && ip3dView.state.state === 'running'"
                while process.poll() is None and not page.evaluate(f"window.ip3dView !== undefined && ({running})"):
                    page.wait_for_timeout(50)
                began, drawn, cpu = time.monotonic(), page.evaluate("ip3dView.drawn"), _browser_cpu()
                while process.poll() is None:
                    last = page.evaluate(f"[ip3dView.drawn, ip3dView.closed || !({running})]")
                    if last[1]:
                        break
                    if last[0] > drawn:
                        fps = (last[0] - drawn) / (time.monotonic() - began)
                        cpu_per_frame = (_browser_cpu() - cpu) / (last[0] - drawn)
                    page.wait_for_timeout(200)
            process.wait(seconds + 60)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
            chromium.close()
    return "".join(output), (fps, cpu_per_frame)


def _browser_cpu() -> float:
    """CPU time [s] the browser's processes (this process's chromium descendants) used so far."""
    import psutil

    total = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            if "chromium" in child.name() or "chrome" in child.name():
                times = child.cpu_times()
                total += times.user + times.system
        except psutil.Error:  # a process that ended meanwhile
            pass
    return total


def run_bare(seconds: float = 5.0, language: str = "python", exe: Path | None = None, fifo_priority: int = 0,
             low_latency: bool = False) -> dict:
    """The bare receiving loop (``bare_loop.py`` or ``c/bare_loop.c``, compiled to ``exe``)
    against a fresh virtual rig (its default options), the loop in SCHED_FIFO at
    ``fifo_priority`` if > 0 and (C only) holding /dev/cpu_dma_latency at 0 if ``low_latency``:
    the machine's own floor under the bridge's figures."""
    with tempfile.TemporaryDirectory(prefix="ip3d-bench-bare-") as folder:
        with virtual_rig(Path(folder), seconds) as (endpoints, rig_log):
            if language == "c":
                host, port = endpoints["camera"].removeprefix("udp://").rsplit(":", 1)
                command = [str(exe), host, port, str(seconds), str(fifo_priority), str(int(low_latency))]
            else:
                command = [sys.executable, "-m", "benchmarks.bare_loop", endpoints["camera"], str(seconds),
                           str(fifo_priority)]
            completed = subprocess.run(command, cwd=SOURCE_ROOT, capture_output=True, text=True, timeout=seconds + 60)
        rig_out = rig_log.read_text()
    if completed.returncode != 0:
        raise RuntimeError(f"the bare {language} loop failed: {completed.stderr.strip()}")
    values = dict(item.split("=") for item in completed.stdout.split())
    figures = {"cycles": float(values["cycles"]), "misses": float(values["misses"]), "p50": float(values["p50_ms"]),
               "p99": float(values["p99_ms"]), "max": float(values["max_ms"]), "refused": False, "ok": True}
    figures["late_pct"] = 100 * figures["misses"] / figures["cycles"]
    figures["latency_p50"] = figures["latency_p99"] = figures["telemetry_rate"] = float("nan")
    _rig_rates(figures, rig_out)
    return figures


def compile_bare_loop(out_dir: Path) -> Path:
    """``c/bare_loop.c`` compiled with ``cc -O2`` into ``out_dir``."""
    from ip3d.fmus.build import c_compiler

    exe = Path(out_dir) / "bare_loop"
    command = [c_compiler(), "-O2", "-Wall", str(Path(__file__).parent / "c" / "bare_loop.c"), "-o", str(exe)]
    completed = subprocess.run(command, capture_output=True, text=True)
    if completed.returncode != 0:
        raise RuntimeError(f"compiling the bare loop failed:\n{' '.join(command)}\n{completed.stderr}")
    return exe


PLACEMENTS = (("loop", "loop", "auto", False), ("loop, normal", "loop", 0, False),
              ("loop, 1 CPU hog", "loop", "auto", True), ("hog, normal", "loop", 0, True),
              ("process", "process", "auto", False), ("process, normal", "process", 0, False))
"""(label, --vision, --realtime-priority of the bridge and the rig, a CPU hog beside the run);
"loop" and "loop, 1 CPU hog" are the default options; "normal" is what a user without the
permission for SCHED_FIFO gets."""
FLOORS = (("bare C", "c", 0, False), ("bare C, FIFO", "c", 50, False), ("bare C, FIFO+QoS", "c", 50, True),
          ("bare Python", "python", 0, False))
"""(label, language, SCHED_FIFO priority or 0, /dev/cpu_dma_latency held at 0): the loops that
only receive the camera stream while they wait (the machine's floor)."""


VIEWS = (("no view", ""), ("view, no page", "served"), ("view + browser", "browser"))
"""(label, how the live view runs beside the default options): without it, served to no one,
and with a headless Chromium on the page for the whole run."""


def run_views(seconds: float = 5.0, rounds: int = 3) -> dict:
    """The default options without the live view, with it served and with a browser on it,
    one after the other, ``rounds`` times interleaved (the same machine state, side by side:
    one round's spread between runs of the same column is as large as the view's effect).
    Returns label -> the figures of each round."""
    runs = {label: [] for label, _ in VIEWS}
    for _ in range(rounds):
        for label, view in VIEWS:
            runs[label].append(run_bridge(seconds, view=view))
    return runs


def format_views(runs: dict, seconds: float) -> list[str]:
    """The table of :func:`run_views`: the loop's figures with and without a browser attached,
    each the median of the rounds and their range."""
    import statistics

    def cell(rounds, key):
        values = [f[key] for f in rounds if f[key] == f[key]]
        if not values:
            return f"{'-':>25}"
        return f"{statistics.median(values):9.3f} [{min(values):.3f}, {max(values):.3f}]".rjust(25)

    labels = [label for label, _ in VIEWS]
    count = len(runs[labels[0]])
    lines = [f"7b. The live view (ip3d bridge --view) beside the loop: the default options, {seconds:g} s at 1 kHz, "
             f"{count} interleaved rounds: median [min, max]",
             f"  {'ms':<32}" + "".join(f"{label:>25}" for label in labels)]
    for label, key in (("loop period p50", "p50"), ("loop period p99", "p99"), ("loop period max", "max"),
                       ("sensor-to-command latency p50", "latency_p50"),
                       ("sensor-to-command latency p99", "latency_p99"), ("late cycles (> 1.5 ms) [%]", "late_pct"),
                       ("page: plot frames per second", "page_fps"),
                       ("page: browser CPU per frame", "page_cpu_ms")):
        lines.append(f"  {label:<32}" + "".join(cell(runs[name], key) for name in labels))
    for name in labels:
        rounds = runs[name]
        lines.append(f"  {name:<18} deadline misses: " + ", ".join(f"{f['misses']:.0f}" for f in rounds)
                     + f" of {rounds[0]['cycles']:.0f} cycles; rod kept up: "
                     + ("yes" if all(f["ok"] for f in rounds) else "NO in " + str(sum(not f["ok"] for f in rounds))))
    lines.append(f"  (machine load when this part ran: {os.getloadavg()[0]:.2f}; the page's frame rate is headless "
                 "Chromium's, drawing in software: 30 frames/s take 30 x its CPU per frame)"
                 if hasattr(os, "getloadavg") else "")
    return lines + [""]


def run_both(seconds: float = 5.0) -> dict:
    """The bare loops (the floor), then :data:`PLACEMENTS`: the default options (the vision
    work in the loop, SCHED_FIFO where permitted) alone and with one CPU hog beside it, the
    vision work in a process of its own, each also in the normal class; one after the other."""
    with tempfile.TemporaryDirectory(prefix="ip3d-bench-bare-") as folder:
        exe = compile_bare_loop(Path(folder))
        runs = {label: run_bare(seconds, language, exe, priority, qos) for label, language, priority, qos in FLOORS}
    runs.update({label: run_bridge(seconds, vision=vision, priority=priority, hog=hog)
                 for label, vision, priority, hog in PLACEMENTS})
    return runs


def format_part(runs: dict, seconds: float) -> list[str]:
    labels = [label for label, *_ in FLOORS] + [label for label, *_ in PLACEMENTS]

    def cell(f, key):
        return f"{f[key]:17.3f}" if f[key] == f[key] else f"{'-':>17}"

    lines = [f"7. Bridge real-time loop: LQRController against the virtual rig, {seconds:g} s at 1 kHz, "
             "separate processes, camera frames over UDP; where the vision work runs",
             f"  {'ms':<32}" + "".join(f"{label:>17}" for label in labels) + "   target (default, idle machine)"]
    for label, key, target in (("loop period p50", "p50", ""), ("loop period p99", "p99", f"<= {TARGETS['p99']:g}"),
                               ("loop period max", "max", ""),
                               ("sensor-to-command latency p50", "latency_p50", f"<= {TARGETS['latency_p50']:g}"),
                               ("sensor-to-command latency p99", "latency_p99", f"<= {TARGETS['latency_p99']:g}")):
        lines.append(f"  {label:<32}" + "".join(cell(runs[name], key) for name in labels) + f"   {target}")
    lines.append(f"  {'late cycles (> 1.5 ms) [%]':<32}" + "".join(cell(runs[name], "late_pct") for name in labels)
                 + f"   <= {TARGETS['late_pct']:g} (with the hog <= {TARGETS['hog_late_pct']:g})")
    lines.append(f"  {'telemetry received [1/s]':<32}" + "".join(cell(runs[name], "telemetry_rate") for name in labels))
    lines.append(f"  {'rig: telemetry sent [1/s]':<32}" + "".join(cell(runs[name], "rig_telemetry_rate")
                                                                  for name in labels) + "   (1000: the rig keeps up)")
    lines.append(f"  {'rig: camera frames sent [1/s]':<32}" + "".join(cell(runs[name], "rig_frame_rate")
                                                                      for name in labels) + "   (123)")
    for name, *_ in FLOORS:
        f = runs[name]
        lines.append(f"  {name:<18} deadline misses: {f['misses']:.0f} of {f['cycles']:.0f} cycles ({f['late_pct']:.2f} %): "
                     "the machine's own, with no FMU and no detection")
    for name in labels[len(FLOORS):]:
        f = runs[name]
        if f["refused"]:
            lines.append(f"  {name:<18} not permitted here (SCHED_FIFO needs root or CAP_SYS_NICE)")
            continue
        scheduling = "SCHED_FIFO" if f.get("fifo") else "normal class"
        verdict = ""
        if name in ("loop", "loop, 1 CPU hog"):
            limit = TARGETS["late_pct" if name == "loop" else "hog_late_pct"]
            verdict = f"; late-cycle target {'met' if f['late_pct'] <= limit and f['ok'] else 'NOT met'}"
        lines.append(f"  {name:<18} {scheduling}: deadline misses (period > 1.5 ms): {f['misses']:.0f} of "
                     f"{f['cycles']:.0f} cycles ({f['late_pct']:.2f} %); rod kept up: {'yes' if f['ok'] else 'NO'}{verdict}")
    lines.append(f"  (the targets hold for an idle machine; machine load when this part ran: {os.getloadavg()[0]:.2f})"
                 if hasattr(os, "getloadavg") else "")
    return lines + [""]
