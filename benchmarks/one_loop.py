"""Issue 22's figures: every kind of run against the floor, measured side by side in one run.

The floor is the compiled stepping (``ip3d.cosim.stepper``) of the scenario's two FMUs (rig and
controller, the scenario's start values, FMU instances reused as a sweep worker has them:
reset + initialize + run) connected directly, with no other block: what any run of the
scenario must at least cost. Against it, in the same process and interleaved (best of the
repeats, garbage collection off):

* the default scenario (``SCENARIO``) with the ideal sensor, by the loop of ``ip3d simulate``
  (``ip3d.cosim.stepper.simulate_fastest``) and by the Python master (``ip3d.cosim.master.simulate``,
  the specification; what ``ip3d simulate`` ran before issue 22), on the same reused instances;
* one sweep run as a worker runs it (``ip3d.cosim.sweeps.sweep.run_one``: parse, assemble, reset, loop,
  figures), ``SWEEP_DURATION`` s, against the floor of the same duration;
* the vision scenario against the ideal one (the vision sensor's calibration is done once
  before the clock, as a process does it once per camera set-up);
* a sweep of ``SWEEP_RUNS`` runs through Dask on 1 and 2 local workers: runs/s, scaling, and
  the cost of a run through Dask against the in-process sweep run.

``python -m benchmarks.one_loop [--repeats N] [--systems DIR]`` runs this part alone (on
``build/systems`` by default); ``make bench`` runs it as part 10.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

from .fmu_calls import _timed

__all__ = ["measure", "format_part", "TARGETS"]

SCENARIO = "lqr"
"""``cosim/scenarios/<name>.toml`` (8 s: released at 3 deg, a 5 cm setpoint step at 4 s)."""
SWEEP_DURATION = 5.0
"""Simulated time of a sweep run [s] (robustness.toml's)."""
SWEEP_RUNS = 384
"""Runs of the Dask sweep on each cluster size (a few seconds each: a sweep of 96 runs, one
second, swung from 73 % to 106 % scaling between three runs here)."""
TARGETS = {"simulate": 1.5, "sweep_run": 1.5, "scaling": 0.90, "dask": 0.10, "vision": 1.5}
"""Issue 22's targets: ratios to the floor, the scaling 1 -> 2 workers, Dask's share over a
run in process, the vision scenario's ratio to the ideal one."""


def _scenario(systems_dir: Path, kind: str, duration: float | None = None):
    from ip3d.cosim.scenario import SCENARIO_DIR, load_scenario

    scenario = load_scenario(SCENARIO_DIR / f"{SCENARIO}.toml", systems_dir)
    scenario.sensor.kind = kind
    if duration is not None:
        scenario.duration = duration
    return scenario


def _floor_system(scenario, ssp, cache):
    """The scenario's FMU blocks alone, connected as the ``.ssp`` connects them."""
    from ip3d.cosim.master import Connection, System
    from ip3d.cosim.scenario import assemble_system

    full = assemble_system(scenario, ssp, cache.make)
    fmus = {name: block for name, block in full.blocks.items() if name in ssp.components}
    return System(fmus, [Connection(*c) for c in ssp.connections])


def time_loops(systems_dir: Path, repeats: int) -> dict:
    """The floor, the ideal scenario (compiled and Python master), the vision scenario and
    one sweep run, interleaved in this process (best of ``repeats`` each, seconds).

    Returns
    -------
    dict
        ``duration``, ``steps``, ``floor_s``, ``compiled_s``, ``python_s``, ``vision_s``,
        ``frames``; ``sweep_duration``, ``sweep_floor_s``, ``sweep_run_s``; the same with
        ``_cpu_s``: this process's CPU time (less of the machine's load in it); ``identical``
        (the compiled ideal run equals the Python master's, bit for bit).
    """
    import hashlib

    import numpy as np

    from ip3d.cosim.master import simulate
    from ip3d.cosim.scenario import assemble_system, build_system
    from ip3d.cosim.ssp import read_ssp
    from ip3d.cosim.stepper import simulate_fastest
    from ip3d.cosim.sweeps.sweep import BlockCache, ReusedFmuBlock, _WorkerSystem, check_sweep, run_one
    from ip3d.cosim.sweeps.file import load_sweep

    ideal, vision = _scenario(systems_dir, "ideal"), _scenario(systems_dir, "vision")
    short = _scenario(systems_dir, "direct", SWEEP_DURATION)
    _, warm = build_system(vision)  # the camera's calibration, once per process (not timed)
    warm.cleanup()
    ssp = read_ssp(ideal.system)
    cache = BlockCache(ReusedFmuBlock)
    with tempfile.TemporaryDirectory(prefix="ip3d-bench-loop-") as tmp:
        checked = check_sweep(load_sweep(_sweep_file(Path(tmp), systems_dir, 1)))
    run = checked.runs[0]
    content = checked.systems[run.controller].read_bytes()
    worker = _WorkerSystem("LQRLoop.ssp", hashlib.sha256(content).hexdigest(), content)
    times = {key: [] for key in ("floor", "compiled", "python", "vision", "sweep_floor", "sweep_run")}
    cpu = {key: [] for key in times}
    results = {}
    try:
        jobs = {"floor": lambda: simulate_fastest(_floor_system(ideal, ssp, cache), ideal.duration, ideal.step),
                "compiled": lambda: simulate_fastest(assemble_system(ideal, ssp, cache.make), ideal.duration, ideal.step),
                "python": lambda: simulate(assemble_system(ideal, ssp, cache.make), ideal.duration, ideal.step),
                "vision": lambda: simulate_fastest(assemble_system(vision, ssp, cache.make), vision.duration,
                                                   vision.step),
                "sweep_floor": lambda: simulate_fastest(_floor_system(short, ssp, cache), short.duration, short.step),
                "sweep_run": lambda: run_one(run.spec(), worker, checked.sweep.base)}
        for job in jobs.values():  # the first runs instantiate the FMUs and load the loop
            job()
        for _ in range(repeats):
            for key, job in jobs.items():
                started = time.process_time()
                times[key].append(_timed(lambda: results.update({key: job()})))
                cpu[key].append(time.process_time() - started)
        if results["sweep_run"]["status"] != "ok":
            raise RuntimeError(f"the sweep run ended {results['sweep_run']['status']}: {results['sweep_run']['reason']}")
        for key in ("compiled", "python", "vision"):
            if not results[key].complete:
                raise RuntimeError(f"the {key} run ended {results[key].outcome}: {results[key].reason}")
        identical = all(np.array_equal(results["compiled"][c], results["python"][c], equal_nan=True)
                        for c in results["python"].columns)
    finally:
        worker.close()
        cache.release()
        ssp.cleanup()
    best = {f"{key}_s": min(values) for key, values in times.items()}
    best.update({f"{key}_cpu_s": min(values) for key, values in cpu.items()})
    return {"duration": ideal.duration, "steps": int(round(ideal.duration / ideal.step)),
            "frames": int(math.floor(vision.duration * vision.sensor.camera_rate_hz + 1e-9)) + 1,
            "sweep_duration": SWEEP_DURATION, "identical": identical, **best}


def _sweep_file(folder: Path, systems_dir: Path, runs: int, duration: float = SWEEP_DURATION) -> Path:
    """A sweep of ``runs`` start tilts (all balanced) of the scenario, ideal sensor, ``duration`` [s]."""
    from ip3d.cosim.scenario import SCENARIO_DIR

    tilts = ", ".join(f"{1.0 + 2.5 * k / max(runs - 1, 1):.6f}" for k in range(runs))
    path = folder / "bench.toml"
    path.write_text(f'name = "bench"\nbase = "{SCENARIO_DIR / f"{SCENARIO}.toml"}"\n'
                    f'controllers = {{ LQR = "{Path(systems_dir).resolve() / "LQRLoop.ssp"}" }}\n'
                    f'[set]\nduration = {duration}\n"sensor.kind" = "ideal"\n'
                    f'[[study]]\nname = "tilt"\n[[study.grid]]\nfields = ["initial.psi_deg", "initial.theta_deg"]\n'
                    f'name = "tilt_deg"\nvalues = [{tilts}]\n')
    return path


def time_dask(systems_dir: Path, worker_counts=(1, 2), repeats: int = 1) -> list[dict]:
    """``SWEEP_RUNS`` runs through ``ip3d.cosim.sweeps.sweep.run_sweep`` on local clusters of
    each size, ``repeats`` times interleaved; the fastest sweep of each size.

    Returns
    -------
    list of dict
        ``workers``, ``runs``, ``connect_s``, ``compute_s`` [s], ``runs_per_s``, ``median_run_s``
        and ``sum_run_s`` (the runs' wall times on their workers [s]), ``not_ok``.
    """
    import pyarrow.parquet as pq

    from ip3d.cosim.sweeps.sweep import check_sweep, run_sweep
    from ip3d.cosim.sweeps.file import load_sweep

    rows = []
    with tempfile.TemporaryDirectory(prefix="ip3d-bench-dask-") as tmp:
        checked = check_sweep(load_sweep(_sweep_file(Path(tmp), systems_dir, SWEEP_RUNS)))
        best = {}
        for attempt in range(repeats):
            for workers in worker_counts:
                summary = run_sweep(checked, Path(tmp) / f"out{workers}-{attempt}", workers=workers,
                                    echo=lambda line: None)
                walls = [row["wall_s"] for row in pq.read_table(summary["path"]).to_pylist()]
                row = {"workers": summary["workers"], "runs": summary["run"], "connect_s": summary["connect_s"],
                       "compute_s": summary["compute_s"], "runs_per_s": summary["run"] / summary["compute_s"],
                       "median_run_s": statistics.median(walls), "sum_run_s": sum(walls),
                       "not_ok": summary["not_ok"]}
                if workers not in best or row["runs_per_s"] > best[workers]["runs_per_s"]:
                    best[workers] = row
        rows = [best[workers] for workers in worker_counts]
    return rows


def _runs_in_process(systems_dir: Path, runs: int, wait_for_start: bool = False) -> float:
    """Wall time [s] of ``runs`` sweep runs, one after the other in this process, as a worker
    runs them (after a first run that loads everything; with ``wait_for_start``, then
    "ready" on stdout and a line read from stdin before the clock starts)."""
    import hashlib

    from ip3d.cosim.sweeps.sweep import _WorkerSystem, check_sweep, run_one
    from ip3d.cosim.sweeps.file import load_sweep

    with tempfile.TemporaryDirectory(prefix="ip3d-bench-machine-") as tmp:
        checked = check_sweep(load_sweep(_sweep_file(Path(tmp), systems_dir, runs)))
    content = checked.systems["LQR"].read_bytes()
    worker = _WorkerSystem("LQRLoop.ssp", hashlib.sha256(content).hexdigest(), content)
    try:
        run_one(checked.runs[0].spec(), worker, checked.sweep.base)
        if wait_for_start:  # set up: the timed runs of all the processes start together
            print("ready", flush=True)
            sys.stdin.readline()
        started = time.perf_counter()
        for run in checked.runs:
            run_one(run.spec(), worker, checked.sweep.base)
        return time.perf_counter() - started
    finally:
        worker.close()


def time_machine_scaling(systems_dir: Path, runs: int = SWEEP_RUNS, repeats: int = 3) -> dict:
    """The machine's own scaling, without Dask: ``runs`` sweep runs in one process, then in
    two processes at once (each ``runs``), best of ``repeats``. What two workers can at best give on these cores
    (shared caches, memory, the VM's scheduling); Dask's scaling is measured against it."""
    import subprocess

    code = ("import sys; from pathlib import Path; from benchmarks.one_loop import _runs_in_process; "
            f"print(_runs_in_process(Path(sys.argv[1]), {runs}, True))")
    root = Path(__file__).resolve().parent.parent

    def processes(count):
        started = [subprocess.Popen([sys.executable, "-c", code, str(Path(systems_dir).resolve())], cwd=root,
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True) for _ in range(count)]
        for process in started:  # every process set up (imports, system, first run) before any clock starts
            if process.stdout.readline().strip() != "ready":
                raise RuntimeError("a timing process ended before its runs")
        for process in started:
            process.stdin.write("go\n")
            process.stdin.flush()
        return [float(p.communicate(timeout=600)[0].strip().splitlines()[-1]) for p in started]

    ones, twos = [], []
    for _ in range(repeats):  # interleaved, the best of each: the VM's own swings are as large as the effect
        ones.append(processes(1)[0])
        twos.append(processes(2))
    one, two = min(ones), min(twos, key=max)
    return {"runs": runs, "one_s": one, "two_s": two, "scaling": (2 * runs / max(two)) / (2 * runs / one)}


def measure(systems_dir: Path, repeats: int, echo) -> dict:
    """Every figure of this part (see the module docstring)."""
    echo(f"   floor, {SCENARIO} ideal (compiled, Python master), vision, one sweep run x {repeats}, interleaved")
    results = {"loops": time_loops(systems_dir, repeats)}
    echo(f"   a sweep of {SWEEP_RUNS} runs of {SWEEP_DURATION:g} s on 1, then 2 local Dask workers x {repeats}")
    results["dask"] = time_dask(systems_dir, repeats=repeats)
    echo(f"   the machine's scaling: {SWEEP_RUNS} runs in one process, then in two processes at once (no Dask)")
    results["machine"] = time_machine_scaling(systems_dir, repeats=repeats)
    return results


def _verdict(value: float, target: float, below: bool = True) -> str:
    return "met" if (value <= target if below else value >= target) else "NOT met"


def format_part(results: dict, repeats: int) -> list[str]:
    """The lines of this part of the table."""
    loops, dask = results["loops"], results["dask"]
    floor, sweep_floor = loops["floor_s"], loops["sweep_floor_s"]
    steps = loops["steps"]
    lines = [f"10. One compiled loop (issue 22): ratios to the floor measured in this run (best of {repeats}; "
             "a shared machine: noisy)",
             f"  floor: the {SCENARIO} scenario's rig and controller FMUs alone, compiled loop, reused instances: "
             f"{floor * 1e3:.1f} ms for {loops['duration']:g} s ({floor / steps * 1e6:.2f} us/step), "
             f"{sweep_floor * 1e3:.1f} ms for {loops['sweep_duration']:g} s",
             f"  {'run':<62} {'ms':>8} {'us/step':>8} {'x floor':>8} {'CPU x':>6} {'target':>7}"]

    def row(label, key, reference, target=None, n=steps):
        seconds, ratio = loops[f"{key}_s"], loops[f"{key}_s"] / loops[f"{reference}_s"]
        verdict = f"<= {target:g} {_verdict(ratio, target)}" if target else ""
        lines.append(f"  {label:<62} {seconds * 1e3:8.1f} {seconds / n * 1e6:8.2f} {ratio:8.2f} "
                     f"{loops[f'{key}_cpu_s'] / loops[f'{reference}_cpu_s']:6.2f}  {verdict}")

    row(f"{SCENARIO}, ideal sensor: ip3d simulate's loop (compiled)", "compiled", "floor", TARGETS["simulate"])
    row(f"{SCENARIO}, ideal sensor: the Python master (before issue 22)", "python", "floor")
    short_steps = int(round(loops["sweep_duration"] / 1e-3))
    row(f"one sweep run, {loops['sweep_duration']:g} s (parse, assemble, reset, loop, figures)", "sweep_run",
        "sweep_floor", TARGETS["sweep_run"], short_steps)
    lines.append(f"  (x floor: wall time, CPU x: this process's CPU time, over the floor's; compiled against the "
                 f"Python master: {'bit-identical' if loops['identical'] else 'DIFFERENT'})")
    ratio = loops["vision_s"] / loops["compiled_s"]
    lines.append(f"  {SCENARIO}, vision sensor: {loops['vision_s'] * 1e3:.0f} ms ({loops['duration'] / loops['vision_s']:.1f}x "
                 f"real time, {loops['frames']} frames, {(loops['vision_s'] - loops['compiled_s']) / loops['frames'] * 1e3:.3f} "
                 f"ms per frame over the ideal run); against the ideal one {ratio:.2f}x "
                 f"(target <= {TARGETS['vision']:g}: {_verdict(ratio, TARGETS['vision'])}); CPU time "
                 f"{loops['vision_cpu_s'] * 1e3:.0f} ms ({loops['duration'] / loops['vision_cpu_s']:.1f}x real time, "
                 f"{loops['vision_cpu_s'] / loops['compiled_cpu_s']:.2f}x the ideal one's)")
    lines += [f"  Dask: {SWEEP_RUNS} runs of {loops['sweep_duration']:g} s, ideal sensor, local cluster (the fastest of "
              f"{repeats} sweeps of each size)",
              f"  {'workers':>7} {'start [s]':>10} {'runs [s]':>9} {'runs/s':>8} {'median run [ms]':>16} "
              f"{'vs in-process':>14} {'Dask overhead':>14} {'not ok':>7}"]
    for entry in dask:
        through = entry["compute_s"] * entry["workers"] / entry["runs"]
        overhead = entry["compute_s"] * entry["workers"] / entry["sum_run_s"] - 1
        lines.append(f"  {entry['workers']:>7} {entry['connect_s']:10.2f} {entry['compute_s']:9.2f} "
                     f"{entry['runs_per_s']:8.1f} {entry['median_run_s'] * 1e3:16.1f} "
                     f"{through / loops['sweep_run_s'] - 1:+13.0%} {overhead:+13.1%} {entry['not_ok']:>7}")
    one = next((e for e in dask if e["workers"] == 1), None)
    two = next((e for e in dask if e["workers"] == 2), None)
    if one and two:
        scaling = two["runs_per_s"] / (2 * one["runs_per_s"])
        lines.append(f"  scaling 1 -> 2 workers: {scaling:.0%} (target >= {TARGETS['scaling']:.0%}: "
                     f"{_verdict(scaling, TARGETS['scaling'], below=False)})")
    machine = results.get("machine")
    if machine:
        lines.append(f"  the machine without Dask: {machine['runs']} runs in one process {machine['one_s']:.2f} s, in "
                     f"each of two at once {' and '.join(f'{t:.2f}' for t in machine['two_s'])} s: scaling "
                     f"{machine['scaling']:.0%} (best of {repeats}: the most two workers can give here)")
    lines += [f"  vs in-process: a worker's share of the sweep's wall time per run over the in-process sweep run "
              f"(target <= +{TARGETS['dask']:.0%});",
              "  Dask overhead: the same over the runs' own wall times on the workers (scheduling and transfer "
              "alone, without what a loaded machine takes from the workers)"]
    return lines


def main(argv: list[str] | None = None) -> int:
    from ip3d.paths import SYSTEMS_BUILD_DIR

    parser = argparse.ArgumentParser(prog="python -m benchmarks.one_loop", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--systems", type=Path, default=SYSTEMS_BUILD_DIR)
    args = parser.parse_args(argv)
    results = measure(args.systems, args.repeats, lambda line: print(line, file=sys.stderr, flush=True))
    print("\n".join(format_part(results, args.repeats)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
