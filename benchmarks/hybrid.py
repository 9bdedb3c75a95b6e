"""Hybrid FMUs (issue 10): cost per event, the largest hybrid build, and the Rig's step
cost against the FMU pipeline before the compiler rewrite, side by side in one run."""
from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

from ip3d.paths import SOURCE_ROOT

from . import c_driver, fmu_calls

__all__ = ["PREVIOUS_PIPELINE", "measure", "format_part"]

FEATURES = SOURCE_ROOT / "tests" / "modelica" / "Features"
PREVIOUS_PIPELINE = "cda6728"
"""The last revision whose compiler read rumoca's printed Base Modelica (before issue 10)."""
BALL_STOP = 3.0
"""Seconds of the bouncing ball (10 impacts; it comes to rest, Zeno, at 4.06 s)."""
LARGEST_HYBRID = "ClosedLoopMRACSampled"
"""The catalog's largest hybrid FMU (its build time is in part 1 too)."""


def _events_of_ball(t_stop: float) -> int:
    """Impacts of the feature suite's ball (h0 = 1, e = 0.8, g = 9.81) before t_stop."""
    g, e = 9.81, 0.8
    t, k = math.sqrt(2 / g), 0
    while t < t_stop:
        k += 1
        t += 2 * e ** k * math.sqrt(2 * g) / g
    return k


def _time_ball(fmu: Path, fmi_type: str, repeats: int) -> float:
    from fmpy import simulate_fmu

    best = math.inf
    for _ in range(repeats):
        started = time.perf_counter()
        simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=BALL_STOP, output_interval=BALL_STOP / 40,
                     relative_tolerance=1e-8, output=["h"])
        best = min(best, time.perf_counter() - started)
    return best


def _previous_rig(work: Path, echo) -> Path | None:
    """Rig.fmu built by the pipeline of PREVIOUS_PIPELINE (a git worktree), or None."""
    tree = work / "previous"
    added = subprocess.run(["git", "-C", str(SOURCE_ROOT), "worktree", "add", "--detach", str(tree), PREVIOUS_PIPELINE],
                           capture_output=True, text=True)
    if added.returncode != 0:
        echo(f"   (no previous pipeline: {added.stderr.strip().splitlines()[-1:]})")
        return None
    try:
        code = ("from pathlib import Path; from ip3d.fmus.build import build_fmus; "
                f"build_fmus(['Rig'], force=True, out_dir=Path({str(work / 'previous_fmus')!r}), echo=lambda *a: None)")
        built = subprocess.run([sys.executable, "-c", code], cwd=tree, capture_output=True, text=True)
        if built.returncode != 0:
            echo(f"   (the previous pipeline did not build: {built.stderr.strip().splitlines()[-1:]})")
            return None
        return work / "previous_fmus" / "Rig.fmu"
    finally:
        subprocess.run(["git", "-C", str(SOURCE_ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)


def measure(work: Path, rig_fmu: Path, builds: dict | None, steps: int, step: float, repeats: int,
            start: dict, echo) -> dict:
    """Event costs (ME, CS), the largest hybrid build, the Rig's DoStep now and before.

    Returns
    -------
    dict
        ``events``, ``cs_s``, ``me_s`` (best wall time of the ball's run), ``largest_build_s``,
        ``rig_now_ns``, ``rig_before_ns`` (C DoStep cost, None without the old pipeline).
    """
    from ip3d.fmus.build import build_class

    ball = build_class("Features.BouncingBall", FEATURES, work / "hybrid", force=True).path
    results = {"events": _events_of_ball(BALL_STOP)}
    results["cs_s"] = _time_ball(ball, "CoSimulation", repeats)
    results["me_s"] = _time_ball(ball, "ModelExchange", repeats)
    results["largest_build_s"] = (builds or {}).get(LARGEST_HYBRID)
    echo(f"   the Rig with the pipeline of {PREVIOUS_PIPELINE} (before the compiler rewrite)")
    exe = c_driver.compile_driver(work / "hybrid_driver")
    now = fmu_calls.unpack(rig_fmu, work / "rig_now")
    previous = _previous_rig(work, echo)
    before = fmu_calls.unpack(previous, work / "rig_before") if previous is not None else None
    # interleaved, so that a load on the machine hits both alike; the best of each
    timings = {"rig_now_ns": [], "rig_before_ns": []}
    for _ in range(repeats):
        for key, fmu in (("rig_now_ns", now), ("rig_before_ns", before)):
            if fmu is not None:
                timings[key] += c_driver.run_do_steps(exe, fmu, steps, step, 1, start, fmu.states).ns_per_call
    results["rig_now_ns"] = min(timings["rig_now_ns"])
    results["rig_before_ns"] = min(timings["rig_before_ns"]) if before is not None else None
    return results


def format_part(results: dict, repeats: int) -> list[str]:
    """The report's lines for part 9."""
    events = results["events"]
    lines = [f"9. Hybrid FMUs (best of {repeats})",
             f"  bouncing ball, {BALL_STOP:g} s with {events} impacts (tests/modelica/Features/BouncingBall.mo):",
             f"    Co-Simulation (our DP5(4) with event location)  {results['cs_s'] * 1e3:8.2f} ms "
             f"= {results['cs_s'] / events * 1e6:8.1f} us per impact (whole run / impacts: an upper bound of the cost of an event)",
             f"    Model Exchange (FMPy's CVODE, our indicators)   {results['me_s'] * 1e3:8.2f} ms "
             f"= {results['me_s'] / events * 1e6:8.1f} us per impact"]
    if results["largest_build_s"] is not None:
        lines.append(f"  build of the largest hybrid FMU ({LARGEST_HYBRID}): {results['largest_build_s']:.2f} s")
    before = results["rig_before_ns"]
    lines.append(f"  Rig fmi2DoStep from C, this pipeline:           {results['rig_now_ns']:8.0f} ns")
    if before is not None:
        lines.append(f"  Rig fmi2DoStep from C, pipeline of {PREVIOUS_PIPELINE}:     {before:8.0f} ns "
                     f"(now/before {results['rig_now_ns'] / before:.2f})")
    else:
        lines.append(f"  Rig fmi2DoStep from C, pipeline of {PREVIOUS_PIPELINE}: not measured (see the progress lines)")
    return lines
