"""``ip3d simulate``: the default scenarios through the master, results, plots, a table.

Every scenario is checked before any runs (:func:`load_scenarios`, :func:`prepare`);
each run streams its CSV to disk while it goes on, and ends with an ``outcome``:
``ok``, ``fell`` (the fall limit), ``lost tracking`` (the vision sensor's timeout, or too
many frames lost over the run), ``failed`` (a block failed) or ``interrupted`` (Ctrl-C).
Whatever the outcome, the CSV holds the run up to its end and ``summary.json`` says it.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ip3d import progress

from ip3d.cosim.master import SimulationError, SimulationInterrupted
from ip3d.cosim.metrics import scenario_summary
from ip3d.cosim.plots import comparison_title, plot_runs
from ip3d.cosim.results import CsvStream, write_json
from ip3d.cosim.scenario import SCENARIO_DIR, Scenario, ScenarioError, build_system, load_scenario, run_scenario

__all__ = ["default_scenarios", "load_scenarios", "prepare", "run_all", "run_prepared", "TABLE",
           "ScenariosFailed"]

TABLE = [("outcome", "outcome", "{}"),
         ("simulated [s]", "simulated_s", "{:.3f}"),
         ("peak tilt [deg]", "peak_tilt_deg", "{:.2f}"),
         ("2% settling, tilt [s]", "settling_time_tilt_s", "{:.2f}"),
         ("2% settling, cart [s]", "settling_time_cart_s", "{:.2f}"),
         ("step: 2% settling [s]", "step_settling_time_s", "{:.2f}"),
         ("step: overshoot [%]", "step_overshoot_pct", "{:.1f}"),
         ("peak |V| [V]", "peak_voltage_V", "{:.2f}"),
         ("final cart offset [mm]", "final_cart_offset_mm", "{:.3f}"),
         ("vision: angle error rms [deg]", "vision_angle_error_rms_deg", "{:.4f}"),
         ("vision: angle error max [deg]", "vision_angle_error_max_deg", "{:.4f}"),
         ("vision: frames lost", "vision_lost_fraction", "{:.1%}")]
# the scenario field that sets the limit behind each outcome a block ends a run with
LIMIT_FIELDS = {"fell": "[limits] fall_deg", "lost tracking": "[limits] lost_tracking_s"}


class ScenariosFailed(RuntimeError):
    """Some scenarios did not end ``ok``; ``outcomes`` maps their labels to the outcome."""

    def __init__(self, outcomes: dict[str, str]):
        self.outcomes = outcomes
        super().__init__("scenario(s) not successful: " + ", ".join(f"{k} ({v})" for k, v in outcomes.items()))


def default_scenarios() -> list[Path]:
    return sorted(SCENARIO_DIR.glob("*.toml"))


def load_scenarios(paths: list[Path]) -> list[Scenario]:
    """Read and check every scenario file; two with the same label or file name are refused
    (their results would overwrite each other)."""
    scenarios = [p if isinstance(p, Scenario) else load_scenario(p) for p in paths]
    if not scenarios:
        raise ScenarioError("no scenario to run")
    for key, what in ((lambda s: s.label, "label"), (lambda s: s.path.stem, "file name")):
        seen = {}
        for scenario in scenarios:
            other = seen.setdefault(key(scenario), scenario)
            if other is not scenario:
                raise ScenarioError(f"{other.path} and {scenario.path} have the same {what} {key(scenario)!r}: "
                                    f"their results would overwrite each other")
    return scenarios


def prepare(scenarios: list[Scenario]) -> list[tuple]:
    """``(system, ssp)`` of every scenario (:func:`~ip3d.cosim.scenario.build_system`): all are
    checked before any runs. On an error the ones built are cleaned up."""
    prepared = []
    try:
        for scenario in scenarios:
            prepared.append(build_system(scenario))
    except BaseException:
        for _, ssp in prepared:
            ssp.cleanup()
        raise
    return prepared


def _entry(scenario: Scenario, result, csv: Path | None) -> dict:
    """The summary of one run, whatever its outcome."""
    outcome = "ok" if result.outcome == "complete" else result.outcome
    reason = result.reason or None
    if outcome in LIMIT_FIELDS:
        reason = f"{reason} ({LIMIT_FIELDS[outcome]})"
    entry = {"scenario": str(scenario.path), "outcome": outcome, "reason": reason,
             "duration_s": scenario.duration, "step_s": scenario.step,
             "simulated_s": float(result.time[-1]) if len(result.time) else 0.0,
             "csv": str(csv) if csv is not None else None}
    if len(result.time):
        entry.update(scenario_summary(result, scenario.setpoints))
    lost, limit = entry.get("vision_lost_fraction"), scenario.limits.lost_fraction
    if outcome == "ok" and lost is not None and lost > limit:
        entry["outcome"] = "lost tracking"
        entry["reason"] = (f"no usable camera frame for {lost:.1%} of the run, more than the limit of {limit:.1%} "
                           "([limits] lost_fraction)")
    return entry


def _run_one(scenario: Scenario, built, out_dir: Path, echo) -> tuple[dict, object]:
    """Run a prepared scenario, streaming its CSV; returns its summary entry and the result.

    Raises :class:`SimulationInterrupted` (after the CSV is closed) on Ctrl-C.
    """
    stream = CsvStream(out_dir / f"{scenario.path.stem}.csv")
    interrupted = None
    try:
        # the progress bar (on a terminal only) is progress: -q silences it
        result = run_scenario(scenario, progress=progress.level() >= progress.NORMAL, sink=stream, prepared=built)
    except SimulationError as error:
        result = error.result
    except SimulationInterrupted as interrupt:
        result, interrupted = interrupt.result, interrupt
    finally:
        if stream.rows:
            stream.close()
        else:  # nothing was computed: no header-only file (nor an old file posing as this run)
            stream.discard()
    csv = stream.path if stream.rows else None
    entry = _entry(scenario, result, csv)
    if entry["outcome"] not in ("ok", "interrupted"):  # an interruption is said once, by the caller
        kept = (f"results up to t = {entry['simulated_s']:.3f} s kept in {csv}" if csv is not None
                else "no results: it ended before the first communication point")
        print(f"  {scenario.label}: {entry['outcome']}: {entry['reason']} ({kept})", file=sys.stderr)
    if interrupted is not None:
        interrupted.entry = entry
        raise interrupted
    return entry, result


def run_prepared(scenarios: list[Scenario], prepared: list[tuple], out_dir: Path, echo=print) -> dict:
    """Run the prepared scenarios; write a CSV each, ``summary.json``, ``comparison.png``; print the table.

    Returns the summary (label -> entry). Raises :class:`ScenariosFailed` after writing
    everything if a scenario did not end ``ok``, and :class:`SimulationInterrupted` on
    Ctrl-C after writing the interrupted run's CSV and the summary of the runs so far.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs, summary = {}, {}
    try:
        for scenario, built in zip(scenarios, prepared):
            try:
                summary[scenario.label], result = _run_one(scenario, built, out_dir, echo)
            except SimulationInterrupted as interrupt:
                summary[scenario.label] = interrupt.entry
                interrupt.not_run = [s.label for s in scenarios[len(summary):]]
                for later in scenarios[len(summary):]:
                    summary[later.label] = {"scenario": str(later.path), "outcome": "not run"}
                write_json(out_dir / "summary.json", summary)
                raise
            if len(result.time) >= 2:
                runs[scenario.label] = result
    finally:
        for _, ssp in prepared:  # the ones not run after an interruption (cleanup is idempotent)
            ssp.cleanup()
    write_json(out_dir / "summary.json", summary)
    if runs:
        by_label = {scenario.label: scenario for scenario in scenarios}
        title = comparison_title({label: by_label[label] for label in runs},
                                 {label: summary[label]["outcome"] for label in runs})
        plot_runs(runs, out_dir / "comparison.png", title)
    _print_table(summary, echo)
    echo(f"  wrote {out_dir / 'summary.json'}" + (", comparison.png" if runs else "")
         + " and a CSV per scenario run (its units in NAME.units.json)")
    failed = {label: entry["outcome"] for label, entry in summary.items() if entry["outcome"] != "ok"}
    if failed:
        raise ScenariosFailed(failed)
    return summary


def _print_table(summary: dict, echo) -> None:
    labels = list(summary)
    width = max([14] + [len(label) + 2 for label in labels])
    echo(f"  {'':<30}" + "".join(f"{label:>{width}}" for label in labels))
    for title, key, fmt in TABLE:
        cells = [summary[label].get(key) for label in labels]
        if all(c is None for c in cells):
            continue
        text = ["-" if c is None else fmt.format(c) for c in cells]
        echo(f"  {title:<30}" + "".join(f"{t:>{width}}" for t in text))


def run_all(paths: list, out_dir: Path, echo=print) -> dict:
    """Load, check, then run scenarios (see :func:`run_prepared`)."""
    scenarios = load_scenarios(paths)
    return run_prepared(scenarios, prepare(scenarios), out_dir, echo)
