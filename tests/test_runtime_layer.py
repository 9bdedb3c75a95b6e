"""The one runtime layer (issue 14): FmuBlock for every FMU we run, one sample-and-hold
schedule for the sampled sensors, vision failures as BlockErrors that keep the run."""
from __future__ import annotations

import math
import re
from fractions import Fraction

import numpy as np
import pytest

from ip3d.cosim.blocks import BlockError, FmuBlock, SampledSensor, SampleHold, SetpointSchedule
from ip3d.cosim.design.linearize import linearize_fmu
from ip3d.cosim.master import Connection, SimulationError, System, simulate
from ip3d.cosim.results import CsvStream
from ip3d.cosim.vision.camera import Camera
from tests.test_hostile_cosim import csv_rows, simulate_cli, strict_json, write

ROD = 0.5  # [m] the vision sensor's default rod length


# ---- one sample-and-hold schedule ----

def exact_first_point_at_or_after(time: Fraction, step: Fraction) -> int:
    """Index of the first communication point k * step >= time, in exact arithmetic."""
    return math.ceil(time / step)


# 10/s, 50/s and 125/s at 1 ms put sample and release times on points that rounding alone
# would move to the next point (checked: with a tick of 0 they fail)
@pytest.mark.parametrize("rate, latency, step", [(123, Fraction(1, 123), Fraction(1, 1000)),
                                                 (123, Fraction(813, 100000), Fraction(1, 1000)),
                                                 (100, Fraction(0), Fraction(1, 2000)),
                                                 (1000, Fraction(0), Fraction(1, 1000)),
                                                 (10, Fraction(0), Fraction(1, 1000)),
                                                 (50, Fraction(1, 50), Fraction(1, 1000)),
                                                 (125, Fraction(3, 1000), Fraction(1, 1000))])
def test_samples_are_taken_and_released_at_the_first_point_at_or_after_their_time(rate, latency, step):
    hold = SampleHold(1.0 / rate, float(latency))
    hold.start(0.0)
    taken, released = [], {}  # taken[n]: point index where sample n was taken; released[n]: where released
    points = 2 * int(1 / step) + 1  # two seconds: sample times fall on points at 1 s and 2 s
    for k in range(points):
        for _, n in hold.update(k * float(step), lambda sampled: taken.append(k) or len(taken) - 1):
            released[n] = k
    for n in range(len(taken)):
        due = Fraction(n, rate)
        assert taken[n] == exact_first_point_at_or_after(due, step), n
        if n > 0 and n in released:  # the last samples are still on their way at the end
            assert released[n] == exact_first_point_at_or_after(due + latency, step), n
    assert len(released) >= len(taken) - 2 and released[0] == 0  # the start-up reading: the output from t0 on
    assert taken[rate] == exact_first_point_at_or_after(Fraction(1), step)  # on the point at 1 s, not the next


def test_the_schedule_refuses_what_is_not_a_period_or_a_latency():
    for period, latency, message in ((0.0, 0.0, "period must be finite and > 0"),
                                     (math.inf, 0.0, "period must be finite and > 0"),
                                     (0.01, -1e-3, "latency must be finite and >= 0"),
                                     (0.01, math.nan, "latency must be finite and >= 0")):
        with pytest.raises(ValueError, match=f"camera: {message}"):
            SampleHold(period, latency, "camera")
        with pytest.raises(ValueError, match=f"camera: {message}"):
            SampledSensor("camera", {"u": "y"}, period, latency)


class _Upright:
    """A calibration that maps every image point to the cart: the rod upright (psi = theta = 0)."""

    def __init__(self, fail_at_call: int | None = None):
        self.calls, self.fail_at_call = 0, fail_at_call

    def to_world(self, u, v):
        self.calls += 1
        if self.calls == self.fail_at_call:
            raise RuntimeError("the calibration broke")
        return 0.0, 0.0


def _vision_system(sensor, extra=None):
    """The sphere upright at the table's centre; ``psi`` a ramp (the truth the sensor reports)."""
    ramp = [(k * 1e-3, {"psi": k * 1e-3}) for k in range(1, 1001)]
    scene = SetpointSchedule("plant", {"X_B": 0.0, "Y_B": 0.0, "Z_B": ROD, "x": 0.0, "y": 0.0, "psi": 0.0,
                                       "theta": 0.0}, ramp)
    blocks = {"plant": scene, "camera": sensor, **(extra or {})}
    connections = [Connection("plant", port, "camera", port) for port in scene.outputs]
    return System(blocks, connections)


def test_the_vision_sensor_and_the_sampled_sensor_share_one_schedule():
    from ip3d.cosim.vision.sensor import VisionSensor

    camera = Camera()
    latency = 0.00813
    vision = VisionSensor("camera", camera, _Upright(), rod_length=ROD, latency=latency, seed=1)
    sampled = SampledSensor("sampled", {"psi": "psi_m"}, 1.0 / camera.frame_rate, latency)
    system = _vision_system(vision, {"sampled": sampled})
    system.connections.append(Connection("plant", "psi", "sampled", "psi"))
    result = simulate(system, 0.3, 1e-3)
    assert np.all(result["camera.vision_ok"] == 1.0)
    # psi_true is the ramp at each released frame's exposure: the same samples, released at
    # the same points, as the sampled sensor's
    np.testing.assert_array_equal(result["camera.psi_true"], result["sampled.psi_m"])
    assert len(np.unique(result["sampled.psi_m"])) == vision.frames - 1  # the last frame is not yet released


# ---- a vision failure is a BlockError: the run so far is kept ----

def test_a_vision_failure_mid_run_keeps_the_streamed_rows_and_names_block_frame_and_time(tmp_path):
    from ip3d.cosim.vision.sensor import VisionSensor

    sensor = VisionSensor("camera", Camera(), _Upright(fail_at_call=20), rod_length=ROD, seed=1)
    stream = CsvStream(tmp_path / "run.csv")
    with pytest.raises(SimulationError) as caught:
        simulate(_vision_system(sensor), 1.0, 1e-3, sink=stream)
    stream.close()
    error = caught.value.error
    assert isinstance(error, BlockError)
    # frame 19 is exposed at 19/123 s = 0.15447 s and taken at the first point after it
    assert (error.block, error.call) == ("camera", "frame 19 (exposed at t = 0.154472 s)")
    assert error.time == pytest.approx(0.155) and error.detail == "RuntimeError: the calibration broke"
    partial = caught.value.result
    assert partial.outcome == "failed" and partial.time[-1] == pytest.approx(0.154)
    rows = csv_rows(stream.path)
    assert len(rows) == 155 and rows[-1, 0] == pytest.approx(0.154)


def test_ip3d_simulate_keeps_the_csv_of_a_vision_failure_and_says_where(capsys, tmp_path, systems, monkeypatch):
    import ip3d.cosim.vision.sensor as sensor_module

    original, calls = sensor_module.tilt_angles, [0]

    def breaks_at_frame_19(*args, **kwargs):  # the angles of the 20th frame with the sphere found
        calls[0] += 1
        if calls[0] == 20:
            raise ZeroDivisionError("float division by zero")
        return original(*args, **kwargs)

    monkeypatch.setattr(sensor_module, "tilt_angles", breaks_at_frame_19)
    scenario = write(tmp_path, 'system = "LQRLoop"\nduration = 0.5\n[sensor]\nkind = "vision"\n')
    status, out, err, results = simulate_cli(capsys, tmp_path, scenario)
    assert status == 1
    assert re.search(r"s: failed: camera: frame 19 \(exposed at t = 0\.154472 s\) failed at t = 0\.155 s: "
                     r"ZeroDivisionError: float division by zero \(results up to t = 0\.154 s kept in "
                     + re.escape(str(results / "s.csv")) + r"\)", err), err
    assert "error: scenario(s) not successful: s (failed)" in err
    entry = strict_json(results / "summary.json")["s"]
    assert entry["outcome"] == "failed" and entry["simulated_s"] == pytest.approx(0.154)
    assert "camera: frame 19" in entry["reason"]
    rows = csv_rows(results / "s.csv")
    assert len(rows) == 155 and rows[-1, 0] == pytest.approx(0.154)


# ---- FmuBlock: each instance keeps its own FMU's messages ----

def test_each_fmu_block_reports_its_own_fmus_messages(fmu_paths):
    first, second = FmuBlock("first", fmu_paths["Rig"]), FmuBlock("second", fmu_paths["Rig"])
    first.start(0.0)
    second.start(0.0)
    try:
        with pytest.raises(BlockError) as caught:
            first.set_inputs(0.0, {"Vx": math.nan})
        assert (caught.value.block, caught.value.call) == ("first", "fmi2SetReal")
        assert "not finite" in caught.value.detail  # the shell's message, through this block's logger
        assert second.failure("fmi2DoStep", 0.0, "no message").detail == "no message"  # none went to the other
        second.step(0.0, 1e-3)  # the other instance runs on
    finally:
        first.stop()
        second.stop()


def test_linearization_runs_on_the_fmu_block(fmu_paths):
    with pytest.raises(ValueError, match=r"linearize \(Rig\.fmu\): no variable 'no_such_parameter'"):
        linearize_fmu(fmu_paths["Rig"], parameters={"no_such_parameter": 1.0})
    block = FmuBlock("rig", fmu_paths["Rig"])
    block.start(0.0)
    try:  # the design's A column of psi: d(psi_dot, psi_dot_dot)/d psi = (0, g / l)
        column = block.jacobian(0.0, ["der(pendulum.psi)", "der(pendulum.psi_dot)"], ["pendulum.psi"])
    finally:
        block.stop()
    A, _ = linearize_fmu(fmu_paths["Rig"])
    np.testing.assert_array_equal(column[:, 0], A[:2, 0])
    assert column[1, 0] == pytest.approx(9.81 / 0.5)
