"""A compiled stepping loop (``cosim/stepper.c``): the master's loop in C, bit-identical to it.

``simulate_compiled`` runs what :func:`ip3d.cosim.master.simulate` runs, from the same connection
plan (:func:`ip3d.cosim.master.connection_plan`), calling the FMUs' ``fmi2SetReal``,
``fmi2GetReal`` and ``fmi2DoStep`` directly from C: the results are the Python master's, bit
for bit. The library is compiled with the C compiler the FMUs are built with, once per
source version, into ``build/stepper/``.

Python blocks (sensors, setpoints, the fall monitor) are called back from C for each of
their calls, in their place of the evaluation order, with the values of the row; what they
raise ends the run as it ends the Python master's (``RunStopped``, ``BlockError``, Ctrl-C).
A Ctrl-C during a stretch of FMU calls only is seen at the next callback or at the end.
"""
from __future__ import annotations

import ctypes
import hashlib
import subprocess
from pathlib import Path

import numpy as np

from ip3d.cosim.blocks import BlockError, FmuBlock, RunStopped
from ip3d.cosim.master import (Result, SimulationError, SimulationInterrupted, System, check_record_size, connection_plan,
                     evaluation_order)

__all__ = ["library", "simulate_compiled"]

SOURCE = Path(__file__).with_suffix(".c")
CALLS = {1: "fmi2SetReal", 2: "fmi2GetReal", 3: "fmi2DoStep"}
CALL_PYTHON = 4
_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_long, ctypes.c_double, ctypes.c_double)


class _Block(ctypes.Structure):
    _fields_ = [("callback", _CALLBACK), ("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p),
                ("n_now", ctypes.c_int), ("now_vr", ctypes.POINTER(ctypes.c_uint)),
                ("now_source", ctypes.POINTER(ctypes.c_int)),
                ("n_out", ctypes.c_int), ("out_vr", ctypes.POINTER(ctypes.c_uint)), ("out_first", ctypes.c_int),
                ("n_later", ctypes.c_int), ("later_vr", ctypes.POINTER(ctypes.c_uint)),
                ("later_source", ctypes.POINTER(ctypes.c_int))]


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
        temporary = binary.with_name(f".{binary.name}.tmp")
        # -ffp-contract=off: t0 + h * k rounded twice, as numpy computes the master's times
        command = [c_compiler(), "-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden",
                   "-Wall", str(SOURCE), "-o", str(temporary)]
        completed = subprocess.run(command, capture_output=True, text=True)
        if completed.returncode != 0:
            raise BuildError(f"compiling the stepping loop failed:\n{' '.join(command)}\n{completed.stderr}")
        temporary.replace(binary)
    lib = ctypes.CDLL(str(binary))
    lib.ip3d_run.restype = ctypes.c_int
    lib.ip3d_run.argtypes = [ctypes.POINTER(_Block), ctypes.c_int, ctypes.c_int, ctypes.c_long, ctypes.c_double,
                             ctypes.c_double, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double),
                             ctypes.POINTER(ctypes.c_long), ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_long)]
    _LIBRARY = lib
    return lib


def _array(kind, values):
    return (kind * max(len(values), 1))(*values)


def _function(fmu, name: str) -> int:
    return ctypes.cast(getattr(fmu.dll, name), ctypes.c_void_p).value


def _python_callback(system: System, plan, rows: np.ndarray, times: np.ndarray, raised: list):
    """The C loop's callback for the Python blocks: the master's calls of each, on row k."""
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
                if set_now is not None:
                    set_now(t, rows[k, now].tolist())
                if get is not None:
                    rows[k, first:end] = get(t)
            elif phase == 1:
                set_later(t, rows[k, later].tolist())
            else:
                block.step(t, h)
        except BaseException as error:  # re-raised by simulate_compiled once C has returned
            raised.append(error)
            return 1
        return 0
    return callback


def simulate_compiled(system: System, duration: float, step: float = 1e-3, start_time: float = 0.0) -> Result:
    """:func:`ip3d.cosim.master.simulate`, stepped in C (no ``sink``, no progress bar).

    Returns the same :class:`~ip3d.cosim.master.Result` (a run a block ended on purpose with its
    ``outcome``) and raises the same :class:`~ip3d.cosim.master.SimulationError` (an FMU or block
    failed) and :class:`~ip3d.cosim.master.SimulationInterrupted` (Ctrl-C), with the rows so far.
    """
    order = evaluation_order(system)
    check_record_size(system, duration, step)
    steps = int(round(duration / step))
    names, units, plan = connection_plan(system, order)
    lib = library()
    rows = np.zeros((steps + 1, len(names)))
    times = start_time + step * np.arange(steps + 1)
    keep, raised, started = [], [], []  # keep: the ctypes arrays the structures point into

    def partial(n, **outcome):
        return Result(times[:n], {name: rows[:n, j] for j, name in enumerate(names)}, units, complete=False,
                      **outcome)

    try:
        for name in order:
            started.append(name)
            system.blocks[name].start(start_time)
        callback = _CALLBACK(_python_callback(system, plan, rows, times, raised))
        structures = (_Block * len(plan))()
        for entry, structure in zip(plan, structures):
            block = system.blocks[entry.name]
            if not isinstance(block, FmuBlock):
                structure.callback = callback
                structure.n_later = len(entry.later)
                continue
            fmu = block._fmu
            vr = {n: block.variables[n].valueReference for n in block.inputs + block.outputs}
            arrays = [_array(ctypes.c_uint, [vr[n] for n in entry.now]), _array(ctypes.c_int, entry.now_sources),
                      _array(ctypes.c_uint, [vr[n] for n in block.outputs]),
                      _array(ctypes.c_uint, [vr[n] for n in entry.later]), _array(ctypes.c_int, entry.later_sources)]
            keep += arrays
            structure.component = fmu.component
            structure.set_real, structure.get_real, structure.do_step = (
                _function(fmu, "fmi2SetReal"), _function(fmu, "fmi2GetReal"), _function(fmu, "fmi2DoStep"))
            structure.n_now, structure.now_vr, structure.now_source = len(entry.now), arrays[0], arrays[1]
            structure.n_out, structure.out_vr, structure.out_first = len(block.outputs), arrays[2], entry.first
            structure.n_later, structure.later_vr, structure.later_source = len(entry.later), arrays[3], arrays[4]
        scratch = (ctypes.c_double * max([len(b.inputs) for b in system.blocks.values()] + [1]))()
        recorded, failed, at = ctypes.c_long(0), ctypes.c_int(-1), ctypes.c_long(0)
        status = lib.ip3d_run(structures, len(plan), len(names), steps, start_time, step,
                              rows.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), scratch, ctypes.byref(recorded),
                              ctypes.byref(failed), ctypes.byref(at))
        n = recorded.value
        if status == CALL_PYTHON:
            error = raised[0]
            if isinstance(error, RunStopped):
                return partial(n, outcome=error.outcome, reason=str(error.reason))
            if isinstance(error, BlockError):
                raise SimulationError(error, partial(n, outcome="failed", reason=str(error)))
            if isinstance(error, KeyboardInterrupt):
                raise SimulationInterrupted(partial(n, outcome="interrupted", reason="Ctrl-C"))
            raise error
        if status:
            block = system.blocks[plan[failed.value].name]
            error = block.failure(CALLS[status], float(times[at.value]), f"{CALLS[status]} returned an error status")
            raise SimulationError(error, partial(n, outcome="failed", reason=str(error)))
    finally:
        for name in started:
            system.blocks[name].stop()
    return Result(times, {name: rows[:, j] for j, name in enumerate(names)}, units)
