"""The live view in a real browser: headless Chromium (Debian's, driven by Playwright)
against ``ip3d bridge --view`` and ``ip3d rig --view`` on the virtual rig, in real time.

The page's plots advance, its camera frame shows the sphere where the bridge's log says it
was, and its Stop button stops the run the normal way: the rig sees DISABLE and 0 V (its
own view says so, and its watchdog did not trip), and the log is kept.
``IP3D_SCREENSHOT=PATH`` also saves the page's screenshot there (docs/live_view.png).
"""
from __future__ import annotations

import base64
import os
import queue
import re
import shutil
import subprocess
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from ip3d.hardware_io.log import read_log
from tests.conftest import ROOT
from tests.test_hardware import IP3D, START, Rig, calibration  # noqa: F401 (a fixture)

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# a browser beside the rig and the bridge on a loaded 2-core machine: the rig's largest watchdog and a
# second of silence allowed, so that a stall of the machine does not end the run this test is about
# (test_hardware.py tests the timeouts themselves)
GENEROUS = ["--watchdog-ms", "1000", "--camera-timeout-s", "1", "--telemetry-timeout-s", "1"]
WAIT_MS = 60_000  # [ms] for a page to show what it should: at load 20 a page took 30 s to load


def _lines(stream, into: queue.Queue, kept: list) -> None:
    for line in stream:
        kept.append(line)
        into.put(line)


def _wait_for_line(lines: queue.Queue, pattern: str, process, timeout: float = 60.0) -> re.Match:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            assert process.poll() is None, "the bridge ended before it served its view"
            continue
        match = re.search(pattern, line)
        if match:
            return match
    raise AssertionError(f"no line matching {pattern!r} within {timeout:g} s")


def _wait(page, expression: str, output: list) -> None:
    """Wait for ``expression`` to hold in ``page`` (checked every 250 ms); on a timeout the
    failure says what the page and the bridge showed."""
    try:
        page.wait_for_function(f"window.ip3dView !== undefined && ({expression})", timeout=WAIT_MS, polling=250)
    except Exception as error:  # playwright's TimeoutError
        shown = page.evaluate("window.ip3dView && [ip3dView.state, ip3dView.lastTime, ip3dView.drawn, ip3dView.frames]")
        raise AssertionError(f"{expression!r} did not hold within {WAIT_MS} ms ({type(error).__name__}); the page "
                             f"showed {shown}; the bridge said:\n{''.join(output)}") from None


def test_the_live_view_shows_the_run_and_its_stop_button_stops_it(tmp_path, calibration):  # noqa: F811
    playwright = pytest.importorskip("playwright.sync_api")
    assert Path(CHROMIUM).exists(), "no chromium: apt-get install chromium (make test installs it as root)"
    with playwright.sync_playwright() as p:
        # the browser starts first: on a loaded machine it takes seconds, and so do the rig and the bridge
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        # free ports (the last of a repeated option counts): other runs on the machine may hold Rig's
        rig = Rig(tmp_path, *START, "--udp-port", "0", "--camera-port", "0", "--no-serial", "--view", "127.0.0.1:0",
                  "--duration", "300")  # ended by rig.stop()
        try:
            _run_and_stop(browser, rig, tmp_path, calibration)
        finally:
            browser.close()
            rig.stop()


def _run_and_stop(browser, rig, tmp_path, calibration):  # noqa: F811
    log = tmp_path / "run.csv"
    command = [*IP3D, "bridge", "--rig", rig.endpoints["udp"], "--fmu", str(ROOT / "build/fmus/LQRController.fmu"),
               "--camera", rig.endpoints["camera"], "--calibration", str(calibration), "--log", str(log),
               "--duration", "300", "--view", "127.0.0.1:0", *GENEROUS]  # ended by the Stop button
    bridge = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    output: list[str] = []
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(bridge.stdout, lines, output), daemon=True).start()
    try:
        url = _wait_for_line(lines, r"live view at (http://\S+)", bridge).group(1)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(url, wait_until="commit", timeout=WAIT_MS)  # the scripts load meanwhile; _wait sees them
        _wait(page, "ip3dView.state && ip3dView.state.state === 'running' && ip3dView.frames >= 1 && "
                    "ip3dView.drawn > 0", output)
        # the plots advance: newer records, drawn, the time axis scrolled with them
        first = page.evaluate("[ip3dView.lastTime, ip3dView.drawn, ip3dView.plots[0].chart.scales.x.max]")
        _wait(page, f"ip3dView.plots[0].chart.scales.x.max > {first[2] + 0.5}", output)
        second = page.evaluate("[ip3dView.lastTime, ip3dView.drawn, ip3dView.plots[0].chart.scales.x.max]")
        # (lastTime is read as a record arrives, the axis as it was last drawn: the axis can lag
        # the newest record by a frame, so the axis is compared with the axis)
        assert second[1] > first[1] and second[0] > first[0] and second[0] >= second[2]

        # a frame measured in the loop (frames before it, while the bridge waited for the start, are not logged)
        _wait(page, "ip3dView.frameMeta !== null && ip3dView.frameMeta.t > ip3dView.data[0][0]", output)
        meta, png, pixel = _frame(page)
        if os.environ.get("IP3D_SCREENSHOT"):
            page.screenshot(path=os.environ["IP3D_SCREENSHOT"])

        # the button's click event (a pointer click first waits for the page to be idle and stable,
        # which a loaded machine's software-drawn page may not be within seconds)
        page.dispatch_event("#stop", "click", timeout=WAIT_MS)
        bridge.wait(30)
        _wait(page, "ip3dView.closed", output)
        shown = page.evaluate("ip3dView.state")
        # the rig: its drives disabled and at 0 V, by DISABLE (not its watchdog). Its page, opened now,
        # gets the last 10 s of the rig's records (they end when the rod, no longer held, has fallen)
        rig_page = browser.new_page()
        rig_page.goto(rig.endpoints["view"], wait_until="commit", timeout=WAIT_MS)
        enabled = "ip3dView.data[ip3dView.layout.sent.indexOf('enabled')]"
        _wait(rig_page, f"ip3dView.data !== null && {enabled}.length > 0 && {enabled}[{enabled}.length - 1] === 0",
              output)
        applied = rig_page.evaluate("[ip3dView.layout.sent, ip3dView.data]")
    finally:
        if bridge.poll() is None:
            bridge.kill()
            bridge.wait()
    rig_output = rig.stop()
    text = "".join(output)
    assert bridge.returncode == 0, text
    assert "stopped: stopped by the view's Stop button; motors at 0 V and disabled" in text
    assert shown["state"] == "stopped" and shown["reason"] == "stopped by the view's Stop button" and shown["ok"]
    assert "watchdog" not in rig_output
    records = dict(zip(*applied))
    off = records["enabled"].index(0, records["enabled"].index(1))  # the first record after DISABLE
    assert all(records[name][k] == 0 for name in ("Vx", "Vy") for k in range(off, len(records["time"])))

    # the log is kept, and the frame the page showed is the one the log measured
    data = read_log(log)
    # (the run lasts as long as the page took to advance, 0.5 s or more: every cycle up to the
    # last record the page showed is in it, at the loop's 1 kHz)
    assert f"log written: {log}" in text
    shown_until = second[0]
    assert data["time"][-1] >= shown_until and len(data["time"]) >= 0.5 * 1000, (len(data["time"]), shown_until)
    _sphere_where_the_log_says(meta, png, pixel, data, calibration)


def _frame(page):
    """The newest frame the page shows: its detection (``meta``), the PNG it received and the
    canvas's pixels (RGBA) around the detected sphere's centre."""
    return page.evaluate("""async () => {
        const meta = ip3dView.frameMeta, blob = ip3dView.frameBlob;  // taken together, before any await
        const g = document.getElementById("frame").getContext("2d");
        const pixel = [];  // 8 points 5 px around the centre: within the sphere, mostly clear of the drawn axes
        for (let k = 0; k < 8; k++) {
          const u = meta.u / meta.step + 5 * Math.cos(k * Math.PI / 4), v = meta.v / meta.step + 5 * Math.sin(k * Math.PI / 4);
          pixel.push(Array.from(g.getImageData(Math.round(u), Math.round(v), 1, 1).data));
        }
        const bytes = new Uint8Array(await blob.arrayBuffer());
        let text = ""; for (const b of bytes) text += String.fromCharCode(b);
        return [meta, btoa(text), pixel];
    }""")


def _sphere_where_the_log_says(meta, png, pixel, data, calibration_path):
    from ip3d.cosim.vision.angles import tilt_angles
    from ip3d.cosim.vision.calibration import Calibration
    from ip3d.cosim.vision.detect import SphereDetector
    from ip3d.hardware_io.bridge import _model_default

    image = cv2.imdecode(np.frombuffer(base64.b64decode(png), np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (600, 800) and meta["found"] and meta["step"] == 1
    found = SphereDetector().detect(image)  # a detector of our own, on the pixels the page got
    assert found.found and abs(found.u - meta["u"]) < 0.5 and abs(found.v - meta["v"]) < 0.5
    # the canvas shows the frame's bright grey sphere there (an axis drawn over it colours a few points)
    assert sum(r == g == b and r > 150 for r, g, b, _ in pixel) >= 5, pixel
    # the log's row that measured this frame: the frame's arrival is its time minus its age
    seen = data["time"] - data["frame_age"]
    row = int(np.argmin(np.abs(seen - meta["t"])))
    assert abs(seen[row] - meta["t"]) < 1e-6, "no cycle of the log measured the frame the page showed"
    X, Y = Calibration.from_json(calibration_path).to_world(found.u, found.v)
    tilt = tilt_angles(float(X), float(Y), data["x_m"][row], data["y_m"][row], _model_default("l", "", ""))
    assert abs(tilt.psi - data["psi_m"][row]) < 2e-3 and abs(tilt.theta - data["theta_m"][row]) < 2e-3
