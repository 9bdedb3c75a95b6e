"""``python -m benchmarks``: build times, FMI call costs, co-simulation and vision speed, as one table.

Progress goes to stderr, the table to stdout. Options: ``--steps``, ``--evals``,
``--repeats`` and ``--no-build`` (skip the forced builds and time ``build/fmus``).
"""
from __future__ import annotations

import argparse
import math
import platform
import sys
import tempfile
from pathlib import Path

from . import bridge_timing, c_driver, cosim_master, fmu_build, fmu_calls, hybrid, one_loop, sweep, vision

STEP = 1e-3
"""Communication step [s]."""
SCENARIO = {"psi_0": math.radians(2.0), "theta_0": math.radians(1.0)}
"""Open-loop release of the rod (inputs at their start value 0 V): it falls, swings
through the bottom and back, so the adaptive integrator sees slow and fast motion."""
FIXED_STEP = {"solver.fixed_step": 1e-3}
"""The shell's switch from Dormand-Prince 5(4) to classical RK4 with this step [s]."""
INPUTS = {"Vx": 0.0, "Vy": 0.0}
"""Inputs that the co-simulation loop sets before every step."""


def progress(message: str) -> None:
    """One progress line on stderr."""
    print(message, file=sys.stderr, flush=True)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line; see the module docstring."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="DoSteps per repeat (default 5000)")
    parser.add_argument("--evals", type=int, default=20000,
                        help="derivative evaluations per repeat (default 20000)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats, best one reported (default 3)")
    parser.add_argument("--no-build", action="store_true",
                        help="skip the forced builds; time the FMUs in build/fmus")
    args = parser.parse_args(argv)
    if min(args.steps, args.evals, args.repeats) < 1:
        parser.error("--steps, --evals and --repeats must be >= 1")
    return args


def machine() -> str:
    """CPU, OS, Python, FMPy and compiler, for the table's header."""
    import fmpy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}; {platform.system()} {platform.release()}; Python {platform.python_version()}, "
            f"FMPy {fmpy.__version__}; {c_driver.compiler_version()}")


def agreement(a: list[float], b: list[float]) -> str:
    """``"identical"`` if equal bit for bit, else the largest relative difference."""
    if list(a) == list(b):
        return "identical"
    if len(a) != len(b):
        return f"different lengths ({len(a)} vs {len(b)})"
    worst = max(abs(x - y) / max(abs(x), abs(y), 1e-300) for x, y in zip(a, b))
    return f"differ (largest relative difference {worst:.1e})"


def measure_steps(exe: Path, rig: fmu_calls.Unpacked, args, extra: dict[str, float]) -> dict:
    """Python and C DoStep costs, the master loop and the final-state check, one integrator.

    Returns
    -------
    dict
        ``python_s``, ``loop_s`` (best seconds per step), ``c_ns`` (best ns per step), ``check``.
    """
    start = {**SCENARIO, **extra}
    python, final = fmu_calls.time_do_steps(rig, args.steps, STEP, args.repeats, start, rig.states)
    loop = fmu_calls.time_cosim_loop(rig, args.steps, STEP, args.repeats, start, INPUTS)
    c_run = c_driver.run_do_steps(exe, rig, args.steps, STEP, args.repeats, start, rig.states)
    c_final = [c_run.values[rig.vr[name]] for name in rig.states]
    return {"python_s": min(python), "loop_s": min(loop), "c_ns": min(c_run.ns_per_call),
            "check": agreement(final, c_final)}


def measure(args, work: Path) -> dict:
    """Run every benchmark; figures in seconds unless the key says otherwise.

    Parameters
    ----------
    args : argparse.Namespace
        From ``parse_args``.
    work : Path
        A temporary directory for the FMUs, the extracted Rig and the C driver.

    Returns
    -------
    dict
        ``builds`` (s by FMU, or None), ``fmu``, ``tolerance``, ``n_states``, ``n_outputs``,
        ``adaptive`` and ``fixed`` (see ``measure_steps``), ``derivatives`` (``python_s``,
        ``c_ns``, ``check``), ``cosim`` (``scenarios``, ``overhead``, ``fmpy``: see
        ``cosim_master``), ``vision`` (``detection``, ``rendering``, ``calibration``,
        ``loop``: see ``vision``).
    """
    from fmpy import read_model_description
    from ip3d.fmus.build import FMU_DIR

    results = {"builds": None}
    if args.no_build:
        rig_fmu = FMU_DIR / "Rig.fmu"
        if not rig_fmu.is_file():
            raise SystemExit(f"{rig_fmu} is missing: run `make fmus`, or drop --no-build")
    else:
        progress("1. forced FMU builds into a temporary directory")
        results["builds"] = fmu_build.time_builds(work / "fmus", echo=progress)
        rig_fmu = work / "fmus" / "Rig.fmu"
    fmu_dir = rig_fmu.parent
    results["fmu"] = rig_fmu
    results["tolerance"] = float(read_model_description(str(rig_fmu)).defaultExperiment.tolerance)
    rig = fmu_calls.unpack(rig_fmu, work / "Rig")
    results["n_states"], results["n_outputs"] = rig.n_states, len(rig.outputs)
    progress("   compiling the C driver")
    exe = c_driver.compile_driver(work / "driver")
    progress(f"2. {args.steps} DoSteps x {args.repeats}, adaptive integrator (Python, then C)")
    results["adaptive"] = measure_steps(exe, rig, args, {})
    progress(f"   {args.steps} DoSteps x {args.repeats}, fixed-step RK4 (Python, then C)")
    results["fixed"] = measure_steps(exe, rig, args, FIXED_STEP)
    progress(f"3. {args.evals} derivative evaluations x {args.repeats} (Python, then C)")
    python, dx = fmu_calls.time_derivatives(rig, args.evals, args.repeats, SCENARIO)
    c_run = c_driver.run_derivatives(exe, rig, args.evals, args.repeats, SCENARIO)
    results["derivatives"] = {"python_s": min(python), "c_ns": min(c_run.ns_per_call),
                              "check": agreement(dx, c_run.derivatives)}
    progress(f"5. co-simulation: packing the systems with the FMUs of {fmu_dir}")
    systems = cosim_master.pack_systems(fmu_dir, work / "systems", echo=progress)
    progress(f"   default scenarios ({', '.join(cosim_master.SCENARIOS)}) x {args.repeats}")
    cosim = {"scenarios": cosim_master.time_scenarios(systems, args.repeats)}
    progress(f"   master against the bare FMPy calls x {args.repeats}")
    cosim["overhead"] = cosim_master.time_overhead(systems, args.repeats)
    overhead = cosim["overhead"]
    overhead["check"] = agreement(overhead["master_final"], overhead["bare_final"])
    overhead["raw_check"] = agreement(overhead["master_final"], overhead["raw_final"])
    progress(f"   our master against fmpy.ssp.simulate_ssp x {args.repeats}")
    cosim["fmpy"] = cosim_master.time_against_fmpy(systems, args.repeats)
    results["cosim"] = cosim
    progress(f"6. vision: sphere detection at {len(vision.POSITIONS)} positions, tracking and full search x {args.repeats}")
    results["vision"] = {"detection": vision.time_detection(args.repeats)}
    progress(f"   rendering frames and calibrating x {args.repeats}")
    results["vision"]["rendering"] = vision.time_rendering(args.repeats)
    results["vision"]["calibration"] = vision.time_calibration(args.repeats)
    progress(f"   {vision.SCENARIO} scenario with sensor.kind = vision, then ideal x {args.repeats}")
    results["vision"]["loop"] = vision.time_sensor_in_loop(systems, args.repeats)
    progress("   accuracy: detection without noise, angles over a tilt sweep")
    results["vision"]["accuracy"] = vision.accuracy()
    progress(f"   the renderer and detector of {vision.PREVIOUS_VISION} (before issue 12), side by side x {args.repeats}")
    results["vision"]["previous"] = vision.time_previous(work, systems, args.repeats)
    progress("7. bridge: ip3d rig and ip3d bridge (LQR) for 5 s of real time")
    results["bridge"] = bridge_timing.run_both(5.0)
    progress("   the same with the live view: without it, served, and with a browser on the page (3 rounds)")
    results["bridge_view"] = bridge_timing.run_views(5.0)
    progress("8. ip3d sweep on local Dask clusters, and the master against libcosim")
    results["sweep"] = sweep.measure(systems, args.repeats, progress)
    progress("9. hybrid FMUs: the bouncing ball's events in CS and ME, the Rig against the previous pipeline")
    results["hybrid"] = hybrid.measure(work, rig_fmu, results["builds"], args.steps, STEP, args.repeats, SCENARIO, progress)
    progress("10. one compiled loop: every kind of run against the floor, side by side")
    results["one_loop"] = one_loop.measure(systems, args.repeats, progress)
    return results


def _row(label: str, python_us: float, c_ns: float) -> str:
    return f"  {label:<34} {python_us:12.2f} {c_ns:10.0f} {python_us * 1e3 / c_ns:10.1f}x"


def format_table(results: dict, args) -> str:
    """The report printed by ``main``."""
    lines = ["ip3d benchmarks", f"  machine: {machine()}", ""]
    if results["builds"] is not None:
        builds = results["builds"]
        lines += ["1. FMU build time (forced rebuild into a temporary directory)",
                  f"  {'FMU':<16} {'seconds':>8}"]
        lines += [f"  {name:<16} {seconds:8.2f}" for name, seconds in builds.items()]
        lines += [f"  {'total':<16} {sum(builds.values()):8.2f}", ""]
    else:
        lines += ["1. FMU build time: skipped (--no-build)", ""]
    adaptive, fixed, deriv = results["adaptive"], results["fixed"], results["derivatives"]
    duration = args.steps * STEP
    lines += [
        f"2. One fmi2DoStep of Rig, communication step {STEP * 1e3:g} ms "
        f"({args.steps} steps = {duration:g} s simulated, best of {args.repeats})",
        "  scenario: released from psi_0 = 2 deg, theta_0 = 1 deg, Vx = Vy = 0 (falls and swings)",
        f"  {'integrator':<34} {'Python [us]':>12} {'C [ns]':>10} {'Python/C':>11}",
        _row(f"adaptive DP5(4), tolerance {results['tolerance']:g}", adaptive["python_s"] * 1e6, adaptive["c_ns"]),
        _row(f"RK4, solver.fixed_step = {FIXED_STEP['solver.fixed_step']:g}", fixed["python_s"] * 1e6, fixed["c_ns"]),
        "",
        f"3. One Model Exchange derivative evaluation: fmi2SetContinuousStates + fmi2GetDerivatives "
        f"({args.evals} evaluations, best of {args.repeats})",
        f"  {'':<34} {'Python [us]':>12} {'C [ns]':>10} {'Python/C':>11}",
        _row(f"Set + Get, {results['n_states']} states", deriv["python_s"] * 1e6, deriv["c_ns"]),
        "",
        f"4. Real-time factor of Rig at {STEP * 1e3:g} ms steps (simulated s per wall s, best of {args.repeats})",
        f"  {'':<56} {'adaptive':>9} {'RK4':>9}",
    ]
    rtf = [("Python: fmi2DoStep only", "python_s", 1.0),
           (f"Python: SetReal(Vx, Vy) + DoStep + GetReal({results['n_outputs']} outputs)", "loop_s", 1.0),
           ("C: fmi2DoStep only", "c_ns", 1e-9)]
    for label, key, scale in rtf:
        lines.append(f"  {label:<56} {STEP / (adaptive[key] * scale):9.0f} {STEP / (fixed[key] * scale):9.0f}")
    lines += [""] + cosim_master.format_part(results["cosim"], args.repeats)
    lines += [""] + vision.format_part(results["vision"], args.repeats)
    lines += [""] + bridge_timing.format_part(results["bridge"], 5.0)
    lines += bridge_timing.format_views(results["bridge_view"], 5.0)
    lines += [""] + sweep.format_part(results["sweep"], args.repeats)
    lines += [""] + hybrid.format_part(results["hybrid"], args.repeats)
    lines += [""] + one_loop.format_part(results["one_loop"], args.repeats)
    lines += ["",
              "Checks (Python and C, master and bare loop must do the same work):",
              f"  states after the adaptive run: {adaptive['check']}",
              f"  states after the RK4 run:      {fixed['check']}",
              f"  derivatives:                   {deriv['check']}",
              f"  rig outputs, master vs bare:   {results['cosim']['overhead']['check']}",
              f"  rig outputs, vs raw bare loop: {results['cosim']['overhead']['raw_check']}",
              f"  FMU timed: {results['fmu']}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and print the table; returns the exit status."""
    args = parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="ip3d-bench-") as tmp:
        results = measure(args, Path(tmp))
        if not args.no_build:
            results["fmu"] = "Rig.fmu built in this run (temporary directory)"
        print(format_table(results, args))
    return 0


if __name__ == "__main__":
    sys.exit(main())
