"""The Modelica Standard Library's examples as the compiler's regression suite.

``python -m ip3d.fmus.msl_check`` (``make msl``) builds every example of eight MSL 4.0.0
sub-libraries that has a reference result of the Modelica Association
(``<reference>/Modelica/<path>/<Name>/<Name>.csv``), runs each FMU in Co-Simulation and in
Model Exchange (FMPy) over the experiment of its reference (``creation.txt``: start, stop,
interval, tolerance), compares the signals of ``comparisonSignals.txt`` with the reference
inside a tube, and writes ``docs/msl.md``.

The tube (:func:`inside_tube`) is the rectangle tube of the Modelica Association's
csv-compare with its default relative tolerance 0.002: around each reference point a
rectangle of half-width ``dx = 0.002 * (t_stop - t_start)`` in time and half-height
``dy = 0.002 * (max(y) - min(y))`` in value (the reference signal's range; for a constant
signal ``0.002 * max(|y|, 1e-9)``), joined along the linearly interpolated reference: a result
point (t, y) is inside when y lies within dy of the reference's values over [t - dx, t + dx].

An example is **verified** when CS and ME both run and every comparison signal is inside
the tube; **refused** when the build (rumoca, or this back end) or a run refuses it, with
the construct and its place; **wrong** when it runs but a signal leaves the tube (the outcome
the targets allow none of).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Example", "Outcome", "examples", "inside_tube", "check_example", "main", "SUBLIBRARIES"]

SOURCE = Path(__file__).resolve().parent.parent
SHARED_MSL = SOURCE.parent.parent / "shared" / "msl"
if not SHARED_MSL.is_dir():
    SHARED_MSL = Path("/work/shared/msl")
MSL_DIR = Path(os.environ.get("IP3D_MSL", SHARED_MSL / "MSL-4.0.0"))
REFERENCE_DIR = Path(os.environ.get("IP3D_MSL_REFERENCE", SHARED_MSL / "reference-4.0.0"))

# the eight sub-libraries (of Electrical.Machines, the DC machines)
SUBLIBRARIES = {
    "Modelica.Blocks": "Modelica.Blocks.",
    "Modelica.Electrical.Analog": "Modelica.Electrical.Analog.",
    "Modelica.Electrical.Machines (DC)": "Modelica.Electrical.Machines.Examples.DCMachines.",
    "Modelica.Mechanics.Translational": "Modelica.Mechanics.Translational.",
    "Modelica.Mechanics.Rotational": "Modelica.Mechanics.Rotational.",
    "Modelica.Thermal.HeatTransfer": "Modelica.Thermal.HeatTransfer.",
    "Modelica.Math": "Modelica.Math.",
    "Modelica.StateGraph": "Modelica.StateGraph.",
}
TUBE_TOLERANCE = 0.002  # csv-compare's default relative tolerance
RUN_TIMEOUT = 300.0  # s per FMU run (a run beyond it is refused as too slow)
BUILD_TIMEOUT = 300.0  # s per build (a build beyond it is refused as too slow: a user would not wait either)


class BuildTimeout(Exception):
    """A build of the check that took longer than :data:`BUILD_TIMEOUT`."""


def _alarm(signum, frame):
    raise BuildTimeout


@dataclass
class Example:
    """One MSL example with a reference result."""

    model: str
    csv: Path
    signals: list[str]
    start: float = 0.0
    stop: float = 1.0
    interval: float = 0.002
    tolerance: float = 1e-6

    @property
    def sublibrary(self) -> str:
        return next(name for name, prefix in SUBLIBRARIES.items() if self.model.startswith(prefix))


@dataclass
class Outcome:
    """What became of one example: status verified / refused / wrong, and why."""

    model: str
    sublibrary: str
    status: str
    stage: str = ""  # rumoca, back end, C compiler, CS run, ME run, compare
    reason: str = ""
    where: str = ""
    build_seconds: float = 0.0
    worst: dict = field(default_factory=dict)  # fmi type -> worst signal and its excess over the tube


def _setting(text: str, key: str):
    match = re.search(rf"^\s*{key}\s*=\s*([-+0-9.eE]+)", text, re.M)
    return float(match.group(1)) if match else None


def examples(reference_dir: Path = REFERENCE_DIR) -> list[Example]:
    """Every example of :data:`SUBLIBRARIES` with a reference CSV, sorted by name."""
    found = []
    for csv in sorted(Path(reference_dir).glob("Modelica/**/*.csv")):
        folder = csv.parent
        if csv.stem != folder.name:
            continue
        model = ".".join(folder.relative_to(reference_dir).parts)
        if not any(model.startswith(prefix) for prefix in SUBLIBRARIES.values()):
            continue
        signals = [s.strip() for s in (folder / "comparisonSignals.txt").read_text().splitlines() if s.strip()]
        signals = [s for s in signals if s != "time"]
        creation = (folder / "creation.txt").read_text(errors="replace") if (folder / "creation.txt").is_file() else ""
        example = Example(model, csv, signals)
        for key, attribute in (("StartTime", "start"), ("StopTime", "stop"), ("Interval", "interval"),
                               ("Tolerance", "tolerance")):
            value = _setting(creation, key)
            if value is not None:
                setattr(example, attribute, value)
        found.append(example)
    return found


def read_reference(csv: Path) -> dict[str, np.ndarray]:
    """The columns of a reference CSV (quoted names, first column time)."""
    with open(csv) as handle:
        names = [n.strip().strip('"') for n in handle.readline().strip().split(",")]
        data = np.loadtxt(handle, delimiter=",", ndmin=2)
    return {name: data[:, k] for k, name in enumerate(names)}


def inside_tube(t_ref, y_ref, t, y, span: float, tolerance: float = TUBE_TOLERANCE) -> float:
    """How far the result (t, y) leaves the tube around the reference, in units of dy.

    Returns the largest ``distance / dy`` of a result point outside the tube, 0 when every
    point is inside (see the module docstring for the tube).

    >>> t = np.linspace(0, 1, 101)
    >>> inside_tube(t, np.sin(t), t, np.sin(t) + 1e-4, 1.0)
    0.0
    >>> inside_tube(t, np.sin(t), t, np.sin(t) + 0.01, 1.0) > 1
    True
    """
    t_ref, y_ref, t, y = map(np.asarray, (t_ref, y_ref, t, y))
    dx = tolerance * span
    spread = float(np.max(y_ref) - np.min(y_ref)) if y_ref.size else 0.0
    dy = tolerance * (spread if spread > 0 else max(float(np.max(np.abs(y_ref))) if y_ref.size else 0.0, 1e-9))
    worst = 0.0
    lo_index = np.searchsorted(t_ref, t - dx, side="left")
    hi_index = np.searchsorted(t_ref, t + dx, side="right")
    ends_lo = np.interp(t - dx, t_ref, y_ref)
    ends_hi = np.interp(t + dx, t_ref, y_ref)
    for k in range(len(t)):
        if not np.isfinite(y[k]):
            return float("inf")
        window = y_ref[lo_index[k]:hi_index[k]]
        low = min(ends_lo[k], ends_hi[k], *(window.min(),) if window.size else ())
        high = max(ends_lo[k], ends_hi[k], *(window.max(),) if window.size else ())
        excess = max(low - dy - y[k], y[k] - high - dy, 0.0)
        worst = max(worst, excess / dy)
    return float(worst)


def _libraries() -> list[Path]:
    return [MSL_DIR / "ModelicaServices", MSL_DIR / "Complex.mo"]


def _first_line(text: str) -> str:
    return " ".join(str(text).split())[:400]


def _run(fmu: Path, example: Example, fmi_type: str) -> dict:
    """Run the FMU in a subprocess (a hung or crashing run cannot take the check down)."""
    request = {"fmu": str(fmu), "fmi_type": fmi_type, "start": example.start, "stop": example.stop,
               "interval": example.interval, "tolerance": example.tolerance, "signals": example.signals}
    try:
        completed = subprocess.run([sys.executable, "-m", "ip3d.fmus.msl_check", "--run-one", json.dumps(request)],
                                   capture_output=True, text=True, timeout=RUN_TIMEOUT, cwd=SOURCE)
    except subprocess.TimeoutExpired:
        return {"error": f"the run took more than {RUN_TIMEOUT:.0f} s"}
    try:
        return json.loads(completed.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        tail = completed.stderr.strip().splitlines()[-1:] or [f"exit status {completed.returncode}"]
        return {"error": f"the run failed: {tail[0]}"}


def _run_one(request: dict) -> dict:
    import fmpy

    description = fmpy.read_model_description(request["fmu"])
    names = {v.name for v in description.modelVariables}
    missing = [s for s in request["signals"] if s not in names]
    if missing:
        return {"error": f"comparison signals not among the FMU's variables: {', '.join(missing[:5])}"}
    errors = []  # what the FMU logged with status error or fatal: why a call failed

    def logger(environment, instance, status, category, message):
        if status >= 3:
            errors.append(message.decode(errors="replace") if isinstance(message, bytes) else str(message))

    try:
        result = fmpy.simulate_fmu(request["fmu"], fmi_type=request["fmi_type"], start_time=request["start"],
                                   stop_time=request["stop"], output_interval=request["interval"],
                                   relative_tolerance=request["tolerance"], output=request["signals"],
                                   validate=False, logger=logger)
    except Exception as error:  # the FMU's own error message is the finding
        said = f" ({_first_line(errors[-1])})" if errors else ""
        return {"error": _first_line(f"{type(error).__name__}: {error}") + said}
    return {"time": result["time"].tolist(), **{s: result[s].tolist() for s in request["signals"]}}


_LIBRARY_PARSED = False  # this process's front end has parsed MSL (see _parse_library_first)
WARM_UP_CLASS = "Modelica.Blocks.Sources.Constant"  # small: its flatten is the library's parse


def _parse_library_first() -> None:
    """Let this process's front end parse MSL before an example's build clock starts.

    rumoca parses the library on its first load (45-90 s on a quiet machine, over 150 s under
    load): counted in the first example's build, it refused a small example as too slow."""
    global _LIBRARY_PARSED
    from ip3d.fmus import frontend

    if not _LIBRARY_PARSED:
        try:
            frontend.flatten(MSL_DIR / "Modelica", WARM_UP_CLASS, libraries=_libraries())
        except frontend.ModelicaError:
            pass  # the example's own build says what is wrong with the library
        _LIBRARY_PARSED = True


def check_example(example: Example, out_dir: Path) -> Outcome:
    """Build, run (CS and ME) and compare one example."""
    global _LIBRARY_PARSED
    from ip3d.fmus import build, frontend, libraries

    outcome = Outcome(example.model, example.sublibrary, "refused")
    _parse_library_first()
    started = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, BUILD_TIMEOUT)
    try:
        # a folder per example: three short names (Friction, ...) occur in two sub-libraries
        result = build.build_class(example.model, MSL_DIR / "Modelica", Path(out_dir) / example.model / "fmu",
                                   libraries=_libraries())
    except BuildTimeout:
        # the front end's worker may be mid-reply and the C compiler was killed with the build:
        # the next example starts a new front end (it parses MSL again)
        frontend.stop_workers()
        _LIBRARY_PARSED = False
        outcome.stage = "back end"
        outcome.reason = (f"the build took more than {BUILD_TIMEOUT:.0f} s (the back end's symbolic work or the C "
                          f"compiler on its code grew beyond bounds)")
        return outcome
    except frontend.ModelicaError as error:
        outcome.stage = "rumoca" if _from_rumoca(error.message) else "back end"
        outcome.reason = _first_line(error.message)
        outcome.where = str(error.locations[0]) if error.locations else ""
        return outcome
    except build.BuildError as error:
        text = str(error)
        outcome.stage = "C compiler" if "C compilation failed" in text else "back end"
        outcome.reason = _first_line(text)
        return outcome
    except libraries.LibraryError as error:
        outcome.stage, outcome.reason = "libraries", str(error)
        return outcome
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    outcome.build_seconds = round(time.perf_counter() - started, 1)
    reference = read_reference(example.csv)
    span = example.stop - example.start
    wrong = []
    for fmi_type, short in (("CoSimulation", "CS"), ("ModelExchange", "ME")):
        run = _run(result.path, example, fmi_type)
        if "error" in run:
            outcome.stage, outcome.reason = f"{short} run", _first_line(run["error"])
            return outcome
        worst_name, worst_value = "", 0.0
        for name in example.signals:
            if name not in reference:
                outcome.stage, outcome.reason = "compare", f"the reference has no column {name}"
                return outcome
            excess = inside_tube(reference["time"], reference[name], run["time"], run[name], span)
            if excess >= worst_value:
                worst_name, worst_value = name, excess
        outcome.worst[short] = {"signal": worst_name, "excess": worst_value}
        if worst_value > 0:
            wrong.append(f"{short}: {worst_name} leaves the tube by {worst_value:.3g} dy")
    if wrong:
        outcome.status, outcome.stage, outcome.reason = "wrong", "compare", "; ".join(wrong)
    else:
        outcome.status = "verified"
    return outcome


_RUMOCA_MARKS = ("todae failed", "unresolved", "unbalanced model", "the Modelica front end (rumoca)",
                 "Modelica syntax error", "rumoca 0.10 drops", "failed in ", " could not be compiled: ")


def _from_rumoca(message: str) -> bool:
    return any(mark in message for mark in _RUMOCA_MARKS)


def _check_in_worker(args) -> dict:
    example, out_dir = args
    try:
        return asdict(check_example(example, Path(out_dir)))
    except Exception as error:  # a bug of ours: recorded as a refusal, named as a bug
        return asdict(Outcome(example.model, example.sublibrary, "refused", "back end",
                              _first_line(f"internal error {type(error).__name__}: {error}")))


def run_check(selected: list[Example], out_dir: Path, workers: int = 2, echo=print, done=()) -> list[Outcome]:
    """Check the examples with ``workers`` processes (each keeps its own parsed MSL).

    ``out_dir/outcomes.json`` holds the outcomes so far after each example (an interrupted
    run keeps what it found; ``--report-only`` writes the report from it, ``--resume`` goes
    on from it). ``done``: outcomes kept from before (their examples are not checked again)."""
    from concurrent.futures import as_completed

    out_dir.mkdir(parents=True, exist_ok=True)
    outcomes = list(done)
    checked = {o.model for o in outcomes}
    selected = [e for e in selected if e.model not in checked]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_check_in_worker, (e, str(out_dir))) for e in selected]
        for future in as_completed(futures):
            outcome = Outcome(**future.result())
            outcomes.append(outcome)
            (out_dir / "outcomes.json").write_text(json.dumps([asdict(o) for o in outcomes], indent=1))
            echo(f"  {outcome.status:<9} {outcome.model}  {outcome.stage + ': ' if outcome.stage else ''}"
                 f"{outcome.reason[:160]}", flush=True)
    return sorted(outcomes, key=lambda o: o.model)


# what rumoca 0.10.2 alone flattens of each sub-library (issue 21's count; the denominator of the target)
RUMOCA_FLATTENS = {"Modelica.Electrical.Analog": 44, "Modelica.Thermal.HeatTransfer": 3, "Modelica.StateGraph": 7,
                   "Modelica.Electrical.Machines (DC)": 5, "Modelica.Mechanics.Translational": 12,
                   "Modelica.Blocks": 13, "Modelica.Mechanics.Rotational": 6, "Modelica.Math": 0}


def write_report(outcomes: list[Outcome], path: Path, seconds: float, workers: int, note: str = "") -> None:
    """docs/msl.md: per sub-library built / verified / refused / wrong, and every example's outcome."""
    import rumoca

    lines = ["# The Modelica Standard Library 4.0.0 as the compiler's regression suite", "",
             "Written by `python -m ip3d.fmus.msl_check` (`make msl`); do not edit by hand. Every example of the eight",
             "sub-libraries below with a reference result of the Modelica Association (MAP-LIB_ReferenceResults,",
             "v4.0.0, Dymola 2020x) is built with `ip3d build --package MSL/Modelica --library MSL`, run in",
             "Co-Simulation (our Dormand-Prince) and Model Exchange (FMPy's CVODE) over the experiment of its",
             "reference (creation.txt), and its comparison signals compared with the reference in the",
             "**rectangle tube of csv-compare** (relative tolerance 0.002: half-width 0.002 (t_stop - t_start) in",
             "time, half-height 0.002 (max - min) of the reference signal in value; fmus/msl_check.py).",
             "**Verified**: CS and ME inside the tube for every signal. **Refused**: the build or a run refused it",
             "(the construct and where). **Wrong**: it ran and a signal left the tube.", "",
             f"Run: rumoca {rumoca.version()}, {len(outcomes)} examples, {workers} workers"
             + (f", {seconds / 60:.1f} min wall." if seconds == seconds else ".") + (f" {note}" if note else ""), "",
             "| sub-library | examples | rumoca flattens | built | verified | refused | wrong | not run |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    totals, below = [0] * 7, []
    for name in SUBLIBRARIES:
        mine = [o for o in outcomes if o.sublibrary == name]
        built = [o for o in mine if o.status in ("verified", "wrong") or o.stage in ("CS run", "ME run", "compare")]
        row = [len(mine), RUMOCA_FLATTENS.get(name, 0), len(built), sum(o.status == "verified" for o in mine),
               sum(o.status == "refused" for o in mine), sum(o.status == "wrong" for o in mine),
               sum(o.status == "not run" for o in mine)]
        totals = [a + b for a, b in zip(totals, row)]
        if row[1] and row[3] < 0.9 * row[1]:  # the target holds in every sub-library, too
            below.append(f"{name.removeprefix('Modelica.')} ({row[3]} of {row[1]}, {100 * row[3] / row[1]:.0f} %)")
        lines.append(f"| {name} | " + " | ".join(map(str, row)) + " |")
    lines.append("| **total** | " + " | ".join(f"**{v}**" for v in totals) + " |")
    flattened = totals[1]
    lines += ["", f"Verified {totals[3]} of the {flattened} examples that rumoca 0.10.2 alone flattens "
                  f"({100 * totals[3] / flattened:.0f} %; target >= 90 %, >= 81, in every sub-library too); "
                  f"below 90 %: {', '.join(below) or 'none'}; wrong: {totals[5]} (target 0)"
                  + (f"; {totals[6]} not run (the run was ended before them)." if totals[6] else "."), "",
              "## Refusals by construct", ""]
    causes = {}
    for o in outcomes:
        if o.status == "refused":
            key = f"{o.stage}: {_construct(o.reason)}"
            causes.setdefault(key, []).append(o.model.rsplit(".", 1)[-1])
    for key, names in sorted(causes.items(), key=lambda item: -len(item[1])):
        lines.append(f"- {len(names)} x {key} ({', '.join(names[:8])}{', ...' if len(names) > 8 else ''})")
    lines += ["", "## Every example", "", "| example | outcome | stage | why / where |", "|---|---|---|---|"]
    for o in outcomes:
        why = o.reason.replace("|", "\\|")
        if o.where:
            why += f" (at {o.where.replace(str(MSL_DIR) + '/', '')})"
        if o.status == "verified":
            why = "; ".join(f"{k}: worst {v['signal']}" for k, v in o.worst.items()) + f"; built in {o.build_seconds} s"
        lines.append(f"| {o.model.removeprefix('Modelica.')} | {o.status} | {o.stage} | {why[:300]} |")
    path.write_text("\n".join(lines) + "\n")


def _construct(reason: str) -> str:
    """The gist of a refusal, for grouping (names and numbers dropped)."""
    text = re.sub(r"\(in: .*", "", reason)
    text = re.sub(r"'[^']*'|\"[^\"]*\"", "'...'", text)
    text = re.sub(r"\b[\w.]+\.[\w.\[\]]+\b", "X", text)
    text = re.sub(r"\d+(\.\d+)?", "N", text)
    return text.strip()[:140]


def main(argv: list[str] | None = None) -> int:
    global BUILD_TIMEOUT
    parser = argparse.ArgumentParser(prog="python -m ip3d.fmus.msl_check", description=__doc__.split("\n\n")[0])
    parser.add_argument("patterns", nargs="*", help="only the examples whose name contains one of these")
    parser.add_argument("--workers", type=int, default=2, help="parallel builds (default 2)")
    parser.add_argument("--out", type=Path, default=None, help="build folder (default build/msl)")
    parser.add_argument("--report", type=Path, default=None, help="the report (default docs/msl.md; "
                                                                   "only a full run writes it by default)")
    parser.add_argument("--report-only", action="store_true",
                        help="write the report from the build folder's outcomes.json (an interrupted run's)")
    parser.add_argument("--build-timeout", type=float, default=BUILD_TIMEOUT, metavar="S",
                        help=f"seconds a build may take before it is refused as too slow (default {BUILD_TIMEOUT:g})")
    parser.add_argument("--resume", action="store_true",
                        help="keep the outcomes in the build folder's outcomes.json and check only the other examples")
    parser.add_argument("--note", default="", help="a sentence for the report's run line (how the run went)")
    parser.add_argument("--run-one", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.run_one:
        print(json.dumps(_run_one(json.loads(args.run_one))))
        return 0
    if not args.build_timeout > 0:
        print(f"error: --build-timeout must be > 0 s, got {args.build_timeout:g}", file=sys.stderr)
        return 2
    BUILD_TIMEOUT = args.build_timeout  # before the pool: its worker processes are forked from this one
    if not (MSL_DIR / "Modelica" / "package.mo").is_file() or not REFERENCE_DIR.is_dir():
        print(f"error: MSL 4.0.0 ({MSL_DIR}) or its reference results ({REFERENCE_DIR}) not found; set IP3D_MSL "
              f"and IP3D_MSL_REFERENCE", file=sys.stderr)
        return 2
    from ip3d.paths import WORK_ROOT

    # the first class of each worker parses MSL: minutes on a loaded machine
    os.environ.setdefault("IP3D_FRONTEND_TIMEOUT", "1200")

    selected = [e for e in examples() if not args.patterns or any(p in e.model for p in args.patterns)]
    if not selected:
        print("error: no example matches", file=sys.stderr)
        return 2
    out = args.out or WORK_ROOT / "build" / "msl"
    if args.report_only:
        saved = [Outcome(**o) for o in json.loads((out / "outcomes.json").read_text())]
        done = {o.model for o in saved}
        missing = [Outcome(e.model, e.sublibrary, "not run", "", "the run ended before this example")
                   for e in selected if e.model not in done]
        report = args.report or SOURCE / "docs" / "msl.md"
        write_report(sorted(saved + missing, key=lambda o: o.model), report, float("nan"), args.workers, args.note)
        print(f"wrote {report}", file=sys.stderr)
        return 0
    done = []  # with --resume: every outcome of the file, kept in it (those of other examples too)
    if args.resume and (out / "outcomes.json").is_file():
        done = [Outcome(**o) for o in json.loads((out / "outcomes.json").read_text())]
    started = time.perf_counter()
    kept = sum(o.model in {e.model for e in selected} for o in done)
    print(f"MSL check: {len(selected)} examples ({kept} kept from {out / 'outcomes.json'}), {args.workers} "
          f"workers", file=sys.stderr)
    outcomes = run_check(selected, out, args.workers, echo=lambda *a, **k: print(*a, file=sys.stderr, **k), done=done)
    seconds = time.perf_counter() - started
    (out / "outcomes.json").write_text(json.dumps([asdict(o) for o in outcomes], indent=1))
    report = args.report or (SOURCE / "docs" / "msl.md" if not args.patterns else None)
    if report is not None:
        write_report(outcomes, report, seconds, args.workers, args.note)
        print(f"wrote {report}", file=sys.stderr)
    counts = {s: sum(o.status == s for o in outcomes) for s in ("verified", "refused", "wrong")}
    print(f"verified {counts['verified']}, refused {counts['refused']}, wrong {counts['wrong']} "
          f"of {len(outcomes)} ({seconds / 60:.1f} min)")
    return 1 if counts["wrong"] else 0


if __name__ == "__main__":
    sys.exit(main())
