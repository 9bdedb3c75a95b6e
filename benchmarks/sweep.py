"""Speed of ``ip3d sweep`` and of the master's step against other SSP masters, side by side.

* runs per second of a sweep of the 8 s LQR scenario with the ideal sensor on a local
  Dask cluster of 1 and of 2 workers (the cluster's start-up apart), and the scaling
  efficiency (runs/s on 2 over twice the runs/s on 1);
* the cost of a run inside the sweep (a worker's wall time per run: parse, assemble, FMU
  reset, simulate, figures) against a bare ``ip3d simulate`` of the same scenario
  (``build_system`` + ``simulate``: extract and instantiate, then run), and against the
  ``simulate`` call alone;
* microseconds per 1 ms step on ``LQRLoop.ssp`` as loaded (rig and controller, the .ssd's
  parameters): our master and the compiled stepping loop with FMU instances reused as a
  sweep worker has them, FMPy's
  ``simulate_ssp`` (end to end) and libcosim (``libcosimpy``, its default thread pool).
"""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

__all__ = ["measure", "format_part"]

RUNS = 24
"""Runs of the sweep measured on each cluster size."""
DURATION = 8.0
"""Simulated time of a run [s] (the default LQR scenario's)."""


def _sweep_file(folder: Path, systems_dir: Path) -> Path:
    """A sweep of ``RUNS`` start tilts (all balanced) of the LQR scenario, ideal sensor."""
    from .one_loop import _sweep_file as tilt_sweep

    return tilt_sweep(folder, systems_dir, RUNS, DURATION)


def time_sweeps(systems_dir: Path, worker_counts=(1, 2)) -> list[dict]:
    """Run the benchmark sweep on local clusters of each size.

    Returns
    -------
    list of dict
        ``workers``, ``runs``, ``connect_s``, ``compute_s`` [s], ``runs_per_s``, ``per_run_s``
        (mean wall time of a run on its worker [s]).
    """
    import pyarrow.parquet as pq

    from ip3d.cosim.sweeps.sweep import check_sweep, run_sweep
    from ip3d.cosim.sweeps.file import load_sweep

    rows = []
    with tempfile.TemporaryDirectory(prefix="ip3d-bench-sweep-") as tmp:
        checked = check_sweep(load_sweep(_sweep_file(Path(tmp), systems_dir)))
        for workers in worker_counts:
            out = Path(tmp) / f"out{workers}"
            summary = run_sweep(checked, out, workers=workers, echo=lambda line: None)
            walls = [row["wall_s"] for row in pq.read_table(summary["path"]).to_pylist()]
            rows.append({"workers": summary["workers"], "runs": summary["run"], "connect_s": summary["connect_s"],
                         "compute_s": summary["compute_s"], "runs_per_s": summary["run"] / summary["compute_s"],
                         "per_run_s": statistics.mean(walls), "failed": summary["not_ok"]})
    return rows


def time_bare_run(systems_dir: Path, repeats: int) -> dict:
    """A run of the benchmark scenario three ways in this process, interleaved (best of ``repeats``):
    as a sweep worker runs it (``ip3d.cosim.sweeps.sweep.run_one``: parse, assemble, FMU reset, simulate,
    figures), as ``ip3d simulate`` does (``build_system`` + ``simulate``), and ``simulate`` alone.

    Returns
    -------
    dict
        ``sweep_s``, ``run_s`` and ``simulate_s`` [s].
    """
    import hashlib

    from ip3d.cosim.master import simulate
    from ip3d.cosim.scenario import build_system, parse_scenario
    from ip3d.cosim.sweeps.sweep import _WorkerSystem, check_sweep, run_one
    from ip3d.cosim.sweeps.file import load_sweep

    with tempfile.TemporaryDirectory(prefix="ip3d-bench-sweep-") as tmp:
        checked = check_sweep(load_sweep(_sweep_file(Path(tmp), systems_dir)))
    run = checked.runs[0]
    content = checked.systems[run.controller].read_bytes()
    worker = _WorkerSystem("LQRLoop.ssp", hashlib.sha256(content).hexdigest(), content)
    scenario = parse_scenario(run.data, checked.sweep.base)
    in_sweep, whole, alone = [], [], []
    try:
        run_one(run.spec(), worker, checked.sweep.base)  # the first run instantiates the FMUs
        for _ in range(repeats):
            started = time.perf_counter()
            row = run_one(run.spec(), worker, checked.sweep.base)
            in_sweep.append(time.perf_counter() - started)
            if row["status"] != "ok":
                raise RuntimeError(f"the benchmark run ended {row['status']}: {row['reason']}")
            started = time.perf_counter()
            system, ssp = build_system(scenario)
            try:
                begun = time.perf_counter()
                simulate(system, scenario.duration, scenario.step)
                alone.append(time.perf_counter() - begun)
            finally:
                ssp.cleanup()
            whole.append(time.perf_counter() - started)
    finally:
        worker.close()
    return {"sweep_s": min(in_sweep), "run_s": min(whole), "simulate_s": min(alone)}


def time_steps(systems_dir: Path, repeats: int) -> dict:
    """Seconds per 1 ms step of ``LQRLoop.ssp`` as loaded, by three masters (best of ``repeats``).

    Returns
    -------
    dict
        ``steps``, ``ours_s`` (our master, FMU instances reused: reset + initialize + run),
        ``fmpy_s`` (``simulate_ssp``, end to end), ``libcosim_s`` (``simulate_until`` of a
        loaded execution) and ``libcosim_load_s`` (``from_ssp_file``), per step; ``check``:
        whether ours and libcosim end at the same rig outputs.
    """
    from fmpy.ssp.simulation import simulate_ssp

    from ip3d.cosim.master import Connection, System, simulate
    from ip3d.cosim.ssp import read_ssp
    from ip3d.cosim.stepper import simulate_compiled
    from ip3d.cosim.sweeps.sweep import BlockCache, ReusedFmuBlock

    from .cosim_master import _parameter_set

    path = Path(systems_dir) / "LQRLoop.ssp"
    steps = int(round(DURATION / 1e-3))
    ssp = read_ssp(path)
    cache = BlockCache(ReusedFmuBlock)
    ours, compiled, final = [], [], {}
    try:
        for k in range(repeats + 1):  # the first run instantiates; the others reuse, as a sweep worker does
            blocks = {name: cache.make(name, ssp.fmu_path(name), component.parameters)
                      for name, component in ssp.components.items()}
            system = System(blocks, [Connection(*c) for c in ssp.connections])
            for master, times in ((simulate, ours), (simulate_compiled, compiled)):  # side by side
                started = time.perf_counter()
                result = master(system, DURATION, 1e-3)
                if k:
                    times.append(time.perf_counter() - started)
                final.setdefault(master.__name__, result)
        final["ours"] = [float(final["simulate"][f"rig.{p}"][-1]) for p in ("psi", "x", "theta", "y")]
        identical = all((final["simulate"][c] == final["simulate_compiled"][c]).all() for c in final["simulate"].columns)
    finally:
        cache.release()
        ssp.cleanup()
    parameters = _parameter_set(path)
    fmpy = []
    for _ in range(repeats):
        started = time.perf_counter()
        simulate_ssp(str(path), stop_time=DURATION, step_size=1e-3, parameter_set=parameters)
        fmpy.append(time.perf_counter() - started)
    libcosim, load = _time_libcosim(path, steps, repeats, final)
    agree = final.get("libcosim") is not None and all(
        abs(a - b) <= 1e-9 * max(1.0, abs(a)) for a, b in zip(final["ours"], final["libcosim"]))
    return {"steps": steps, "ours_s": min(ours) / steps, "compiled_s": min(compiled) / steps,
            "compiled_check": "bit-identical" if identical else "DIFFERENT", "fmpy_s": min(fmpy) / steps,
            "libcosim_s": min(libcosim) / steps if libcosim else None, "libcosim_load_s": load,
            "check": "agree to 1e-9" if agree else f"differ: ours {final['ours']}, libcosim {final.get('libcosim')}"}


def _time_libcosim(path: Path, steps: int, repeats: int, final: dict) -> tuple[list[float], float | None]:
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        return [], None
    log_output_level(CosimLogLevel.ERROR)
    times, load = [], []
    for _ in range(repeats):
        started = time.perf_counter()
        execution = CosimExecution.from_ssp_file(str(path), step_size=1_000_000)
        load.append(time.perf_counter() - started)
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        started = time.perf_counter()
        if not execution.simulate_until(steps * 1_000_000):
            raise RuntimeError(f"libcosim failed to run {path}")
        times.append(time.perf_counter() - started)
        rig = execution.slave_index_from_instance_name("rig")
        refs = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
                for v in execution.slave_variables(rig)}
        final["libcosim"] = [float(v) for v in observer.last_real_values(rig, [refs[p] for p in ("psi", "x", "theta", "y")])]
        del execution, observer
    return times, min(load)


def measure(systems_dir: Path, repeats: int, echo) -> dict:
    """Every figure of this part (see the module docstring)."""
    echo(f"   sweep of {RUNS} runs of {DURATION:g} s (LQR, ideal sensor) on 1, then 2 local workers")
    results = {"sweeps": time_sweeps(systems_dir)}
    echo(f"   bare run of the same scenario x {repeats}")
    results["bare"] = time_bare_run(systems_dir, repeats)
    echo(f"   LQRLoop.ssp: our master, fmpy.ssp.simulate_ssp, libcosim x {repeats}")
    results["steps"] = time_steps(systems_dir, repeats)
    return results


def format_part(results: dict, repeats: int) -> list[str]:
    """The lines of this part of the table."""
    sweeps, bare, steps = results["sweeps"], results["bare"], results["steps"]
    one = next((row for row in sweeps if row["workers"] == 1), None)
    lines = [f"8. ip3d sweep: {RUNS} runs of the {DURATION:g} s LQR scenario, ideal sensor, local Dask cluster "
             "(measured on a shared machine: noisy)",
             f"  {'workers':>7} {'start [s]':>10} {'runs [s]':>9} {'runs/s':>8} {'runs/s/worker':>14} "
             f"{'per run [s]':>12} {'not ok':>7}"]
    for row in sweeps:
        lines.append(f"  {row['workers']:>7} {row['connect_s']:10.2f} {row['compute_s']:9.2f} {row['runs_per_s']:8.2f} "
                     f"{row['runs_per_s'] / row['workers']:14.2f} {row['per_run_s']:12.3f} {row['failed']:>7}")
    two = next((row for row in sweeps if row["workers"] == 2), None)
    if one and two:
        lines.append(f"  scaling efficiency 1 -> 2 workers: {two['runs_per_s'] / (2 * one['runs_per_s']):.0%} "
                     "(target >= 90 %); target >= 100 runs/s on 2 cores")
    lines += [f"  one run in this process, side by side (best of {repeats}): as a sweep worker runs it "
              f"{bare['sweep_s']:.3f} s, bare ip3d simulate (build_system + simulate) {bare['run_s']:.3f} s, "
              f"simulate() alone {bare['simulate_s']:.3f} s",
              f"  per-run overhead of the sweep: {bare['sweep_s'] / bare['run_s'] - 1:+.1%} against the bare run, "
              f"{bare['sweep_s'] / bare['simulate_s'] - 1:+.1%} against simulate() alone (target <= +10 %)"]
    if one:
        lines.append(f"  per run through Dask on 1 worker (runs [s] / runs): {one['compute_s'] / one['runs']:.3f} s "
                     f"({one['compute_s'] / one['runs'] / bare['sweep_s'] - 1:+.1%} over the in-process sweep run)")
    lines += ["", f"  LQRLoop.ssp as loaded, {steps['steps']} steps of 1 ms (best of {repeats})",
              f"  {'master':<62} {'us/step':>8} {'real-time':>10}"]
    entries = [("ours: ip3d.cosim.master, FMU instances reused (reset + init + run)", steps["ours_s"]),
               ("FMPy: fmpy.ssp.simulate_ssp, end to end", steps["fmpy_s"])]
    if steps["libcosim_s"] is not None:
        entries.append(("libcosim (libcosimpy), default thread pool: simulate_until", steps["libcosim_s"]))
    entries.append((f"compiled stepping loop (ip3d.cosim.stepper), reused instances", steps["compiled_s"]))
    for label, seconds in entries:
        lines.append(f"  {label:<62} {seconds * 1e6:8.2f} {1e-3 / seconds:9.0f}x")
    lines.append(f"  (compiled loop against our master: {steps['compiled_check']}; target <= 2 us/step)")
    if steps["libcosim_load_s"] is not None:
        lines.append(f"  (libcosim's from_ssp_file: {steps['libcosim_load_s'] * 1e3:.0f} ms; final rig outputs, ours "
                     f"vs libcosim: {steps['check']})")
    return lines
