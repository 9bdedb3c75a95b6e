"""Golden trajectories of the default scenarios, compared as tolerance tubes.

For each scenario ``cosim/scenarios/NAME.toml`` the reference is a pair of files in
``tests/references/``:

``NAME.csv`` and ``NAME.units.json``
    The kept signals (:data:`SIGNALS`) at every :data:`DECIMATION`-th communication point
    (every 10 ms at the 1 ms step; about 64 kB for 8 s at 7 significant digits, where
    every 5 ms would exceed 100 kB), in the results' CSV dialect (:mod:`ip3d.cosim.results`:
    the header names the signals, their units are in the units file).
``NAME.json``
    The scenario's name, label, duration and step, the tube parameters the reference is
    checked with and the summary figures (:func:`ip3d.cosim.metrics.scenario_summary`, as
    ``ip3d simulate`` gives them) of the run it was made from.

The references are taken with the camera as the ideal sampled sensor (123 frames/s, the
scenario's latency, no rendering): the step responses of the controllers are what is
regressed. Through the rendered vision pipeline, an integrator change of 1e-8 moves the
sphere by nanometres, which flips the rounding of a few grey levels and so moves the
measurement by a measurement-noise-sized amount, a few times the tube; the vision
pipeline has its own tests (tests/test_vision.py). :func:`load_reference_scenario` makes
that substitution.

A run matches its reference when every signal lies inside the classic time-and-value tube
around it (:func:`tube`, :func:`compare`): at the time ``t`` the tube spans the minimum to
the maximum of the reference over ``[t - time_tol, t + time_tol]``, widened by
``value_tol = abs_tol[unit] + rel_tol * max|reference|``. Only the reference's own points
are checked (they are communication points, at which a run has exact values); between its
points the reference is linear, which is what the window's end values are read from.

The defaults (:data:`DEFAULT_TUBE`) and why:

``time_tol = 2 ms`` (two communication steps)
    The run's discrete decisions (camera frames, the setpoint step, drive saturation) are
    taken at communication points. Integrator noise cannot move a trajectory by more than
    a step or so in time, only by round-off in a comparison of times; two steps cover that
    and the slope of a steep edge (the voltage peak, the setpoint step) without hiding a
    change of the dynamics, whose time scale is the 10 ms to 1 s of the closed loop.
``rel_tol = 1e-3`` of each signal's largest magnitude
    The FMUs integrate with a relative tolerance of 1e-6 (or fixed-step RK4); tightening
    it to 1e-8 or switching to RK4 at 0.1 ms moves the trajectories by at most 6e-6 of
    their range, which uses at most 0.15 % of the tube once the time window is counted:
    a margin of several hundred (``tests/test_regression.py`` asserts < 5 %). A gain
    changed by 5 % (LQR ``K[1,1]``, MRAC ``mrac_x.K0[1]``) leaves it by 30 to 200
    tube widths, while the summary figures barely move (peak tilt by 0.001 deg): the
    tube sees what the summary cannot.
``abs_tol``: 1e-6 rad, 1e-6 m, 1e-4 V
    A floor for signals that stay near zero (far below the camera's resolution, an
    encoder count and the drives' resolution), so that round-off alone cannot fail them.

``python -m ip3d.cosim.references`` checks the current runs against the references (exit 1 on
a violation); ``--update`` (``make update-references``) regenerates them on purpose and
prints how the summary figures moved.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ip3d.paths import SCENARIO_DIR, SOURCE_ROOT

from ip3d.cosim.metrics import scenario_summary
from ip3d.cosim.results import ResultsError, read_results, units_path, write_csv, write_json

__all__ = ["SIGNALS", "DECIMATION", "DEFAULT_TUBE", "REFERENCE_DIR", "Tube", "Violation", "Report", "Reference",
           "tube", "compare", "reference_from_result", "write_reference", "read_reference",
           "check_result", "main"]

SIGNALS = ("rig.psi", "rig.theta", "rig.x", "rig.y", "controller.Vx", "controller.Vy")
DECIMATION = 10  # keep every 10th communication point (10 ms at the 1 ms step)
REFERENCE_DIR = SOURCE_ROOT / "tests" / "references"
DIGITS = 7  # significant digits of the stored signals (the tube is 1e-3 of each signal's range)


@dataclass(frozen=True)
class Tube:
    """Tube parameters: ``time_tol`` [s], ``rel_tol`` (of max|reference|), ``abs_tol`` by unit."""

    time_tol: float = 2e-3
    rel_tol: float = 1e-3
    abs_tol: dict = field(default_factory=lambda: {"rad": 1e-6, "m": 1e-6, "V": 1e-4})

    def value_tol(self, reference: np.ndarray, unit: str) -> float:
        """Half-width of the tube in value for one signal."""
        return self.abs_tol.get(unit, 0.0) + self.rel_tol * float(np.max(np.abs(reference)))

    def to_json(self) -> dict:
        return {"time_tol_s": self.time_tol, "rel_tol": self.rel_tol, "abs_tol": dict(self.abs_tol)}

    @classmethod
    def from_json(cls, data: dict) -> "Tube":
        return cls(float(data["time_tol_s"]), float(data["rel_tol"]), {k: float(v) for k, v in data["abs_tol"].items()})


DEFAULT_TUBE = Tube()


@dataclass
class Violation:
    """A signal outside its tube: from ``time`` on (first point outside), at most ``size``
    beyond the tube (in ``unit``), at ``count`` checked points."""

    signal: str
    time: float
    size: float
    unit: str = ""
    count: int = 1

    def __str__(self) -> str:
        return (f"{self.signal}: outside the tube from t = {self.time:.3f} s, by up to {self.size:.3g} {self.unit}"
                f" ({self.count} point{'s' if self.count != 1 else ''})")


@dataclass
class Report:
    """The outcome of :func:`compare`: violations and, per signal, the fraction of the
    value tolerance used (``usage`` < 1 inside the tube)."""

    violations: list = field(default_factory=list)
    usage: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.violations


@dataclass
class Reference:
    """A stored reference: sample ``time``, ``columns`` and ``units`` by signal, ``meta``."""

    time: np.ndarray
    columns: dict
    units: dict
    meta: dict = field(default_factory=dict)

    @property
    def tube(self) -> Tube:
        return Tube.from_json(self.meta["tube"]) if "tube" in self.meta else DEFAULT_TUBE


def tube(time, reference, time_tol: float, value_tol: float, at=None) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bound of the time-and-value tube around a reference signal.

    Parameters
    ----------
    time, reference : array_like, shape (n,)
        The reference, increasing ``time``; linear between its points.
    time_tol : float
        Half-width of the window in time [s].
    value_tol : float
        Half-width in value (the signal's unit).
    at : array_like, optional
        Times at which to give the tube (default: ``time``).

    Returns
    -------
    lower, upper : ndarray
        The minimum and maximum of the reference over ``[t - time_tol, t + time_tol]``
        (clipped to the reference's span) minus and plus ``value_tol``.
    """
    time, reference = np.asarray(time, float), np.asarray(reference, float)
    at = time if at is None else np.asarray(at, float)
    start = np.clip(at - time_tol, time[0], time[-1])
    end = np.clip(at + time_tol, time[0], time[-1])
    ends = np.interp(np.concatenate([start, end]), time, reference).reshape(2, -1)
    lower, upper = ends.min(axis=0), ends.max(axis=0)
    # the reference's own points strictly inside each window
    first = np.searchsorted(time, start, side="right")
    stop = np.searchsorted(time, end, side="left")
    most = int(np.max(stop - first, initial=0))
    for j in range(most):
        index = first + j
        inside = index < stop
        values = reference[np.minimum(index, len(reference) - 1)]
        lower = np.where(inside, np.minimum(lower, values), lower)
        upper = np.where(inside, np.maximum(upper, values), upper)
    return lower - value_tol, upper + value_tol


def compare(reference: Reference, time, columns: dict, tube_: Tube | None = None) -> Report:
    """Check a run against a reference's tubes.

    Parameters
    ----------
    reference : Reference
    time : array_like
        The run's times.
    columns : dict
        Signal name -> the run's values (at least the reference's signals).
    tube_ : Tube, optional
        Tube parameters (default: the reference's own, else :data:`DEFAULT_TUBE`).

    Returns
    -------
    Report
        One :class:`Violation` per signal outside its tube (first time, largest excess),
        a missing signal or a run that ends before the reference; never raises for a
        mismatch.
    """
    tube_ = tube_ or reference.tube
    time = np.asarray(time, float)
    report = Report()
    for name, ref in reference.columns.items():
        unit = reference.units.get(name, "")
        if name not in columns:
            report.violations.append(Violation(name, float(reference.time[0]), math.inf, unit, len(ref)))
            report.usage[name] = math.inf
            continue
        value_tol = tube_.value_tol(ref, unit)
        lower, upper = tube(reference.time, ref, tube_.time_tol, 0.0)
        run = np.interp(reference.time, time, np.asarray(columns[name], float))
        covered = reference.time <= time[-1] + 1e-9 * max(1.0, abs(time[-1]))
        run = np.where(covered & np.isfinite(run), run, np.nan)
        excess = np.maximum(lower - run, run - upper)  # > 0: outside the time envelope
        excess = np.where(np.isnan(run), math.inf, excess)
        report.usage[name] = float(np.max(excess, initial=0.0)) / value_tol if value_tol > 0 else math.inf
        outside = np.nonzero(excess > value_tol)[0]
        if len(outside):
            report.violations.append(Violation(name, float(reference.time[outside[0]]),
                                               float(np.max(excess[outside]) - value_tol), unit, len(outside)))
    return report


def reference_from_result(result, scenario, decimation: int = DECIMATION, tube_: Tube = DEFAULT_TUBE) -> Reference:
    """The reference of a run: the kept signals at every ``decimation``-th point, and its meta data.

    Parameters
    ----------
    result : ip3d.cosim.master.Result
    scenario : ip3d.cosim.scenario.Scenario
    """
    keep = slice(None, None, decimation)
    meta = {"scenario": scenario.path.stem, "label": scenario.label, "duration_s": scenario.duration,
            "step_s": scenario.step, "decimation": decimation, "signals": list(SIGNALS), "tube": tube_.to_json(),
            "summary": _significant(scenario_summary(result, scenario.setpoints))}
    return Reference(np.asarray(result.time[keep]), {n: np.asarray(result.columns[n][keep]) for n in SIGNALS},
                     {n: result.units.get(n, "") for n in SIGNALS}, meta)


SUMMARY_DIGITS = 9  # significant digits of the summary figures in NAME.json (as the signals: text without noise)


def _significant(value, digits: int = SUMMARY_DIGITS):
    """``value`` (a number, or a dict or list of them) rounded to ``digits`` significant digits, so
    that the committed reference is the same text when a run differs only in its last bits."""
    if isinstance(value, dict):
        return {k: _significant(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_significant(v, digits) for v in value]
    if isinstance(value, float) and np.isfinite(value):
        return float(f"{value:.{digits}g}")
    return value


def write_reference(reference: Reference, directory: Path = REFERENCE_DIR, name: str | None = None) -> tuple[Path, ...]:
    """Write ``NAME.csv`` (:data:`DIGITS` significant digits), its units file and
    ``NAME.json``; returns their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    name = name or reference.meta["scenario"]
    csv_path = write_csv(directory / f"{name}.csv", {"time": reference.time, **reference.columns},
                         {"time": "s", **reference.units}, digits=DIGITS)
    json_path = write_json(directory / f"{name}.json", reference.meta)
    return csv_path, units_path(csv_path), json_path


def read_reference(name: str, directory: Path = REFERENCE_DIR) -> Reference:
    """Read ``NAME.csv`` (with its units) and ``NAME.json`` from ``directory``.

    Raises
    ------
    FileNotFoundError
        No ``NAME.csv`` or ``NAME.json``.
    ip3d.cosim.results.ResultsError
        A CSV that is not a whole reference (cut short, a cell not a number...).
    """
    directory = Path(directory)
    csv_path = directory / f"{name}.csv"
    if not csv_path.exists():
        raise FileNotFoundError(2, "no such file", str(csv_path))
    table = read_results(csv_path, what="a reference", complete=True)
    meta = json.loads((directory / f"{name}.json").read_text())
    columns = {n: values for n, values in table.columns.items() if n != "time"}
    return Reference(table.columns["time"], columns, {n: table.units[n] for n in columns}, meta)


def check_result(result, name: str, directory: Path = REFERENCE_DIR) -> Report:
    """Compare a :class:`~ip3d.cosim.master.Result` with the stored reference ``name``."""
    return compare(read_reference(name, directory), result.time, result.columns)


def _prepare(echo=lambda *_: None) -> None:
    """Build (or find up to date) the FMUs and the SSP system files."""
    from ip3d.fmus.build import FMU_DIR, build_fmus
    from ip3d.paths import SYSTEMS_BUILD_DIR

    from ip3d.cosim.ssp import build_systems

    build_fmus(echo=echo)
    build_systems(FMU_DIR, SYSTEMS_BUILD_DIR, echo=echo)


def _movement_table(old: dict | None, new: dict) -> list[str]:
    """Old and new summary figures side by side (``None``: a figure that was NaN)."""
    def cell(value):
        return f"{'-' if value is None else format(value, '.6g'):>12}"

    old = old or {}
    lines = [f"    {'figure':<28} {'old':>12} {'new':>12} {'change':>12}"]
    for key in [*new, *(k for k in old if k not in new)]:
        before, value = old.get(key), new.get(key)
        if key not in old:
            change = "(new)"
        elif key not in new:
            change = "(gone)"
        else:
            change = "-" if before is None or value is None else format(value - before, "+.3g")
        lines.append(f"    {key:<28} {cell(before)} {cell(value)} {change:>12}")
    return lines


def load_reference_scenario(path: Path):
    """The scenario at ``path`` as references are taken: a vision camera becomes the ideal
    sampled camera with the same rate and latency (see the module docstring)."""
    from ip3d.cosim.scenario import load_scenario

    scenario = load_scenario(path)
    if scenario.sensor.kind == "vision":
        scenario.sensor.kind = "ideal"
    return scenario


def main(argv: list[str] | None = None) -> int:
    """``python -m ip3d.cosim.references [--update] [--scenario NAME]``; returns the exit status."""
    from ip3d.cosim.master import SimulationError
    from ip3d.cosim.scenario import ScenarioError, run_scenario

    parser = argparse.ArgumentParser(prog="python -m ip3d.cosim.references",
                                     description="Check the default scenarios against their golden trajectories "
                                                 "(tolerance tubes), or regenerate them with --update.")
    parser.add_argument("--update", action="store_true", help="regenerate the references, print how the summaries moved")
    parser.add_argument("--scenario", action="append", metavar="NAME",
                        help="only this scenario (a stem of cosim/scenarios/*.toml; repeatable)")
    parser.add_argument("--dir", type=Path, default=REFERENCE_DIR, help="reference directory (default tests/references)")
    args = parser.parse_args(argv)
    available = {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}
    names = args.scenario or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        print(f"error: no scenario {', '.join(unknown)} (known: {', '.join(available)})", file=sys.stderr)
        return 2
    _prepare()
    failed = False
    for name in names:
        try:
            scenario = load_reference_scenario(available[name])
            result = run_scenario(scenario)
        except (ScenarioError, SimulationError) as error:
            print(f"{name}: error: {error}", file=sys.stderr)
            failed = True
            continue
        if not result.complete:  # a reference is a whole run: one that fell is not one
            print(f"{name}: error: {result.outcome}: {result.reason}", file=sys.stderr)
            failed = True
            continue
        if args.update:
            try:
                previous = read_reference(name, args.dir)
            except (FileNotFoundError, ValueError, KeyError):  # ResultsError is a ValueError
                previous = None
            reference = reference_from_result(result, scenario)
            paths = write_reference(reference, args.dir, name)
            print(f"{name}: wrote {', '.join(str(p) for p in paths)}")
            print("\n".join(_movement_table(previous and previous.meta.get("summary"), reference.meta["summary"])))
            if previous is not None:
                report = compare(previous, result.time, result.columns)
                worst = max(report.usage.values(), default=0.0)
                print(f"    against the old reference: {'inside' if report.ok else 'outside'} its tubes "
                      f"(largest use {worst:.3g} x the value tolerance)")
            continue
        try:
            report = check_result(result, name, args.dir)
        except FileNotFoundError as error:
            print(f"{name}: no reference ({error.filename}); run make update-references", file=sys.stderr)
            failed = True
            continue
        except ResultsError as error:
            print(f"{name}: error: {error}", file=sys.stderr)
            failed = True
            continue
        worst = max(report.usage.values(), default=0.0)
        if report.ok:
            print(f"{name}: inside the tubes (largest use {100 * worst:.2g} % of the value tolerance)")
        else:
            failed = True
            print(f"{name}: {len(report.violations)} signal(s) outside the tubes:")
            for violation in report.violations:
                print(f"    {violation}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
