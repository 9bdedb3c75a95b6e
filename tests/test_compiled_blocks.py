"""The compiled blocks of the stepping loop (cosim/stepper.c) against their Python twins.

Systems of blocks only (no FMU): a Python source drives every block the loop compiles
(sample-and-hold with latency, noise and quantization, setpoints, a pulse, the fall limit)
and a sampled Python block; the Python master (the specification) and the compiled loop
must give the same rows bit for bit, end the same way, and the sampled block is called only
at its own instants.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ip3d.cosim.blocks import Block, FallMonitor, PulseDisturbance, SampledSensor, SampleHold, SetpointSchedule
from ip3d.cosim.master import Connection, SimulationError, System, simulate
from ip3d.cosim.stepper import simulate_compiled


class Source(Block):
    """psi, theta: sines (a NaN from ``nan_at`` [s] on); x, y: ramps."""

    def __init__(self, nan_at: float | None = None):
        self.name, self.nan_at = "source", nan_at
        self.inputs, self.outputs = [], ["psi", "theta", "x", "y"]
        self.units, self.feedthrough = {}, {o: set() for o in self.outputs}

    def set_inputs(self, t, inputs):
        pass

    def get_outputs(self, t):
        value = math.nan if self.nan_at is not None and t >= self.nan_at else 0.3 * math.sin(7.0 * t)
        return {"psi": value, "theta": 0.2 * math.cos(5.0 * t), "x": 0.01 * t - 0.003, "y": -0.02 * t}


class Sink(Block):
    """Takes measurements (no feedthrough), outputs nothing: what the controller is to the sensors."""

    def __init__(self, inputs):
        self.name, self.inputs, self.outputs, self.units, self.feedthrough = "sink", list(inputs), [], {}, {}

    def set_inputs(self, t, inputs):
        pass

    def get_outputs(self, t):
        return {}


class CountingSampler(Block):
    """A sampled Python block: the running count of samples taken, released at its latency."""

    held_between_samples = True

    def __init__(self, period, latency, timeout=None):
        self.name, self.hold, self.limit = "sampler", SampleHold(period, latency), timeout
        self.inputs, self.outputs, self.units = ["u"], ["count", "last_u", "previous_t"], {}
        self.feedthrough = {o: {"u"} for o in self.outputs}
        self.calls = 0

    def timeout(self):
        return None if self.limit is None else (self._good, self.limit)

    def start(self, t0):
        self.hold.start(t0)
        self._held, self._taken, self._previous, self._good = None, 0, math.nan, t0

    def set_inputs(self, t, inputs):
        self._u = inputs["u"]

    def _take(self, sample_time):
        self._taken += 1
        return {"count": float(self._taken), "last_u": self._u, "previous_t": self._previous}

    def get_outputs(self, t):
        self.calls += 1
        for sampled, value in self.hold.update(t, self._take):
            self._held, self._good = value, sampled if value["last_u"] < 0.25 else self._good
        from ip3d.cosim.blocks import RunStopped

        if self.limit is not None and t - self._good > self.limit:
            raise RunStopped(self.name, t, "lost tracking", f"no good sample since {self._good:.3f} s")
        return dict(self._held)

    def step(self, t, h):
        self._previous = float(t)


def _system(nan_at=None, fall_deg=30.0, sampler=None):
    source = Source(nan_at)
    camera = SampledSensor("camera", {"psi": "psi_m", "theta": "theta_m"}, 1 / 123, 0.00813,
                           noise={"psi": 0.001, "theta": 0.002}, quantum={"psi": 1e-3}, seed=5)
    encoders = SampledSensor("encoders", {"x": "x_m", "y": "y_m"}, 1e-3, 0.0, noise={"x": 1e-4},
                             quantum={"x": 2e-5, "y": 1e-5}, seed=6)
    setpoints = SetpointSchedule("setpoints", {"x_ref": 0.0, "y_ref": 0.0},
                                 [(0.3, {"x_ref": 0.05}), (0.1, {"y_ref": -0.02, "x_ref": 0.01}), (0.3, {"y_ref": 0.5})])
    pulse = PulseDisturbance("pulse", 2.5, 0.1234, 0.0501)
    fall = FallMonitor("fall", fall_deg)
    blocks = [source, camera, encoders, setpoints, pulse, fall]
    measured = ["psi_m", "theta_m", "x_m", "y_m", "x_ref", "y_ref", "pulsed"]
    if sampler is not None:
        blocks.append(sampler)
        measured += ["count", "last_u", "previous_t"]
    sink = Sink(measured)
    c = [Connection("source", "psi", "camera", "psi"), Connection("source", "theta", "camera", "theta"),
         Connection("source", "x", "encoders", "x"), Connection("source", "y", "encoders", "y"),
         Connection("source", "x", "pulse", "u"), Connection("source", "psi", "fall", "psi"),
         Connection("source", "theta", "fall", "theta"), Connection("pulse", "y", "sink", "pulsed")]
    c += [Connection(block, port, "sink", port) for block, port in
          (("camera", "psi_m"), ("camera", "theta_m"), ("encoders", "x_m"), ("encoders", "y_m"),
           ("setpoints", "x_ref"), ("setpoints", "y_ref"))]
    if sampler is not None:
        c += [Connection("source", "psi", "sampler", "u")] + [Connection("sampler", p, "sink", p) for p in sampler.outputs]
    return System({b.name: b for b in blocks + [sink]}, c)


def _run(master, system, duration, step):
    try:
        return master(system, duration, step), None
    except SimulationError as error:
        return error.result, error.error


def _identical(a, b):
    return (list(a.columns) == list(b.columns) and np.array_equal(a.time, b.time)
            and all(np.array_equal(a.columns[k], b.columns[k], equal_nan=True) for k in a.columns)
            and (a.complete, a.outcome, a.reason) == (b.complete, b.outcome, b.reason))


@pytest.mark.parametrize("step", [1e-3, 3.7e-3, 0.02])  # steps finer and coarser than the camera's frames
def test_compiled_blocks_give_the_python_masters_rows(step):
    python, _ = _run(simulate, _system(), 0.6, step)
    compiled, _ = _run(simulate_compiled, _system(), 0.6, step)
    assert python.complete and _identical(python, compiled)
    # the blocks did what they say (so the comparison is not of two empty runs)
    assert len(np.unique(python["camera.psi_m"])) > 10 and python["setpoints.y_ref"][-1] == 0.5
    assert np.nanmax(python["pulse.y"] - python["source.x"]) == 2.5


def test_the_fall_limit_ends_both_runs_at_the_same_row_with_the_same_reason():
    python, _ = _run(simulate, _system(fall_deg=15.0), 1.0, 1e-3)
    compiled, _ = _run(simulate_compiled, _system(fall_deg=15.0), 1.0, 1e-3)
    assert python.outcome == "fell" and "beyond the fall limit of 15 deg" in python.reason
    assert _identical(python, compiled)
    nan, _ = _run(simulate_compiled, _system(nan_at=0.2, fall_deg=90.0), 1.0, 1e-3)
    assert nan.outcome == "fell" and nan.time[-1] == pytest.approx(0.2)  # a NaN is beyond any limit


def test_a_value_that_cannot_be_quantized_fails_both_runs_alike():
    # without the fall limit (which would stop the run at the first NaN, before the camera's next frame)
    system = _system(nan_at=0.1, fall_deg=90.0)
    del system.blocks["fall"]
    system.connections = [c for c in system.connections if c.target != "fall"]
    python, python_error = _run(simulate, system, 0.5, 1e-3)
    system = _system(nan_at=0.1, fall_deg=90.0)
    del system.blocks["fall"]
    system.connections = [c for c in system.connections if c.target != "fall"]
    compiled, compiled_error = _run(simulate_compiled, system, 0.5, 1e-3)
    assert python.outcome == "failed" and "psi = nan is not a finite number: it cannot be quantized" in python.reason
    assert str(python_error) == str(compiled_error) and _identical(python, compiled)


@pytest.mark.parametrize("latency", [0.0, 0.005])
def test_a_sampled_python_block_is_called_at_its_instants_only(latency):
    python_sampler, compiled_sampler = CountingSampler(0.01, latency), CountingSampler(0.01, latency)
    python, _ = _run(simulate, _system(sampler=python_sampler), 0.5, 1e-3)
    compiled, _ = _run(simulate_compiled, _system(sampler=compiled_sampler), 0.5, 1e-3)
    assert python.complete and _identical(python, compiled)
    assert python_sampler.calls == 501  # the Python master asks every step
    # 51 samples (t = 0, 0.01, ..., 0.5); with latency, 49 more instants: the releases at 0.015 ... 0.495
    assert compiled_sampler.calls == (51 if latency == 0 else 100)
    assert np.nanmax(python["sampler.previous_t"]) > 0.4  # it saw the step before each sample


def test_a_sampled_python_blocks_timeout_ends_both_runs_alike():
    python, _ = _run(simulate, _system(sampler=CountingSampler(0.01, 0.0, timeout=0.03)), 1.0, 1e-3)
    compiled, _ = _run(simulate_compiled, _system(sampler=CountingSampler(0.01, 0.0, timeout=0.03)), 1.0, 1e-3)
    assert python.outcome == "lost tracking" and _identical(python, compiled)


def test_the_sink_gets_the_same_rows(tmp_path):
    from ip3d.cosim.results import CsvStream

    texts = []
    for master in (simulate, simulate_compiled):
        stream = CsvStream(tmp_path / f"{master.__name__}.csv")
        master(_system(), 2.5, 1e-3, sink=stream)
        stream.close()
        texts.append(stream.path.read_text())
    assert texts[0] == texts[1] and len(texts[0].splitlines()) == 2502
