"""The compiled stepping loop (``cosim/stepper.c``): the one master of every run, bit-identical
to the Python master (:func:`ip3d.cosim.master.simulate`, its specification).

:func:`simulate_compiled` runs what :func:`ip3d.cosim.master.simulate` runs, from the same
connection plan (:func:`ip3d.cosim.master.connection_plan`), calling the FMUs' ``fmi2SetReal``,
``fmi2GetReal`` and ``fmi2DoStep`` directly from C: the results are the Python master's, bit
for bit. ``ip3d simulate``, ``ip3d sweep`` and the regression references run on it
(:func:`simulate_fastest`). The library is compiled with the C compiler the FMUs are built
with, once per source version, into ``build/stepper/``.

The blocks of :mod:`ip3d.cosim.blocks` a scenario adds run as compiled blocks of the loop, their
state in C, their parameters taken from the Python block: :class:`~ip3d.cosim.blocks.SampledSensor`
(its noise drawn from the block's seed before the run: the same values in the same order),
:class:`~ip3d.cosim.blocks.SetpointSchedule`, :class:`~ip3d.cosim.blocks.PulseDisturbance` and
:class:`~ip3d.cosim.blocks.FallMonitor` (its :class:`~ip3d.cosim.blocks.RunStopped` raised by the
Python block from the row that ended the run). A block that says it is
``held_between_samples`` (the vision sensor) is called only at its own sample instants and
when its timeout is due; any other Python block is called back for each of its calls, in its
place of the order. What a Python block raises ends the run as it ends the Python master's
(``RunStopped``, ``BlockError``, Ctrl-C). The loop runs :data:`~ip3d.cosim.master.SINK_ROWS`
points at a time: the sink gets the rows, the progress bar moves and Ctrl-C is seen between.
"""
from __future__ import annotations

import ctypes
import hashlib
import math
import os
import subprocess
from pathlib import Path

import numpy as np

from ip3d.cosim.blocks import (BlockError, FallMonitor, FmuBlock, PulseDisturbance, RunStopped, SampledSensor, SetpointSchedule,
                     unquantizable)
from ip3d.cosim.master import (SINK_ROWS, Result, SimulationError, SimulationInterrupted, System, _Progress, check_record_size,
                     connection_plan, evaluation_order)

__all__ = ["library", "simulate_compiled", "simulate_fastest"]

SOURCE = Path(__file__).with_suffix(".c")
CALLS = {1: "fmi2SetReal", 2: "fmi2GetReal", 3: "fmi2DoStep"}
CALL_PYTHON, CALL_STOPPED, CALL_REFUSED = 4, 5, 6
KIND_FMU, KIND_PYTHON, KIND_PYTHON_SAMPLED, KIND_SAMPLE_HOLD, KIND_SETPOINTS, KIND_PULSE, KIND_LIMIT = range(7)
_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_long, ctypes.c_double, ctypes.c_double)
_DOUBLES = ctypes.POINTER(ctypes.c_double)


class _Schedule(ctypes.Structure):
    _fields_ = [("t0", ctypes.c_double), ("period", ctypes.c_double), ("latency", ctypes.c_double),
                ("tick", ctypes.c_double), ("taken", ctypes.c_long), ("released", ctypes.c_long)]


class _Block(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("callback", _CALLBACK), ("component", ctypes.c_void_p),
                ("set_real", ctypes.c_void_p), ("get_real", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("n_now", ctypes.c_int), ("now_vr", ctypes.POINTER(ctypes.c_uint)),
                ("now_source", ctypes.POINTER(ctypes.c_int)),
                ("n_out", ctypes.c_int), ("out_vr", ctypes.POINTER(ctypes.c_uint)), ("out_first", ctypes.c_int),
                ("n_later", ctypes.c_int), ("later_vr", ctypes.POINTER(ctypes.c_uint)),
                ("later_source", ctypes.POINTER(ctypes.c_int)),
                ("schedule", _Schedule), ("param", _DOUBLES), ("n_param", ctypes.c_int),
                ("state", _DOUBLES), ("capacity", ctypes.c_long),
                ("noise", _DOUBLES), ("n_noise", ctypes.c_long), ("used_noise", ctypes.c_long),
                ("shared", _DOUBLES), ("timeout", ctypes.c_double)]


_LIBRARY = None


def library(folder: Path | None = None) -> ctypes.CDLL:
    """The compiled loop (built on first use, again when ``cosim/stepper.c`` changes)."""
    global _LIBRARY
    if _LIBRARY is not None:
        return _LIBRARY
    from ip3d.fmus.build import FMU_DIR, BuildError, c_compiler

    source = SOURCE.read_bytes()
    folder = Path(folder or FMU_DIR.parent / "stepper")
    binary = folder / f"libip3d_stepper-{hashlib.sha256(source).hexdigest()[:12]}.so"
    if not binary.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        temporary = binary.with_name(f".{binary.name}.{os.getpid()}.tmp")  # sweep workers may compile at once
        # -ffp-contract=off: every product and sum rounded as Python and numpy round them
        command = [c_compiler(), "-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden",
                   "-Wall", str(SOURCE), "-o", str(temporary), "-lm"]
        completed = subprocess.run(command, capture_output=True, text=True)
        if completed.returncode != 0:
            raise BuildError(f"compiling the stepping loop failed:\n{' '.join(command)}\n{completed.stderr}")
        temporary.replace(binary)
    lib = ctypes.CDLL(str(binary))
    lib.ip3d_run.restype = ctypes.c_int
    lib.ip3d_run.argtypes = [ctypes.POINTER(_Block), ctypes.c_int, ctypes.c_int, ctypes.c_long, ctypes.c_long,
                             ctypes.c_long, ctypes.c_double, ctypes.c_double, _DOUBLES, _DOUBLES,
                             ctypes.POINTER(ctypes.c_long), ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_long)]
    _LIBRARY = lib
    return lib


def _array(kind, values):
    return (kind * max(len(values), 1))(*values)


def _function(fmu, name: str) -> int:
    return ctypes.cast(getattr(fmu.dll, name), ctypes.c_void_p).value


def _python_callback(system: System, plan, rows: np.ndarray, times: np.ndarray, raised: list, shared: dict):
    """The C loop's callback for the Python blocks: the master's calls of each, on row k.

    A block ``held_between_samples`` is called (phase 0) only at the instants C finds
    something due: it is given the inputs of the step before and stepped over it (what its
    ``step`` keeps), then the inputs of now, and asked for its outputs; ``shared[b]`` (the
    array C reads its timeout from) then gets the time its timeout counts from.
    """
    bound = {}
    for b, entry in enumerate(plan):
        block = system.blocks[entry.name]
        if not isinstance(block, FmuBlock):
            bound[b] = (block, block.bind_inputs(entry.now) if entry.now else None, np.array(entry.now_sources, int),
                        block.bind_outputs() if block.outputs else None, entry.first, entry.end,
                        block.bind_inputs(entry.later) if entry.later else None, np.array(entry.later_sources, int))

    def callback(b, phase, k, t, h):
        block, set_now, now, get, first, end, set_later, later = bound[b]
        t = times[k]  # the master's own time value (a numpy float)
        try:
            if phase == 0:
                if getattr(block, "held_between_samples", False) and k > 0:
                    if set_now is not None:
                        set_now(times[k - 1], rows[k - 1, now].tolist())
                    block.step(times[k - 1], h)
                if set_now is not None:
                    set_now(t, rows[k, now].tolist())
                if get is not None:
                    rows[k, first:end] = get(t)
                if b in shared:
                    shared[b][0] = block.timeout()[0]
            elif phase == 1:
                set_later(t, rows[k, later].tolist())
            else:
                block.step(t, h)
        except BaseException as error:  # re-raised by simulate_compiled once C has returned
            raised.append(error)
            return 1
        return 0
    return callback


def _compiled_block(structure: _Block, block, entry, start_time: float, duration: float, step: float, keep: list,
                    callback, timeouts: dict, b: int) -> None:
    """Fill ``structure`` (number ``b``) for a non-FMU block: a compiled block where its class
    has one and every input is connected, else a Python callback (``timeouts[b]``: the array
    of a sampled one's timeout)."""
    connected = len(entry.now) + len(entry.later) == len(block.inputs)
    kind = type(block)
    if kind is SampledSensor and connected and not entry.later:
        n = len(block.inputs)
        sigma = [block.noise.get(name, 0.0) for name in block.inputs]
        quantum = [block.quantum.get(name, 0.0) for name in block.inputs]
        hold = block.hold
        samples = int((duration + hold.tick) / hold.period) + 3  # more than the run takes
        noisy = sum(1 for s in sigma if s)
        # SampledSensor.start's generator, its draws in the order the block makes them
        noise = np.random.default_rng(block.seed).standard_normal(samples * noisy) if noisy else np.zeros(1)
        capacity = int(hold.latency / hold.period) + int(step / hold.period) + 4
        state, shared = np.zeros(capacity * n), np.zeros(2)
        _set(structure, KIND_SAMPLE_HOLD, [*sigma, *quantum], keep, state=state, shared=shared, noise=noise)
        structure.capacity, structure.n_noise = capacity, len(noise) if noisy else 0
        structure.schedule = _Schedule(start_time, hold.period, hold.latency, hold.tick, 0, 0)
    elif kind is SetpointSchedule and not block.inputs:
        param = [float(block.initial[name]) for name in block.outputs]
        for time, change in block.steps:
            for name, value in change.items():
                param += [time - 1e-12, float(block.outputs.index(name)), float(value)]
        _set(structure, KIND_SETPOINTS, param, keep)
    elif kind is PulseDisturbance and connected and not entry.later:
        _set(structure, KIND_PULSE, [block.start_time - 1e-12, block.start_time + block.duration - 1e-12,
                                     block.amplitude], keep)
    elif kind is FallMonitor and connected and not entry.now:
        _set(structure, KIND_LIMIT, [math.radians(block.limit_deg)], keep)
    elif getattr(block, "held_between_samples", False) and not entry.later:
        hold, timeout = block.hold, block.timeout()
        shared = np.array([timeout[0] if timeout else 0.0])
        _set(structure, KIND_PYTHON_SAMPLED, [], keep, shared=shared)
        structure.schedule = _Schedule(start_time, hold.period, hold.latency, hold.tick, 0, 0)
        structure.timeout = timeout[1] if timeout else -1.0
        structure.callback = callback
        if timeout:
            timeouts[b] = shared
    else:
        structure.kind = KIND_PYTHON
        structure.callback = callback


def _set(structure: _Block, kind: int, param: list, keep: list, **arrays) -> None:
    structure.kind = kind
    param = np.array(param or [0.0], float)
    keep.append(param)
    structure.param, structure.n_param = param.ctypes.data_as(_DOUBLES), len(param)
    for name, array in arrays.items():
        keep.append(array)
        setattr(structure, name, array.ctypes.data_as(_DOUBLES))


def simulate_compiled(system: System, duration: float, step: float = 1e-3, start_time: float = 0.0,
                      progress: bool | str = False, sink=None) -> Result:
    """:func:`ip3d.cosim.master.simulate`, stepped in C: the same arguments, results and errors.

    Returns the same :class:`~ip3d.cosim.master.Result` (a run a block ended on purpose with its
    ``outcome``) and raises the same :class:`~ip3d.cosim.master.SimulationError` (an FMU or block
    failed) and :class:`~ip3d.cosim.master.SimulationInterrupted` (Ctrl-C), with the rows so far;
    ``sink`` gets the rows as :func:`ip3d.cosim.master.simulate` hands them over.
    """
    if not (step > 0 and duration > 0 and math.isfinite(step) and math.isfinite(duration)):
        raise ValueError(f"duration and step must be finite and > 0 (got {duration}, {step})")
    order = evaluation_order(system)
    check_record_size(system, duration, step)
    steps = int(round(duration / step))
    names, units, plan = connection_plan(system, order)
    lib = library()
    rows = np.full((steps + 1, len(names)), np.nan)
    times = start_time + step * np.arange(steps + 1)
    keep, raised, started, timeouts = [], [], [], {}  # keep: the arrays the structures point into
    recorded, failed, at = ctypes.c_long(0), ctypes.c_int(-1), ctypes.c_long(0)
    bar = _Progress(progress if isinstance(progress, str) else "simulating", duration, bool(progress))
    written, note = 0, ""

    def flush():
        nonlocal written
        if sink is not None and recorded.value > written:
            sink.write(np.column_stack((times[written:recorded.value], rows[written:recorded.value])))
        written = recorded.value

    def partial(**outcome):
        n = recorded.value
        return Result(times[:n], {name: rows[:n, j] for j, name in enumerate(names)}, units, complete=False,
                      **outcome)

    if sink is not None:
        sink.open(["time", *names], {"time": "s", **units})
    try:
        for name in order:
            started.append(name)
            system.blocks[name].start(start_time)
        callback = _CALLBACK(_python_callback(system, plan, rows, times, raised, timeouts))
        structures = (_Block * len(plan))()
        for b, (entry, structure) in enumerate(zip(plan, structures)):
            block = system.blocks[entry.name]
            structure.n_now, structure.n_out, structure.out_first = len(entry.now), len(block.outputs), entry.first
            structure.n_later = len(entry.later)
            sources = [_array(ctypes.c_int, entry.now_sources), _array(ctypes.c_int, entry.later_sources)]
            keep += sources
            structure.now_source, structure.later_source = sources
            if not isinstance(block, FmuBlock):
                _compiled_block(structure, block, entry, start_time, steps * step, step, keep, callback, timeouts, b)
                continue
            fmu = block._fmu
            vr = {n: block.variables[n].valueReference for n in block.inputs + block.outputs}
            arrays = [_array(ctypes.c_uint, [vr[n] for n in entry.now]), _array(ctypes.c_uint, [vr[n] for n in block.outputs]),
                      _array(ctypes.c_uint, [vr[n] for n in entry.later])]
            keep += arrays
            structure.kind, structure.component = KIND_FMU, fmu.component
            structure.set_real, structure.get_real, structure.do_step = (
                _function(fmu, "fmi2SetReal"), _function(fmu, "fmi2GetReal"), _function(fmu, "fmi2DoStep"))
            structure.now_vr, structure.out_vr, structure.later_vr = arrays
        scratch = (ctypes.c_double * max([len(b.inputs) for b in system.blocks.values()] + [1]))()
        data = rows.ctypes.data_as(_DOUBLES)
        status = 0
        for first in range(0, steps + 1, SINK_ROWS):
            status = lib.ip3d_run(structures, len(plan), len(names), first, min(first + SINK_ROWS - 1, steps), steps,
                                  start_time, step, data, scratch, ctypes.byref(recorded), ctypes.byref(failed),
                                  ctypes.byref(at))
            if recorded.value:
                bar.update(times[recorded.value - 1])
            if status:
                break
            if recorded.value - written >= SINK_ROWS:
                flush()
        if status == CALL_PYTHON:
            raise raised[0]
        if status == CALL_STOPPED:  # the monitor's own Python raises its RunStopped from the row
            entry = plan[failed.value]
            system.blocks[entry.name].set_inputs(times[at.value], dict(zip(entry.later, rows[at.value, entry.later_sources].tolist())))
            raise RuntimeError(f"{entry.name}: the compiled limit stopped the run at row {at.value}, its block did not")
        if status == CALL_REFUSED:
            structure = structures[failed.value]
            value, signal = structure.shared[0], int(structure.shared[1])
            block = system.blocks[plan[failed.value].name]
            if signal < 0:
                raise RuntimeError(f"{block.name}: the compiled sample-and-hold ran out of room at row {at.value}")
            schedule = structure.schedule
            raise unquantizable(block.name, block.inputs[signal], value,
                                float(schedule.t0 + schedule.taken * schedule.period))
        if status:
            block = system.blocks[plan[failed.value].name]
            error = block.failure(CALLS[status], float(times[at.value]), f"{CALLS[status]} returned an error status")
            raise error
    except RunStopped as stop:
        note = stop.outcome
        return partial(outcome=stop.outcome, reason=str(stop.reason))
    except BlockError as error:
        note = "failed"
        raise SimulationError(error, partial(outcome="failed", reason=str(error))) from None
    except KeyboardInterrupt:
        note = "interrupted"
        raise SimulationInterrupted(partial(outcome="interrupted", reason="Ctrl-C")) from None
    finally:
        flush()
        bar.t = times[recorded.value - 1] if recorded.value else start_time
        bar.close(note)
        for name in started:
            system.blocks[name].stop()
    return Result(times, {name: rows[:, j] for j, name in enumerate(names)}, units)


def simulate_fastest(system: System, duration: float, step: float = 1e-3, start_time: float = 0.0,
                     progress: bool | str = False, sink=None) -> Result:
    """:func:`simulate_compiled`, or :func:`ip3d.cosim.master.simulate` where the loop cannot be
    compiled (no C compiler: the same results, slower)."""
    from ip3d.fmus.build import BuildError

    from ip3d.cosim.master import simulate

    try:
        library()
    except (BuildError, OSError):
        return simulate(system, duration, step, start_time, progress=progress, sink=sink)
    return simulate_compiled(system, duration, step, start_time, progress=progress, sink=sink)
