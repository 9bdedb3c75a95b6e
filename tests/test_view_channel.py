"""The live view's ring buffer (shared memory between the loop and the server), the
server's figures, its address option and the HTML report of plot-log --html."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from ip3d.hardware_io.options import OptionError
from ip3d.hardware_io.view import parse_address
from ip3d.hardware_io.view.channel import ViewChannel, ViewReader
from ip3d.hardware_io.view.server import HISTOGRAM_BIN_S, PLOT_RATE_HZ, Histogram, Hub
from tests.conftest import ROOT

COLUMNS = ["time", "period", "deadline_miss", "sensor_to_command", "psi_m"]


def rows(start: int, count: int, dt: float = 1e-3) -> list:
    return [[k * dt, dt, float(k % 100 == 0), 5e-4, k] for k in range(start, start + count)]


def test_records_come_out_in_order_and_an_overrun_is_counted_not_misread():
    channel = ViewChannel(COLUMNS, capacity=64)
    reader = ViewReader(channel.fd)
    for row in rows(0, 50):
        channel.publish(row)
    got = reader.records()
    assert got[:, 4].tolist() == list(range(50)) and reader.lost == 0
    for row in rows(50, 200):  # more than the ring holds before the reader comes back
        channel.publish(row)
    got = reader.records()
    assert got[:, 4].tolist() == list(range(250 - 64, 250))  # the newest, whole, in order
    assert reader.lost == 200 - 64
    assert len(reader.records()) == 0
    channel.close()


def test_the_stop_flag_the_state_and_a_frame_pass_between_the_sides():
    channel = ViewChannel(COLUMNS)
    reader = ViewReader(channel.fd)
    assert not channel.publish(rows(0, 1)[0])
    reader.ask_stop()
    assert channel.publish(rows(1, 1)[0]) and channel.stop_asked()
    channel.set_state("running")
    channel.say("bridge: running at 1000 Hz")
    state = reader.state()
    assert state["state"] == "running" and state["messages"] == ["bridge: running at 1000 Hz"]
    assert reader.state() is None  # unchanged
    channel.set_state("stopped", "end of the run (5 s)", True)
    assert reader.state()["reason"] == "end of the run (5 s)"
    image = np.random.default_rng(1).integers(0, 255, (600, 800), dtype=np.uint8)
    channel.offer_frame(1.0, image, True, 400.5, 300.25, (360, 441, 260, 341))
    assert reader.frame() is None  # no page watching: the loop copies no frame
    reader.watched(1)
    channel.offer_frame(1.0, image, True, 400.5, 300.25, (360, 441, 260, 341))
    channel.offer_frame(1.1, image * 0, False, math.nan, math.nan)  # within FRAME_INTERVAL_S: not taken
    meta, shown = reader.frame()
    assert (meta["t"], meta["found"], meta["u"], meta["v"], meta["step"]) == (1.0, True, 400.5, 300.25, 1)
    assert meta["window"] == [360, 441, 260, 341] and np.array_equal(shown, image)
    assert reader.frame() is None
    assert not reader.closing
    channel.close()
    assert reader.closing  # the server's mapping outlives the writer's


def test_a_frame_larger_than_the_slot_is_shown_subsampled():
    channel = ViewChannel(COLUMNS)
    reader = ViewReader(channel.fd)
    reader.watched(1)
    image = np.zeros((2160, 3840), np.uint8)
    image[::2, ::2] = 7
    channel.offer_frame(0.0, image, False, math.nan, math.nan)
    meta, shown = reader.frame()
    assert meta["step"] == 2 and shown.shape == (1080, 1920) and (shown == 7).all()
    channel.close()


def test_the_hub_counts_every_record_and_thins_only_what_it_plots():
    channel = ViewChannel(COLUMNS)
    reader = ViewReader(channel.fd)
    layout = {"columns": COLUMNS, "sent": ["time", "psi_m"],
              "stats": {"period": "period", "miss": "deadline_miss", "latency": "sensor_to_command"}}
    hub = Hub(reader, layout)
    periods = np.random.default_rng(2).uniform(0.9e-3, 1.6e-3, 3000)
    for k in range(3000):
        channel.publish([k * 1e-3, periods[k], float(periods[k] > 1.5e-3), 4e-4 + k * 1e-7, k])
        if k % 700 == 0:
            hub.poll()
    hub.poll()
    stats = hub.stats()
    assert stats["cycles"] == 3000 and stats["late"] == int((periods > 1.5e-3).sum())
    expected = np.percentile(periods[1:], 99)  # the first record's period is not one (no cycle before it)
    assert abs(stats["period_p99_ms"] / 1e3 - expected) <= 2 * HISTOGRAM_BIN_S
    times = [t for _, batch in hub.batches for t in batch[0]]
    assert len(times) == 3 * PLOT_RATE_HZ and times == sorted(times)  # PLOT_RATE_HZ a second of the 3 s
    channel.close()


def test_histogram_percentiles():
    h = Histogram()
    assert math.isnan(h.percentile(0.99))
    h.add(np.array([1e-3] * 99 + [20e-3, math.nan]))
    # the upper edge of the value's bin: never below it, at most one bin above
    assert 0 <= h.percentile(0.5) - 1e-3 <= HISTOGRAM_BIN_S * 1.0001
    assert 0 <= h.percentile(1.0) - 20e-3 <= HISTOGRAM_BIN_S * 1.0001


@pytest.mark.parametrize("text, expected", [("8080", ("127.0.0.1", 8080)), ("0.0.0.0:0", ("0.0.0.0", 0)),
                                            ("[::1]:9000", ("::1", 9000))])
def test_view_address(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", ["", "host:", "host:http", "70000", "-1"])
def test_view_address_refused(text):
    with pytest.raises(OptionError, match="--view"):
        parse_address(text)


def test_a_port_in_use_is_refused_before_the_bridge_connects(tmp_path):
    import socket

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    try:
        completed = subprocess.run([sys.executable, "-m", "ip3d.cli", "bridge", "--rig", "udp://127.0.0.1:9",
                                    "--voltage-steps", "0.1:1:0", "--view", str(port), "--log",
                                    str(tmp_path / "run.csv")], cwd=ROOT, capture_output=True, text=True, timeout=60)
    finally:
        taken.close()
    assert completed.returncode == 2, completed.stderr
    assert f"--view {port}: cannot listen there" in completed.stderr
    assert not (tmp_path / "run.csv").exists()  # refused before the log was opened


def test_plot_log_html_is_one_self_contained_file_of_every_signal(tmp_path):
    from ip3d.cosim.results import write_csv

    t = np.arange(0, 2, 1e-3)
    columns = {"time": t, "psi": 0.01 * np.sin(t), "x": np.where(t > 1, np.nan, t), "Vx": np.cos(t)}
    write_csv(tmp_path / "run.csv", columns, {"time": "s", "psi": "rad", "x": "m", "Vx": "V"})
    completed = subprocess.run([sys.executable, "-m", "ip3d.cli", "plot-log", str(tmp_path / "run.csv"), "--html"],
                               cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert completed.returncode == 0, completed.stderr
    page = (tmp_path / "run.html").read_text()
    assert not re.search(r"""<(script|link|img)[^>]+(src|href)=""", page)  # nothing loaded from elsewhere
    assert "Permission is hereby granted" in page  # uPlot's license travels with it
    data = json.loads(re.search(r"const RUN = (.*?);</script>", page).group(1))
    assert [s["name"] for s in data["signals"]] == ["psi", "x", "Vx"]
    assert [s["unit"] for s in data["signals"]] == ["rad", "m", "V"]
    assert len(data["time"]) == len(t) and data["signals"][1]["values"][1500] is None  # NaN: a gap
    assert data["signals"][0]["values"][1000] == pytest.approx(0.01 * math.sin(t[1000]))


def test_plot_log_html_thins_a_long_run_to_its_extremes(tmp_path):
    from ip3d.hardware_io.view.html_report import MAX_POINTS, write_html

    n = 3 * MAX_POINTS
    values = np.zeros(n)
    values[123_457] = 5.0  # one spike
    k = write_html({"time": np.arange(n) * 1e-3, "v": values}, {"v": "V"}, tmp_path / "long.html", "long")
    page = (tmp_path / "long.html").read_text()
    data = json.loads(re.search(r"const RUN = (.*?);</script>", page).group(1))
    assert k == 6 and len(data["time"]) == 2 * (n // k) and max(data["signals"][0]["values"]) == 5.0
    assert "minimum and maximum of every 6" in page
