"""``ip3d sweep``: the runs of a sweep file on a Dask cluster, a Parquet row per run.

The client checks every run before any work (each run's scenario through the scenario
parser and the system assembly of ``ip3d simulate``, against the FMUs' model
descriptions), then sends the ``.ssp`` files to the workers once and the runs in tasks of
several runs. A worker keeps one instance of each FMU per system and reuses it: between
runs it is reset (``fmi2Terminate``, ``fmi2Reset``) and initialized with the run's start
values, never extracted or instantiated again; what travels is plain data (scenario
dicts, bytes), never an object holding a ctypes pointer. Each run is simulated on the
system ``ip3d simulate`` builds by the compiled stepping loop (:mod:`ip3d.cosim.stepper`, which
makes the Python master's calls in the same order), so its figures are those of
``ip3d simulate`` for the same scenario, bit for bit.

Results are written while the sweep goes on (``<out>/<name>.parts/``, one file per batch of
finished runs) and gathered into ``<out>/<name>.parquet`` at the end, on Ctrl-C or on the
next start after a kill; a run already in the file is not run again (``force`` redoes it).
"""
from __future__ import annotations

import atexit
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

from ip3d.cosim.blocks import FmuBlock
from ip3d.cosim.sweeps.file import Run, Sweep, SweepError, expand, run_keys, sweep_rig
from ip3d.cosim.scenario import ScenarioError, assemble_system, parse_scenario, resolve_system, system_with_rig

__all__ = ["SweepError", "SweepInterrupted", "ReusedFmuBlock", "CheckedSweep", "check_sweep", "run_batch", "outputs_problem",
           "ResultStore", "run_sweep", "FIGURES", "RESULT_COLUMNS"]

# per-run figures: the summary of ``ip3d simulate`` (ip3d.cosim.simulate.TABLE) and the sweep's own
FIGURES = ["simulated_s", "peak_tilt_deg", "settling_time_tilt_s", "settling_time_cart_s", "step_settling_time_s",
           "step_overshoot_pct", "peak_voltage_V", "final_cart_offset_mm", "vision_angle_error_rms_deg",
           "vision_angle_error_max_deg", "vision_lost_fraction", "time_to_fall_s", "rms_effort_V"]
RESULT_COLUMNS = ["status", "reason", "balanced", *FIGURES, "trajectory", "wall_s", "worker"]
# rows gathered before they are written as one part file (a kill loses at most these)
PART_SECONDS = 1.0


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: ``done`` runs of ``total`` are in ``path``."""

    def __init__(self, done: int, total: int, path: Path):
        self.done, self.total, self.path = done, total, path
        super().__init__("interrupted")


# ---- FMU instances kept across runs ----------------------------------------------------------------
class ReusedFmuBlock(FmuBlock):
    """An :class:`~ip3d.cosim.blocks.FmuBlock` whose instance outlives a run.

    The first ``start`` extracts, loads and instantiates the FMU; ``stop`` only terminates
    it; the next ``start`` resets it (``fmi2Reset``: every variable back to its start value)
    and initializes it with the current ``parameters``. An instance that fails to
    terminate or reset is freed and made anew. ``release`` frees it for good.
    """

    def start(self, t0: float) -> None:
        if self._fmu is None:
            return super().start(t0)
        self._messages.clear()  # a run's error text must not carry an earlier run's messages
        self.check_start_values(t0)
        try:
            self._call("fmi2Reset", t0, self._fmu.reset)
            self.initialize(t0)  # the same calls as FmuBlock.start after fmi2Instantiate
        except BaseException:
            self.release()
            raise

    def stop(self) -> None:
        if self._fmu is None:
            return
        try:
            self._fmu.terminate()
        except Exception:  # an instance in error state: make a new one next time
            self.release()

    def release(self) -> None:
        """Free the instance and remove its folder."""
        FmuBlock.stop(self)


class BlockCache:
    """The FMU blocks of one system, made once and handed out again (``make_fmu_block``)."""

    def __init__(self, block_class=FmuBlock):
        self.block_class, self.blocks = block_class, {}

    def make(self, name: str, path: Path, parameters: dict):
        block = self.blocks.get(name)
        if block is None:
            block = self.blocks[name] = self.block_class(name, path, parameters)
        else:
            block.parameters = dict(parameters)
        return block

    def release(self) -> None:
        for block in self.blocks.values():
            getattr(block, "release", block.stop)()
        self.blocks.clear()


# ---- checks before any work -------------------------------------------------------------------------
@dataclass
class CheckedSweep:
    """A sweep whose every run was checked: the runs (keys set), the systems and the FMUs' GUIDs."""

    sweep: Sweep
    runs: list[Run]
    systems: dict[str, Path]  # controller label -> .ssp
    guids: dict[str, dict]  # controller label -> component -> GUID


def _run_error(sweep: Sweep, run: Run, error: Exception) -> SweepError:
    values = ", ".join(f"{path} = {value!r}" for path, value in run.fields.items()) or "the base values"
    return SweepError(f"{sweep.path} [[study]] {run.study!r}, controller {run.controller}, run {run.index} "
                      f"({values}): {error}")


def check_sweep(sweep: Sweep, systems_dir: Path | None = None) -> CheckedSweep:
    """Check every run against its system (as ``ip3d simulate`` checks a scenario before running it).

    Raises :class:`SweepError` naming the sweep file, the study, the run's fields and what
    is wrong with them.
    """
    from ip3d.cosim.ssp import SspError, read_ssp

    runs = expand(sweep)
    systems, guids, opened = {}, {}, {}
    try:
        for label, system in sweep.controllers.items():
            path = resolve_system(system, sweep.base.parent, systems_dir or _default_systems_dir())
            try:
                path = system_with_rig(path, sweep_rig(sweep), f"{sweep.path} [controllers] {label!r}")
            except ScenarioError as error:
                raise SweepError(str(error)) from None
            try:
                opened[label] = (read_ssp(path), BlockCache())
            except SspError as error:
                raise SweepError(f"{sweep.path} [controllers]: field {label!r}: {error}") from None
            systems[label] = path
        for run in runs:
            ssp, cache = opened[run.controller]
            try:
                assemble_system(parse_scenario(run.data, sweep.base), ssp, cache.make)
            except ScenarioError as error:
                raise _run_error(sweep, run, error) from None
        for label, (ssp, cache) in opened.items():
            guids[label] = {name: block.model_description.guid for name, block in sorted(cache.blocks.items())}
    finally:
        for ssp, _ in opened.values():
            ssp.cleanup()
    run_keys(runs, guids)
    return CheckedSweep(sweep, runs, systems, guids)


def _default_systems_dir() -> Path:
    from ip3d.paths import SYSTEMS_BUILD_DIR

    return SYSTEMS_BUILD_DIR


# ---- the worker's side ------------------------------------------------------------------------------
class _WorkerSystem:
    """A system on a worker: its ``.ssp`` written and opened once, its FMU blocks reused."""

    def __init__(self, name: str, digest: str, content: bytes):
        from ip3d.cosim.ssp import read_ssp

        self.folder = Path(tempfile.mkdtemp(prefix="ip3d-sweep-worker-"))
        path = self.folder / name
        path.write_bytes(content)
        self.ssp = read_ssp(path)
        self.blocks = BlockCache(ReusedFmuBlock)

    def close(self) -> None:
        self.blocks.release()
        self.ssp.cleanup()
        shutil.rmtree(self.folder, ignore_errors=True)


_WORKER_SYSTEMS: dict[str, _WorkerSystem] = {}


def _close_worker_systems() -> None:
    for system in _WORKER_SYSTEMS.values():
        system.close()
    _WORKER_SYSTEMS.clear()


def _worker_system(payload: tuple[str, str, bytes]) -> _WorkerSystem:
    name, digest, content = payload
    if digest not in _WORKER_SYSTEMS:
        if not _WORKER_SYSTEMS:
            atexit.register(_close_worker_systems)
        _WORKER_SYSTEMS[digest] = _WorkerSystem(name, digest, content)
    return _WORKER_SYSTEMS[digest]


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def _finite_or_none(value):
    return value if not isinstance(value, float) or math.isfinite(value) else None


def figures(scenario, result) -> dict:
    """A run's row of results: the ``ip3d simulate`` summary, ``balanced``, time to fall, RMS effort."""
    import numpy as np

    from ip3d.cosim.simulate import _entry

    entry = _entry(scenario, result, None)
    row = {"status": entry["outcome"], "reason": entry["reason"], "balanced": result.outcome == "complete"}
    row.update({key: entry.get(key) for key in FIGURES})
    row["time_to_fall_s"] = entry["simulated_s"] if entry["outcome"] == "fell" else None
    if len(result.time):
        vx, vy = result["controller.Vx"], result["controller.Vy"]
        row["rms_effort_V"] = float(np.sqrt(np.mean(vx ** 2 + vy ** 2)))
    return {key: _finite_or_none(value) for key, value in row.items()}


def run_one(spec: dict, system: _WorkerSystem, base: Path) -> dict:
    """Simulate one run (a :meth:`Run.spec`) on a worker's system; every failure is its row."""
    from ip3d.cosim.master import SimulationError, SimulationInterrupted
    from ip3d.cosim.stepper import simulate_fastest

    started = wallclock.perf_counter()
    row = {"key": spec["key"], "study": spec["study"], "controller": spec["controller"], "index": spec["index"],
           **spec["values"]}
    try:
        scenario = parse_scenario(spec["data"], base)
        built = assemble_system(scenario, system.ssp, system.blocks.make)
        try:
            result = simulate_fastest(built, scenario.duration, scenario.step)
        except SimulationError as error:
            result = error.result
        row.update(figures(scenario, result))
        if spec.get("trajectory") and len(result.time):  # plain arrays: written by the client
            row["_trajectory"] = ({"time": result.time, **result.columns}, {"time": "s", **result.units})
    except SimulationInterrupted:
        raise
    except Exception as error:  # whatever went wrong is this run's row, not the end of the sweep
        row.update({"status": "failed", "reason": f"{type(error).__name__}: {error}", "balanced": False})
    row["wall_s"] = wallclock.perf_counter() - started
    row["worker"] = _worker_name()
    return row


def warm_up(payload: tuple[str, str, bytes]) -> None:
    """A worker's start-up before its first run (a task sent to each worker): open the
    system, load the compiled loop, instantiate each FMU once (the runs reset them), so
    that the runs' tasks and the sweep's rate carry none of it."""
    from ip3d.fmus.build import BuildError

    from ip3d.cosim import simulate  # noqa: F401 (the figures' module and what it imports, loaded once)
    from ip3d.cosim.stepper import library

    system = _worker_system(payload)
    try:
        library()
    except (BuildError, OSError):  # the runs fall back to the Python master
        pass
    for name, component in system.ssp.components.items():
        block = system.blocks.make(name, system.ssp.fmu_path(name), component.parameters)
        block.start(0.0)
        block.stop()


def run_batch(specs: list[dict], payload: tuple[str, str, bytes], base: str) -> list[dict]:
    """A task: several runs of one system, in order (the worker's entry point)."""
    system = _worker_system(payload)
    return [run_one(spec, system, Path(base)) for spec in specs]


# ---- results ---------------------------------------------------------------------------------------
def _git_revision() -> str:
    """The revision of this code's checkout (``-dirty`` with uncommitted changes), or ``unknown``."""
    source = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=source,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


class ResultStore:
    """The Parquet results of a sweep: ``<out>/<name>.parquet`` and the part files of a sweep going on.

    Rows are kept by run ``key`` (the last row of a key wins). Parts are written atomically,
    so a killed sweep leaves whole files that the next start gathers.
    """

    def __init__(self, checked: CheckedSweep, out_dir: Path):
        import pyarrow as pa

        self.checked = checked
        sweep = checked.sweep
        self.path = Path(out_dir) / f"{sweep.name}.parquet"
        self.parts = Path(out_dir) / f"{sweep.name}.parts"
        axes = {}
        for study in sweep.studies:
            for axis in study.grid:
                axes[axis.name] = _arrow_type([v for v in axis.values])
            for axis in study.random:
                axes[axis.name] = pa.float64()
        types = {"status": pa.string(), "reason": pa.string(), "balanced": pa.bool_(), "worker": pa.string(),
                 "trajectory": pa.string()}
        self.schema = pa.schema([("key", pa.string()), ("study", pa.string()), ("controller", pa.string()),
                                 ("index", pa.int64()), *axes.items(),
                                 *[(c, types.get(c, pa.float64())) for c in RESULT_COLUMNS]])
        self.metadata = {"ip3d.sweep_file": str(sweep.path), "ip3d.sweep_text": sweep.text,
                         "ip3d.fmu_guids": json.dumps(checked.guids, sort_keys=True),
                         "ip3d.git_revision": _git_revision(),
                         "ip3d.studies": json.dumps([s.describe() for s in sweep.studies]),
                         "ip3d.controllers": json.dumps(list(sweep.controllers))}
        self.pending: list[dict] = []
        self.last_write = wallclock.monotonic()
        self.written_parts = 0

    def existing(self) -> dict[str, dict]:
        """Rows already on disk (the file and any parts a killed sweep left), by key."""
        import pyarrow.parquet as pq

        rows = {}
        files = ([self.path] if self.path.is_file() else []) + sorted(self.parts.glob("part-*.parquet"))
        for path in files:
            try:
                table = pq.read_table(path)
            except Exception as error:  # pyarrow raises ArrowInvalid, OSError
                raise SweepError(f"{path}: not a readable Parquet file ({error}); move it away or use another --out")
            if "key" not in table.column_names:
                raise SweepError(f"{path}: not the results of a sweep (no 'key' column)")
            for row in table.to_pylist():
                rows[row["key"]] = row
        return rows

    def add(self, rows: list[dict], force_write: bool = False) -> None:
        """Keep finished rows; write them as a part file at most every :data:`PART_SECONDS`.

        A row's trajectory (every signal of a chosen run) is written at once, as
        ``<name>.trajectories/<key>.parquet`` (column ``name [unit]`` per signal).
        """
        for row in rows:
            trajectory = row.pop("_trajectory", None)
            if trajectory is not None:
                row["trajectory"] = self._write_trajectory(row["key"], *trajectory)
        self.pending += rows
        if self.pending and (force_write or wallclock.monotonic() - self.last_write >= PART_SECONDS):
            self._write_part()

    def _write_trajectory(self, key: str, columns: dict, units: dict) -> str:
        import pyarrow as pa
        import pyarrow.parquet as pq

        folder = self.path.with_name(f"{self.checked.sweep.name}.trajectories")
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{key}.parquet"
        table = pa.table({name: pa.array(values, type=pa.float64()) for name, values in columns.items()})
        table = table.replace_schema_metadata({"ip3d.units": json.dumps(units)})
        temporary = path.with_name(f".{path.name}.tmp")
        pq.write_table(table, temporary)
        os.replace(temporary, path)
        return f"{folder.name}/{path.name}"

    def _write_part(self) -> None:
        self.parts.mkdir(parents=True, exist_ok=True)
        path = self.parts / f"part-{os.getpid()}-{wallclock.time_ns()}-{self.written_parts:06d}.parquet"
        self._write(path, self.pending)
        self.written_parts += 1
        self.pending = []
        self.last_write = wallclock.monotonic()

    def _write(self, path: Path, rows: list[dict]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist([{c: row.get(c) for c in self.schema.names} for row in rows],
                                     schema=self.schema.with_metadata(self.metadata))
        temporary = path.with_name(f".{path.name}.tmp")
        pq.write_table(table, temporary)
        os.replace(temporary, path)

    def gather(self) -> tuple[int, int]:
        """Write every row of the current runs into the one file; remove the parts.

        Rows of runs the sweep no longer has (its file was changed) are not carried over:
        the file holding them is kept as ``<name>.parquet.previous``. Returns (rows, dropped,
        failed): the rows written, left out, and those of runs that ``failed``.
        """
        if self.pending:
            self._write_part()
        rows = self.existing()
        keys = {run.key: n for n, run in enumerate(self.checked.runs)}
        dropped = [k for k in rows if k not in keys]
        if dropped and self.path.is_file():
            shutil.copyfile(self.path, self.path.with_name(self.path.name + ".previous"))
        kept = sorted((row for key, row in rows.items() if key in keys), key=lambda row: keys[row["key"]])
        self._write(self.path, kept)
        shutil.rmtree(self.parts, ignore_errors=True)
        return len(kept), len(dropped), sum(row["status"] == "failed" for row in kept)


def outputs_problem(out_dir: Path, name: str) -> str | None:
    """Why the results of sweep ``name`` cannot go into ``out_dir`` (checked before the runs,
    which would otherwise all run first), or None: ``<name>.parquet`` and its ``.previous``
    must be files, ``<name>.parts`` and ``<name>.trajectories`` folders, where they exist."""
    out_dir = Path(out_dir)
    for suffix, folder in ((".parquet", False), (".parquet.previous", False), (".parts", True),
                           (".trajectories", True)):
        path = out_dir / f"{name}{suffix}"
        if path.exists() and path.is_dir() != folder:
            return f"{path} exists and is not a {'folder' if folder else 'file'} (move it away or use another --out)"
    return None


def _arrow_type(values: list):
    import pyarrow as pa

    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    if all(isinstance(v, str) for v in values):
        return pa.string()
    raise SweepError(f"values of mixed types {values!r}")


# ---- progress -----------------------------------------------------------------------------------------
class SweepProgress:
    """Runs done of total, rate, ETA and runs not ``ok`` so far, on one line of stderr."""

    def __init__(self, total: int, skipped: int, stream=None):
        # sys.stderr as it is now (a default argument would keep the one of the import: a
        # redirected or closed stream, as in a second sweep of one process under pytest)
        stream = sys.stderr if stream is None else stream
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = self.failed = self.not_ok = 0
        self.started = self.last = wallclock.monotonic()
        self.tty = stream.isatty()

    def update(self, rows: list[dict]) -> None:
        self.done += len(rows)
        self.failed += sum(row["status"] == "failed" for row in rows)
        self.not_ok += sum(row["status"] != "ok" for row in rows)
        now = wallclock.monotonic()
        if self.done < self.total and now - self.last >= (0.5 if self.tty else 10.0):  # the last: close()
            self.last = now
            self._show(end="\r" if self.tty else "\n")

    def line(self) -> str:
        elapsed = max(wallclock.monotonic() - self.started, 1e-9)
        rate = self.done / elapsed
        remaining = self.total - self.done
        eta = f"{remaining / rate:.0f} s" if rate > 0 else "-"
        return (f"  {self.done}/{self.total} runs, {rate:.2f} runs/s, ETA {eta}, not ok {self.not_ok} "
                f"(failed {self.failed})" + (f"; {self.skipped} done before" if self.skipped else ""))

    def _show(self, end: str) -> None:
        self.stream.write(self.line() + " " * 4 + end)
        self.stream.flush()

    def close(self) -> None:
        self._show(end="\n")


# ---- the client's side -----------------------------------------------------------------------------------
def _batches(runs: list[Run], workers: int, runs_per_task: int) -> list[list[Run]]:
    """Runs of one system in tasks (submitted in this order): ``runs_per_task`` each, or by
    default shrinking as the sweep goes, each a quarter of a worker's share of the runs left
    (at most 25, at least 1): few tasks while there are many runs (Dask's cost per task), and
    small ones at the end, so the workers finish together (with equal tasks of 25 runs, one
    worker's last task was a tenth of a 4 s sweep on 2 workers)."""
    workers = max(workers, 1)
    batches = []
    for controller in dict.fromkeys(run.controller for run in runs):
        same = [run for run in runs if run.controller == controller]
        k = 0
        while k < len(same):
            size = runs_per_task or max(1, min(25, math.ceil((len(same) - k) / (4 * workers))))
            batches.append(same[k:k + size])
            k += size
    return batches


def connect(workers: int | None, scheduler: str | None):
    """A Dask client: a local cluster of single-threaded worker processes, or an existing scheduler."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="20s"), None
    # the workers load this module first (dask_setup): Ctrl-C is the client's to handle
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR, scheduler_port=0,
                           preload=[__name__])
    try:
        return Client(cluster), cluster
    except BaseException:
        cluster.close()
        raise


def dask_setup(worker) -> None:
    """Preload of the local cluster's workers: a Ctrl-C at the terminal reaches every process
    of its group; the client keeps the finished rows and closes the cluster, so the workers
    ignore it (rather than each printing a traceback)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_sweep(checked: CheckedSweep, out_dir: Path, workers: int | None = None, scheduler: str | None = None,
              force: bool = False, echo=print) -> dict:
    """Run the runs of ``checked`` not yet in its results file; gather the file.

    Returns ``{"path", "total", "run", "skipped", "not_ok", "failed"}`` (``not_ok``: of the
    runs run now; ``failed``: rows of failed runs in the file, earlier ones too) and, if it ran any,
    ``workers``, ``connect_s`` (starting or reaching the cluster, sending the systems and
    warming each worker up: :func:`warm_up`) and ``compute_s`` (from the first task sent to
    the last row back) [s]. Raises
    :class:`SweepInterrupted` on Ctrl-C after writing every finished row.
    """
    from distributed import as_completed, wait

    store = ResultStore(checked, out_dir)
    done = {} if force else store.existing()
    todo = [run for run in checked.runs if run.key not in done]
    skipped = len(checked.runs) - len(todo)
    progress = SweepProgress(len(todo), skipped)
    summary = {"path": store.path, "total": len(checked.runs), "run": 0, "skipped": skipped, "not_ok": 0, "failed": 0}
    if skipped:
        echo(f"  {skipped} of {len(checked.runs)} runs are in {store.path} already" +
             ("" if todo else ": nothing to run (--force runs them again)"))
    if not todo:
        summary["failed"] = store.gather()[2]
        return summary
    client = cluster = None
    futures = []
    try:
        connecting = wallclock.perf_counter()
        client, cluster = connect(workers, scheduler)
        n_workers = len(client.scheduler_info()["workers"]) or 1
        payloads = {}
        for label, path in checked.systems.items():
            content = path.read_bytes()
            payload = (path.name, hashlib.sha256(content).hexdigest(), content)
            payloads[label] = client.scatter(payload, broadcast=True, hash=False)
        used = {run.controller for run in todo}
        warming = [client.submit(warm_up, payloads[label], workers=[address], allow_other_workers=False, pure=False)
                   for address in client.scheduler_info()["workers"] for label in payloads if label in used]
        wait(warming)  # a failure here shows again in the runs' rows, with its reason
        for future in warming:
            future.release()
        summary["connect_s"] = wallclock.perf_counter() - connecting
        echo(f"  {len(todo)} runs on {n_workers} worker(s) ({scheduler or 'local cluster'})")
        batches = _batches(todo, n_workers, checked.sweep.runs_per_task)
        submitting = wallclock.perf_counter()
        by_future = {}
        for batch in batches:
            future = client.submit(run_batch, [run.spec() for run in batch], payloads[batch[0].controller],
                                   str(checked.sweep.base), pure=False)
            by_future[future] = batch
            futures.append(future)
        for future in as_completed(futures):
            batch = by_future.pop(future)
            if future.status == "error":  # the worker died or the task could not run: its runs are rows
                error = future.exception()
                rows = [{"key": run.key, "study": run.study, "controller": run.controller, "index": run.index,
                         **run.values, "status": "failed", "balanced": False,
                         "reason": f"task failed: {type(error).__name__}: {error}"} for run in batch]
            else:
                rows = future.result()
            future.release()
            store.add(rows)
            progress.update(rows)
        summary["compute_s"] = wallclock.perf_counter() - submitting
        summary["workers"] = n_workers
        progress.close()
    except KeyboardInterrupt:
        progress.close()
        if client is not None:
            client.cancel(futures)
        store.gather()
        raise SweepInterrupted(progress.done + skipped, len(checked.runs), store.path) from None
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    rows, dropped, failed = store.gather()
    summary.update(run=progress.done, not_ok=progress.not_ok, failed=failed)
    if dropped:
        echo(f"  {dropped} rows of runs the sweep no longer has were left out (kept in {store.path}.previous)")
    return summary


def export_scenarios(checked: CheckedSweep, folder: Path) -> list[Path]:
    """Write each run's scenario as a TOML file (``ip3d simulate`` runs one as the sweep ran it)."""
    from ip3d.cosim.sweeps.file import scenario_toml

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for run in checked.runs:
        data = dict(run.data)
        name = f"{run.study}-{run.controller}-{run.index}"
        data["label"] = name
        data["system"] = str(checked.systems[run.controller])
        paths.append(folder / f"{name}.toml")
        paths[-1].write_text(f"# {checked.sweep.path}: study {run.study}, controller {run.controller}, run "
                             f"{run.index}, key {run.key}\n" + scenario_toml(data))
    return paths
