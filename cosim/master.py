"""The co-simulation master: blocks, connections, a fixed communication step.

Each macro step at t_k: in an order derived from the connections and each block's direct
feedthrough (a block whose outputs depend at once on an input comes after the block
feeding that input; otherwise sources come first where the connection graph allows),
each block is given its connected inputs that some output depends on at once and then
gives its outputs, so every output is the value at t_k; once every output at t_k is
known, each block is given its other connected inputs (those without direct feedthrough,
e.g. the rig's voltages, the controller's measurements: :class:`PlanStep` ``now`` and
``later``). Every input is set once per communication point, with its source's value at
t_k. The values are recorded; then every block steps from t_k to t_k + h with its inputs
held (zero-order hold). A cycle of direct feedthrough is an algebraic loop:
:class:`AlgebraicLoopError` names its ports. A failing block (:class:`~ip3d.cosim.blocks.BlockError`)
stops the run with :class:`SimulationError`, which keeps the results up to the failure.
"""
from __future__ import annotations

import math
import sys
import time as wallclock
from dataclasses import dataclass, field

import numpy as np

from ip3d.cosim.blocks import BlockError, RunStopped

__all__ = ["Connection", "System", "Result", "AlgebraicLoopError", "SimulationError", "SimulationInterrupted",
           "RecordTooLarge", "MAX_RECORD_BYTES", "SINK_ROWS", "PlanStep", "evaluation_order", "connection_plan",
           "record_size", "check_record_size", "simulate"]

# The record of a run is kept in memory (the summary and the plots need whole signals):
# 1 GiB holds about 40 minutes of simulated time at the 1 ms step with 50 signals; a
# longer run is refused before it starts rather than failing (or swapping) after hours.
MAX_RECORD_BYTES = 2 ** 30
# Rows handed to the sink (the CSV on disk) at a time: a run killed outright loses at most these.
SINK_ROWS = 1000


@dataclass(frozen=True)
class Connection:
    """``source.output -> target.input`` (block names and port names)."""

    source: str
    output: str
    target: str
    input: str

    def __str__(self) -> str:
        return f"{self.source}.{self.output} -> {self.target}.{self.input}"


@dataclass
class System:
    """Blocks by name and the connections between their ports."""

    blocks: dict
    connections: list[Connection] = field(default_factory=list)

    def check(self) -> None:
        """Every connection names existing ports; every input has at most one source."""
        seen = {}
        for c in self.connections:
            for block, port, kind in ((c.source, c.output, "outputs"), (c.target, c.input, "inputs")):
                if block not in self.blocks:
                    raise ValueError(f"connection {c}: no block {block!r}")
                if port not in getattr(self.blocks[block], kind):
                    raise ValueError(f"connection {c}: {block} has no {kind[:-1]} {port!r} "
                                     f"(it has {', '.join(getattr(self.blocks[block], kind))})")
            key = (c.target, c.input)
            if key in seen:
                raise ValueError(f"input {c.target}.{c.input} has two sources: {seen[key]} and {c}")
            seen[key] = c


class AlgebraicLoopError(ValueError):
    """Direct feedthrough around a cycle of connections; ``ports`` lists the loop."""

    def __init__(self, ports: list[str]):
        self.ports = ports
        super().__init__("algebraic loop through " + " -> ".join(ports + ports[:1]))


class SimulationError(RuntimeError):
    """A block failed during the run; ``result`` holds everything up to the failure."""

    def __init__(self, error: BlockError, result: "Result"):
        self.error, self.result = error, result
        super().__init__(str(error))


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``result`` holds everything up to the interruption."""

    def __init__(self, result: "Result"):
        self.result = result
        super().__init__("interrupted")


class RecordTooLarge(ValueError):
    """The record of a run would not fit the memory limit (:data:`MAX_RECORD_BYTES`)."""


@dataclass
class Result:
    """Time and every port of every block, sampled at the communication points."""

    time: np.ndarray
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    complete: bool = True
    outcome: str = "complete"  # or what ended it: "fell", "lost tracking" (RunStopped), "failed", "interrupted"
    reason: str = ""  # the sentence saying why it ended early

    def __getitem__(self, name: str) -> np.ndarray:
        return self.time if name == "time" else self.columns[name]


def evaluation_order(system: System) -> list[str]:
    """Block names in an order in which each block's feedthrough inputs are known."""
    system.check()
    # port graph: output -> connected input; input -> outputs depending on it at once
    edges: dict[str, list[str]] = {}
    for c in system.connections:
        edges.setdefault(f"{c.source}.{c.output}", []).append(f"{c.target}.{c.input}")
    for name, block in system.blocks.items():
        for output, inputs in block.feedthrough.items():
            for inp in inputs:
                edges.setdefault(f"{name}.{inp}", []).append(f"{name}.{output}")
    _raise_on_cycle(edges)
    hard = {name: set() for name in system.blocks}  # sources a block must follow (feedthrough)
    soft = {name: set() for name in system.blocks}  # sources it should follow if it can
    for c in system.connections:
        if any(c.input in inputs for inputs in system.blocks[c.target].feedthrough.values()):
            hard[c.target].add(c.source)
        soft[c.target].add(c.source)
    order, placed = [], set()
    while len(order) < len(system.blocks):
        ready = [n for n in system.blocks if n not in placed and hard[n] <= placed]
        if not ready:  # cannot happen after the port-level check, unless a block-level cycle
            raise AlgebraicLoopError(sorted(set(system.blocks) - placed))
        choice = min(ready, key=lambda n: len(soft[n] - placed - {n}))
        order.append(choice)
        placed.add(choice)
    return order


def _raise_on_cycle(edges):
    state, stack = {}, []

    def visit(node):
        state[node] = "active"
        stack.append(node)
        for nxt in edges.get(node, []):
            if state.get(nxt) == "active":
                raise AlgebraicLoopError(stack[stack.index(nxt):])
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in list(edges):
        if node not in state:
            visit(node)


class _Progress:
    """A one-line progress bar on stderr, shown only for runs longer than a second and only
    when stderr is a terminal (a redirected stderr gets no carriage returns)."""

    def __init__(self, label: str, total: float, enabled: bool):
        self.label, self.total = label, total
        self.enabled = enabled and sys.stderr.isatty()
        self.started = wallclock.perf_counter()
        self.last = self.started
        self.shown = False
        self.t = 0.0

    def _fraction(self, t: float) -> float:
        return min(1.0, t / self.total) if self.total else 1.0

    def update(self, t: float) -> None:
        self.t = t
        if not self.enabled:
            return
        now = wallclock.perf_counter()
        if now - self.last < 0.2 or now - self.started < 1.0:
            return
        self.last, self.shown = now, True
        fraction = self._fraction(t)
        sys.stderr.write(f"\r  {self.label:<12} [{'#' * int(30 * fraction):<30}] {100 * fraction:5.1f}%  t = {t:6.3f} s")
        sys.stderr.flush()

    def close(self, note: str = "") -> None:
        """End the bar at the time reached (``note``: why the run ended early)."""
        if self.shown:
            elapsed = wallclock.perf_counter() - self.started
            fraction = self._fraction(self.t)
            ending = f"  {note} at t = {self.t:.3f} s" if note else ""
            sys.stderr.write(f"\r  {self.label:<12} [{'#' * int(30 * fraction):<30}] {100 * fraction:5.1f}%  "
                             f"{elapsed:.1f} s wall{ending}{' ' * 8}\n")
            sys.stderr.flush()


def record_size(system: System, duration: float, step: float) -> tuple[float, int, float]:
    """Communication points, recorded signals and bytes of the in-memory record of a run.

    The points are a float (a hostile duration over step can exceed any integer one would
    allocate); compare ``bytes`` with :data:`MAX_RECORD_BYTES` before running.
    """
    points = math.floor(duration / step + 0.5) + 1.0 if math.isfinite(duration / step) else math.inf
    columns = sum(len(block.outputs) for block in system.blocks.values())
    return points, columns, points * columns * 8.0


def check_record_size(system: System, duration: float, step: float) -> None:
    """Raise :class:`RecordTooLarge` if the run's record would exceed :data:`MAX_RECORD_BYTES`."""
    points, columns, size = record_size(system, duration, step)
    if not size <= MAX_RECORD_BYTES:
        raise RecordTooLarge(f"{duration:g} s at a step of {step:g} s is {points:.4g} communication points x "
                             f"{columns} signals = {_bytes(size)} of results in memory, more than the limit of "
                             f"{_bytes(MAX_RECORD_BYTES)}")


def _bytes(size: float) -> str:
    if not math.isfinite(size):
        return "an unbounded amount"
    for unit, scale in (("GiB", 2 ** 30), ("MiB", 2 ** 20), ("kiB", 2 ** 10)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size:.0f} B"


@dataclass
class PlanStep:
    """What the master does for one block at each communication point, in evaluation order.

    ``now``: the connected inputs some output depends on at once (set before reading the
    outputs), ``later``: the other connected inputs (set once every output at t_k is known);
    ``*_sources``: the index in the value row of each one's source; ``first``, ``end``: the
    block's outputs' slice of the value row.
    """

    name: str
    now: list[str]
    now_sources: list[int]
    later: list[str]
    later_sources: list[int]
    first: int
    end: int


def connection_plan(system: System, order: list[str] | None = None) -> tuple[list[str], dict, list[PlanStep]]:
    """The value row's names (``block.port``) and units, and a :class:`PlanStep` per block.

    ``order`` is :func:`evaluation_order` (computed if not given).
    """
    order = order or evaluation_order(system)
    names, units, index = [], {}, {}
    for name in order:
        block = system.blocks[name]
        for port in block.outputs:
            index[(name, port)] = len(names)
            names.append(f"{name}.{port}")
            units[names[-1]] = block.units.get(port, "")
    sources = {(c.target, c.input): index[(c.source, c.output)] for c in system.connections}
    plan = []
    for name in order:
        block = system.blocks[name]
        direct = set().union(*block.feedthrough.values()) if block.feedthrough else set()
        connected = [inp for inp in block.inputs if (name, inp) in sources]
        first = index[(name, block.outputs[0])] if block.outputs else 0
        now = [inp for inp in connected if inp in direct]
        later = [inp for inp in connected if inp not in direct]
        plan.append(PlanStep(name, now, [sources[(name, i)] for i in now], later, [sources[(name, i)] for i in later],
                             first, first + len(block.outputs)))
    return names, units, plan


def simulate(system: System, duration: float, step: float = 1e-3, start_time: float = 0.0,
             progress: bool | str = False, sink=None) -> Result:
    """Run ``system`` for ``duration`` seconds at the communication step ``step``.

    Parameters
    ----------
    system : System
    duration, step : float
        Simulated time and communication step [s]; ``duration`` is rounded to whole steps.
    start_time : float
    progress : bool or str
        Show a progress bar (labelled with the string) for runs longer than a second.
    sink : object, optional
        Receives the rows while the run goes on (a :class:`ip3d.cosim.results.CsvStream`):
        ``open(names, units)`` before the first block starts (``time`` first, then every
        port), ``write(rows)`` every :data:`SINK_ROWS` points and at the end, however the
        run ends. The caller closes it.

    Returns
    -------
    Result
        Every port of every block at each communication point, with units. A run that a
        block ended on purpose (:class:`~ip3d.cosim.blocks.RunStopped`, e.g. the rod fell) is
        returned up to that point, ``complete`` False and its ``outcome`` and ``reason`` set.

    Raises
    ------
    AlgebraicLoopError
        Before the run, for a loop of direct feedthrough.
    RecordTooLarge
        Before the run, if its record would exceed :data:`MAX_RECORD_BYTES`.
    SimulationError
        When a block fails; its ``result`` holds the run up to the failure.
    SimulationInterrupted
        On Ctrl-C (a ``KeyboardInterrupt``); its ``result`` holds the run up to then.
    """
    if not (step > 0 and duration > 0 and math.isfinite(step) and math.isfinite(duration)):
        raise ValueError(f"duration and step must be finite and > 0 (got {duration}, {step})")
    order = evaluation_order(system)
    check_record_size(system, duration, step)
    steps = int(round(duration / step))
    names, units, steps_of_blocks = connection_plan(system, order)
    plan, held = [], []
    for entry in steps_of_blocks:
        block = system.blocks[entry.name]
        plan.append((block.bind_inputs(entry.now) if entry.now else None, entry.now_sources,
                     block.bind_outputs() if block.outputs else None, entry.first, entry.end))
        if entry.later:
            held.append((block.bind_inputs(entry.later), entry.later_sources))
    blocks = [system.blocks[name] for name in order]
    rows = np.full((steps + 1, len(names)), np.nan)
    times = start_time + step * np.arange(steps + 1)
    values = [0.0] * len(names)
    bar = _Progress(progress if isinstance(progress, str) else "simulating", duration, bool(progress))
    recorded = written = 0

    def flush():
        nonlocal written
        if sink is not None and recorded > written:
            sink.write(np.column_stack((times[written:recorded], rows[written:recorded])))
        written = recorded

    def partial(**outcome):
        return Result(times[:recorded], {n: rows[:recorded, j] for j, n in enumerate(names)}, units,
                      complete=False, **outcome)

    if sink is not None:
        sink.open(["time", *names], {"time": "s", **units})
    started, note = [], ""
    try:
        for name in order:
            started.append(name)  # stopped below even if its start fails half-way
            system.blocks[name].start(start_time)
        for k in range(steps + 1):
            t = times[k]
            for set_now, now, get, first, end in plan:
                if set_now is not None:
                    set_now(t, [values[i] for i in now])
                if get is not None:
                    values[first:end] = get(t)
            rows[k] = values
            recorded = k + 1
            for set_later, later in held:  # also at the end: a monitor sees the last values
                set_later(t, [values[i] for i in later])
            if k == steps:
                break
            for block in blocks:
                block.step(t, step)
            bar.update(t + step)
            if recorded - written >= SINK_ROWS:
                flush()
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
        bar.t = times[recorded - 1] if recorded else start_time
        bar.close(note)
        for name in started:
            system.blocks[name].stop()
    return Result(times, {n: rows[:, j] for j, n in enumerate(names)}, units)
