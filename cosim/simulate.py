"""``ip3d simulate``: the default scenarios through the master, results, plots, a table."""
from __future__ import annotations

import sys
from pathlib import Path

from .master import Result, SimulationError
from .metrics import scenario_summary
from .plots import plot_runs
from .results import write_csv, write_json
from .scenario import SCENARIO_DIR, Scenario, load_scenario, run_scenario

__all__ = ["default_scenarios", "run_all", "write_run", "TABLE"]

TABLE = [("peak tilt [deg]", "peak_tilt_deg", "{:.2f}"),
         ("2% settling, tilt [s]", "settling_time_tilt_s", "{:.2f}"),
         ("2% settling, cart [s]", "settling_time_cart_s", "{:.2f}"),
         ("step: 2% settling [s]", "step_settling_time_s", "{:.2f}"),
         ("step: overshoot [%]", "step_overshoot_pct", "{:.1f}"),
         ("peak |V| [V]", "peak_voltage_V", "{:.2f}"),
         ("final cart offset [mm]", "final_cart_offset_mm", "{:.3f}"),
         ("vision: angle error rms [deg]", "vision_angle_error_rms_deg", "{:.4f}"),
         ("vision: angle error max [deg]", "vision_angle_error_max_deg", "{:.4f}"),
         ("vision: frames lost", "vision_lost_fraction", "{:.1%}")]


def default_scenarios() -> list[Path]:
    return sorted(SCENARIO_DIR.glob("*.toml"))


def write_run(result: Result, scenario: Scenario, out_dir: Path) -> Path:
    """CSV of every port (units in the header) for one run."""
    name = scenario.path.stem
    columns = {"time": result.time, **result.columns}
    return write_csv(Path(out_dir) / f"{name}.csv", columns, {"time": "s", **result.units})


def run_all(paths: list[Path], out_dir: Path, echo=print) -> dict:
    """Run scenarios, write a CSV each, ``summary.json``, ``comparison.png``; print the table.

    A scenario that fails still writes its partial CSV before the error is reported.
    """
    out_dir = Path(out_dir)
    scenarios = [load_scenario(p) for p in paths]
    runs, summary, failed = {}, {}, []
    for scenario in scenarios:
        try:
            result = run_scenario(scenario, progress=True)
        except SimulationError as error:
            write_run(error.result, scenario, out_dir)
            print(f"  {scenario.label}: {error} (results up to t = {error.result.time[-1]:.3f} s kept in "
                 f"{out_dir / (scenario.path.stem + '.csv')})", file=sys.stderr)
            failed.append(scenario.label)
            continue
        write_run(result, scenario, out_dir)
        runs[scenario.label] = result
        summary[scenario.label] = {"scenario": str(scenario.path), "duration_s": scenario.duration,
                                   "step_s": scenario.step, **scenario_summary(result, scenario.setpoints)}
    write_json(out_dir / "summary.json", summary)
    if runs:
        plot_runs(runs, out_dir / "comparison.png",
                  " and ".join(runs) + ": start 3 deg / 5 cm, then a 5 cm x setpoint step (co-simulated FMUs)")
        labels = list(runs)
        echo(f"  {'':<30}" + "".join(f"{label:>10}" for label in labels))
        for title, key, fmt in TABLE:
            cells = [summary[label].get(key) for label in labels]
            if all(c is None for c in cells):
                continue
            echo(f"  {title:<30}" + "".join(f"{fmt.format(c) if c is not None else '-':>10}" for c in cells))
        echo(f"  wrote {out_dir / 'comparison.png'}, summary.json and a CSV per scenario")
    if failed:
        raise RuntimeError(f"scenario(s) failed: {', '.join(failed)}")
    return summary
