"""The blocks the co-simulation master steps: FMUs and Python blocks, one port interface.

Every block has named ``inputs`` and ``outputs`` (with ``units``), a ``feedthrough`` map
(output -> the inputs it depends on at the same instant, which orders a macro step), and
these calls::

    block.start(t0)                  # after parameters: initialize
    block.set_inputs(t, inputs)      # inputs (dict) at t
    outputs = block.get_outputs(t)   # outputs (dict) at t
    block.step(t, h)                 # advance from t to t + h with the inputs held
    block.stop()

A failing FMU call raises :class:`BlockError` naming the block, the call and the time.
This module is the runtime layer of the project: :class:`FmuBlock` runs every FMU (the
master, the sweeps, the linearization, the bridge and the virtual rig), and
:class:`SampleHold` is the one sample-and-hold schedule of the sampled sensors.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections import deque
from pathlib import Path

import numpy as np

__all__ = ["BlockError", "RunStopped", "Block", "FmuBlock", "SampleHold", "SampledSensor", "SetpointSchedule",
           "PulseDisturbance", "FallMonitor", "unquantizable"]


class BlockError(RuntimeError):
    """A block failed: ``block``, ``call`` and simulated ``time`` say where."""

    def __init__(self, block: str, call: str, time: float, detail: str):
        self.block, self.call, self.time, self.detail = block, call, time, detail
        super().__init__(f"{block}: {call} failed at t = {time:.6g} s: {detail}")


class RunStopped(Exception):
    """A block ended the run on purpose: the rod fell, the camera lost the sphere.

    ``outcome`` is a short name of what happened (``"fell"``, ``"lost tracking"``),
    ``reason`` a sentence with the values and the limit, ``time`` the simulated time [s].
    """

    def __init__(self, block: str, time: float, outcome: str, reason: str):
        self.block, self.time, self.outcome, self.reason = block, time, outcome, reason
        super().__init__(f"{block}: {reason}")


class Block:
    """Defaults of the block interface; ``bind_inputs``/``bind_outputs`` give the master
    positional accessors (an FMU overrides them with preallocated FMI buffers)."""

    inputs: list = []
    outputs: list = []
    # True for a block whose outputs change only at the instants its ``hold`` (a SampleHold)
    # takes or releases a sample, or when its ``timeout()`` is due, and whose ``step`` keeps
    # only the inputs of t: the compiled loop (ip3d.cosim.stepper) calls it only at those instants
    held_between_samples = False

    def start(self, t0: float) -> None:
        pass

    def step(self, t: float, h: float) -> None:
        pass

    def stop(self) -> None:
        pass

    def bind_inputs(self, names: list):
        """A function ``set(t, values)`` setting the inputs ``names`` from a sequence."""
        def set_values(t, values):
            self.set_inputs(t, dict(zip(names, values)))
        return set_values

    def bind_outputs(self):
        """A function ``get(t)`` returning all outputs as a sequence in ``outputs`` order."""
        outputs = self.outputs

        def get_values(t):
            result = self.get_outputs(t)
            return [result[name] for name in outputs]
        return get_values


class FmuBlock(Block):
    """An FMU instantiated for Co-Simulation with FMPy.

    The runtime layer of every FMU we run: the co-simulation master, ``ip3d sweep``, the
    linearization (:mod:`ip3d.cosim.design.linearize`), the bridge's controller and the virtual rig's
    plant. Each instance has its own FMI callbacks, whose logger keeps the FMU's last
    messages; every failing FMI call raises :class:`BlockError` through :meth:`failure`,
    with those messages as its detail.

    Parameters
    ----------
    name : str
        Instance name in the system.
    path : path
        The ``.fmu`` file.
    parameters : dict, optional
        Start values set before initialization (parameters, exact state starts, inputs).
    tolerance : float, optional
        Integrator tolerance passed to ``fmi2SetupExperiment``.
    """

    def __init__(self, name: str, path: Path, parameters: dict | None = None, tolerance: float | None = None):
        from fmpy import read_model_description

        self.name, self.path = name, Path(path)
        self.parameters = dict(parameters or {})
        self.tolerance = tolerance
        try:
            md = read_model_description(str(path))
        except Exception as error:  # FMPy raises what zipfile and lxml raise, or a bare Exception
            raise ValueError(f"{name} ({self.path.name}): not a readable FMU ({type(error).__name__}: {error})") from None
        self.model_description = md
        self.variables = {v.name: v for v in md.modelVariables}
        unknown = [p for p in self.parameters if p not in self.variables]
        if unknown:
            raise ValueError(f"{name} ({self.path.name}): no variable {', '.join(map(repr, unknown))}")
        self.inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self.units = {v.name: v.unit or "" for v in md.modelVariables}
        self.feedthrough = {}
        for unknown_ in md.outputs:
            deps = unknown_.dependencies
            if deps is None:  # not declared: assume it depends on every input
                self.feedthrough[unknown_.variable.name] = set(self.inputs)
            else:
                self.feedthrough[unknown_.variable.name] = {d.name for d in deps if d.causality == "input"}
        self._fmu = None
        self._messages: deque[str] = deque(maxlen=20)
        self._workdir = None
        self._input_names: list[str] = []
        self._input_refs: list[int] = []
        self._output_refs = [self.variables[n].valueReference for n in self.outputs]

    def start_value_problem(self, name: str, value) -> str | None:
        """Why ``value`` cannot be the start value of variable ``name`` (None if it can).

        Checks that the value is a finite number within the ``min`` and ``max`` the model
        description declares (on the variable or its declared type).
        """
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{name} = {value!r} is not a number"
        if not math.isfinite(value):
            return f"{name} = {value} is not finite"
        variable = self.variables[name]
        declared = variable.declaredType
        for bound, text in (("min", "below its minimum"), ("max", "above its maximum")):
            limit = getattr(variable, bound, None)
            if limit is None and declared is not None:
                limit = getattr(declared, bound, None)
            if limit is None:
                continue
            if (value < float(limit)) if bound == "min" else (value > float(limit)):
                return f"{name} = {value:g} is {text} {float(limit):g} ({self.path.name}, modelDescription.xml)"
        return None

    # ---- errors ----
    def failure(self, call: str, t: float, fallback: str) -> BlockError:
        """The :class:`BlockError` of a failed FMI ``call`` at ``t`` [s].

        Its detail is what the FMU logged (its last 20 messages), else ``fallback`` (what
        FMPy or the caller knows: "fmi2DoStep failed with status 3 (error)").
        """
        return BlockError(self.name, call, t, "; ".join(self._messages) or fallback)

    def _call(self, call: str, t: float, function, *args, **kwargs):
        """``function(*args, **kwargs)``; an exception becomes :meth:`failure` of ``call``."""
        try:
            return function(*args, **kwargs)
        except Exception as error:  # FMPy raises a bare Exception (or FMICallException) on an error status
            raise self.failure(call, t, str(error)) from None

    # ---- life cycle ----
    def check_start_values(self, t0: float) -> None:
        """Raise :class:`BlockError` if a value of ``parameters`` cannot be a start value."""
        problems = [p for p in (self.start_value_problem(n, v) for n, v in self.parameters.items()) if p]
        if problems:
            raise BlockError(self.name, "fmi2SetReal (parameters)", t0, "; ".join(problems))

    def start(self, t0: float) -> None:
        if self.model_description.coSimulation is None:
            raise BlockError(self.name, "load", t0, f"{self.path.name} has no Co-Simulation interface")
        self.check_start_values(t0)
        try:
            self._instantiate(t0)
            self.initialize(t0)
        except BaseException:  # a half-started FMU: free what exists, remove its folder
            self.stop()
            raise

    def _instantiate(self, t0: float) -> None:
        """Extract the FMU, load its library and ``fmi2Instantiate`` it with this block's callbacks.

        Not ``fmpy.instantiate_fmu``: given a logger, it registers the callbacks with FMPy's
        native logger proxy, which has one target for the whole process (the last FMU
        instantiated would receive every FMU's messages, or a freed one: DEVELOPERS.md);
        without one it uses FMPy's default callbacks, which print the messages instead of
        keeping them for the error.
        """
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        md = self.model_description
        self._workdir = tempfile.mkdtemp(prefix=f"ip3d-{self.name}-")
        try:
            unzipdir = extract(str(self.path), self._workdir)
        except Exception as error:
            raise BlockError(self.name, "extract", t0, f"{self.path.name}: {error}") from None
        cwd = os.getcwd()
        try:
            fmu = self._call("load", t0, FMU2Slave, guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        finally:  # FMPy changes into the library's folder and stays there when loading fails
            os.chdir(cwd)
        self._callbacks = _logging_callbacks(self._messages)  # kept alive as long as the instance
        try:
            self._call("fmi2Instantiate", t0, fmu.instantiate, callbacks=self._callbacks)
        except BlockError:
            fmu.freeLibrary()
            raise
        self._fmu = fmu

    def initialize(self, t0: float) -> None:
        """Set up the experiment at ``t0``, set ``parameters`` and initialize.

        After ``fmi2Instantiate`` (:meth:`start`) or ``fmi2Reset`` (a reused instance).
        """
        self._call("fmi2SetupExperiment", t0, self._fmu.setupExperiment, tolerance=self.tolerance, startTime=t0)
        if self.parameters:
            refs = [self.variables[n].valueReference for n in self.parameters]
            self._call("fmi2SetReal (parameters)", t0, self._fmu.setReal, refs, [float(v) for v in self.parameters.values()])
        self._call("fmi2EnterInitializationMode", t0, self._fmu.enterInitializationMode)
        self._call("fmi2ExitInitializationMode", t0, self._fmu.exitInitializationMode)

    def stop(self) -> None:
        if self._fmu is not None:
            try:
                self._fmu.terminate()
            except Exception:
                pass  # an FMU in error state may refuse; freeing is what matters
            self._fmu.freeInstance()
            self._fmu = None
        if self._workdir:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    # ---- stepping ----
    def set_inputs(self, t: float, inputs: dict) -> None:
        if not inputs:
            return
        if list(inputs) != self._input_names:  # the master passes the same keys every step
            self._input_names = list(inputs)
            self._input_refs = [self.variables[n].valueReference for n in inputs]
        self._call("fmi2SetReal", t, self._fmu.setReal, self._input_refs, list(inputs.values()))

    def get_outputs(self, t: float) -> dict:
        return dict(zip(self.outputs, self._call("fmi2GetReal", t, self._fmu.getReal, self._output_refs)))

    def bind_inputs(self, names: list):
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        n = len(names)
        refs = (fmi2ValueReference * n)(*[self.variables[name].valueReference for name in names])
        buffer = (fmi2Real * n)()

        def set_values(t, values):
            buffer[:] = values
            self._call("fmi2SetReal", t, self._fmu.fmi2SetReal, self._fmu.component, refs, n, buffer)
        return set_values

    def bind_outputs(self):
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        n = len(self._output_refs)
        refs = (fmi2ValueReference * n)(*self._output_refs)
        buffer = (fmi2Real * n)()

        def get_values(t):
            self._call("fmi2GetReal", t, self._fmu.fmi2GetReal, self._fmu.component, refs, n, buffer)
            return buffer
        return get_values

    def step(self, t: float, h: float) -> None:
        self._call("fmi2DoStep", t, self._fmu.fmi2DoStep, self._fmu.component, t, h, 1)

    # ---- linearization ----
    def jacobian(self, t: float, unknowns: list[str], knowns: list[str]) -> np.ndarray:
        """d unknowns / d knowns at the current point, by ``fmi2GetDirectionalDerivative``.

        One call per known (a column, seed 1); e.g. unknowns the state derivatives, knowns
        the states and inputs give the A and B of the linearization (:mod:`ip3d.cosim.design.linearize`).
        """
        unknown_refs = [self.variables[n].valueReference for n in unknowns]
        columns = [self._call("fmi2GetDirectionalDerivative", t, self._fmu.getDirectionalDerivative, unknown_refs,
                              [self.variables[n].valueReference], [1.0]) for n in knowns]
        return np.column_stack(columns) if columns else np.zeros((len(unknowns), 0))


def _logging_callbacks(messages: deque):
    """FMI 2.0 callbacks whose logger appends each message's text to ``messages``.

    Called directly by the FMU, not through FMPy's logger proxy: the message arrives as
    the format string, which the shell passes with its '%' doubled (fmi2_shell.c).
    """
    from fmpy import calloc, free
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, \
        fmi2CallbackLoggerTYPE

    def logger(environment, instance, status, category, message):
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        messages.append(text.replace("%%", "%"))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)  # the structure keeps the thunk alive
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


class SampleHold:
    """The sample-and-hold schedule with latency of the sampled sensors (camera, encoders).

    Tick rule (the one of :class:`SampledSensor` and the vision sensor): sample k is taken
    at the first communication point t >= t0 + k * period, with the inputs set at t, and
    released at the first communication point t >= its sample time + ``latency``; the
    output holds the newest released sample. The first sample, taken at t0, is released at
    once: it is the start-up reading held until the first release. "t >= T" is taken
    within :attr:`tick` (1e-9 of the period): the sample times are computed as
    t0 + k * period and the master's times as t0 + k * step, whose rounding must not move
    a sample that falls on a communication point to the next one.

    Parameters
    ----------
    period : float
        Sampling period [s], > 0.
    latency : float
        Delay from sampling to release [s], >= 0.
    name : str
        The block's name, for the error messages.
    """

    def __init__(self, period: float, latency: float, name: str = "sample-and-hold"):
        if not period > 0 or not math.isfinite(period):
            raise ValueError(f"{name}: period must be finite and > 0, got {period}")
        if not latency >= 0 or not math.isfinite(latency):
            raise ValueError(f"{name}: latency must be finite and >= 0, got {latency}")
        self.period, self.latency = float(period), float(latency)
        self.tick = 1e-9 * self.period
        self.start(0.0)

    def start(self, t0: float) -> None:
        """Begin the schedule at ``t0`` [s]: no sample taken, none released."""
        self._t0, self._taken = float(t0), 0
        self._queue: deque[tuple[float, float, object]] = deque()  # (release time, sample time, value)
        self._released_any = False

    def update(self, t: float, take) -> list[tuple[float, object]]:
        """Take the samples due at ``t`` and return the ones released at ``t``.

        ``take(sample_time)`` measures one sample (with the inputs of now, ``t``) and is
        called once per sample due, in order. Returns ``(sample_time, value)`` of each
        sample released at ``t``, oldest first (empty: hold the previous one).
        """
        while t >= self._t0 + self._taken * self.period - self.tick:
            sampled = self._t0 + self._taken * self.period
            self._queue.append((sampled + self.latency, sampled, take(sampled)))
            self._taken += 1
        released = []
        while self._queue and (not self._released_any or self._queue[0][0] <= t + self.tick):
            _, sampled, value = self._queue.popleft()
            released.append((sampled, value))
            self._released_any = True
        return released


class SampledSensor(Block):
    """Sample-and-hold measurement with latency, noise and quantization (a camera, encoders).

    Each input gives the output that ``signals`` names (input -> output). The inputs are
    sampled at ``t0 + k * period``; a sample becomes the output ``latency`` seconds later
    and is held until the next one. Before the first sample is released the output is the
    first sample (the rig's start-up reading). The schedule is :class:`SampleHold`'s.

    Parameters
    ----------
    name : str
    signals : dict
        Input name -> output name.
    period : float
        Sampling period [s] (1/123 for the camera).
    latency : float
        Delay from sampling to output [s], >= 0.
    noise : dict, optional
        Input name -> standard deviation of white Gaussian noise (same unit as the signal).
    quantum : dict, optional
        Input name -> quantization step (0: none).
    seed : int
        Seed of the noise generator (runs are reproducible).
    units : dict, optional
        Input name -> unit.
    """

    def __init__(self, name: str, signals: dict, period: float, latency: float = 0.0, noise: dict | None = None,
                 quantum: dict | None = None, seed: int = 0, units: dict | None = None):
        self.hold = SampleHold(period, latency, name)
        self.name, self.signals = name, dict(signals)
        self.period, self.latency = self.hold.period, self.hold.latency
        self.noise = {k: float(v) for k, v in (noise or {}).items()}
        self.quantum = {k: float(v) for k, v in (quantum or {}).items()}
        for key in list(self.noise) + list(self.quantum):
            if key not in self.signals:
                raise ValueError(f"{name}: noise or quantization for unknown signal {key!r}")
        self.inputs = list(self.signals)
        self.outputs = list(self.signals.values())
        units = units or {}
        self.units = {**{k: units.get(k, "") for k in self.inputs},
                      **{v: units.get(k, "") for k, v in self.signals.items()}}
        # declared direct feedthrough even with latency: the first reading at t0 is the input
        # at t0, and a sample at t must see its input at t (so the sensor follows its source)
        self.feedthrough = {out: {inp} for inp, out in self.signals.items()}
        self.seed = seed

    def start(self, t0: float) -> None:
        self._rng = np.random.default_rng(self.seed)
        self.hold.start(t0)
        self._held: dict | None = None
        self._inputs: dict = {}

    def _measure(self, sample_time: float) -> dict:
        out = {}
        for inp, name in self.signals.items():
            value = self._inputs[inp]
            if self.noise.get(inp):
                value += self._rng.normal(0.0, self.noise[inp])
            q = self.quantum.get(inp)
            if q:
                if not math.isfinite(value):
                    raise unquantizable(self.name, inp, value, sample_time)
                value = q * math.floor(value / q + 0.5)
            out[name] = value
        return out

    def set_inputs(self, t: float, inputs: dict) -> None:
        missing = [i for i in self.inputs if i not in inputs]
        if missing:
            raise BlockError(self.name, "set_inputs", t, f"unconnected inputs {missing}")
        self._inputs = dict(inputs)

    def get_outputs(self, t: float) -> dict:
        if not self._inputs:
            raise BlockError(self.name, "get_outputs", t, "no sample yet: the inputs were never set")
        released = self.hold.update(t, self._measure)
        if released:
            self._held = released[-1][1]  # the newest released sample, held until the next
        return dict(self._held)


def unquantizable(block: str, signal: str, value: float, sample_time: float) -> BlockError:
    """The error of a sampled sensor given a value it cannot quantize (NaN or infinite)."""
    return BlockError(block, "sample", sample_time, f"{signal} = {value} is not a finite number: it cannot be quantized")


class SetpointSchedule(Block):
    """Piecewise-constant setpoints: ``steps`` is a list of (time, {output: value})."""

    def __init__(self, name: str, initial: dict, steps: list | None = None, units: dict | None = None):
        self.name = name
        self.initial = dict(initial)
        self.steps = sorted(steps or [], key=lambda s: s[0])
        for time, values in self.steps:
            unknown = set(values) - set(self.initial)
            if unknown:
                raise ValueError(f"{name}: step at t = {time} sets unknown outputs {sorted(unknown)}")
        self.inputs, self.outputs = [], list(self.initial)
        self.units = units or {}
        self.feedthrough = {o: set() for o in self.outputs}

    def set_inputs(self, t: float, inputs: dict) -> None:
        pass

    def get_outputs(self, t: float) -> dict:
        values = dict(self.initial)
        for time, change in self.steps:
            if t >= time - 1e-12:
                values.update(change)
        return values


class PulseDisturbance(Block):
    """Adds ``amplitude`` to the signal passing through it during [start, start + duration)."""

    def __init__(self, name: str, amplitude: float, start: float, duration: float, unit: str = ""):
        if duration <= 0:
            raise ValueError(f"{name}: duration must be > 0, got {duration}")
        self.name, self.amplitude, self.start_time, self.duration = name, float(amplitude), float(start), float(duration)
        self.inputs, self.outputs = ["u"], ["y"]
        self.units = {"u": unit, "y": unit}
        self.feedthrough = {"y": {"u"}}

    def start(self, t0: float) -> None:
        self._u = 0.0

    def set_inputs(self, t: float, inputs: dict) -> None:
        self._u = inputs["u"]

    def get_outputs(self, t: float) -> dict:
        active = self.start_time - 1e-12 <= t < self.start_time + self.duration - 1e-12
        return {"y": self._u + (self.amplitude if active else 0.0)}


class FallMonitor(Block):
    """Ends the run when the rod tilts beyond a limit: :class:`RunStopped` with outcome ``"fell"``.

    Inputs ``psi`` and ``theta`` [rad] (the plant's true angles); no outputs. A value that
    is not a number (NaN) counts as beyond the limit.

    Parameters
    ----------
    name : str
    limit_deg : float
        Largest |psi| or |theta| of a rod still up [deg], > 0.
    """

    def __init__(self, name: str, limit_deg: float):
        if not limit_deg > 0:
            raise ValueError(f"{name}: limit must be > 0 deg, got {limit_deg}")
        self.name, self.limit_deg = name, float(limit_deg)
        self.inputs, self.outputs = ["psi", "theta"], []
        self.units = {"psi": "rad", "theta": "rad"}
        self.feedthrough = {}

    def set_inputs(self, t: float, inputs: dict) -> None:
        limit = math.radians(self.limit_deg)
        beyond = {k: v for k, v in inputs.items() if not abs(v) <= limit}
        if beyond:
            angles = ", ".join(f"|{k}| = {math.degrees(abs(v)):.2f} deg" for k, v in beyond.items())
            raise RunStopped(self.name, t, "fell", f"the rod fell at t = {t:.3f} s: {angles}, beyond the fall limit "
                                                   f"of {self.limit_deg:g} deg")

    def get_outputs(self, t: float) -> dict:
        return {}
