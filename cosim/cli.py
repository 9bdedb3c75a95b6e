"""``ip3d simulate``: run the default scenarios and write results and plots."""
from __future__ import annotations

import sys
from pathlib import Path

from ip3d import progress
from ip3d.paths import RESULTS_DIR, SYSTEMS_BUILD_DIR, WORK_ROOT


def add_commands(commands) -> None:
    simulate = commands.add_parser("simulate", help="run the default simulations, write results/ and plots",
                                   description="Build the FMUs if needed, then simulate the open-loop fall "
                                               "of the rod and the scenarios (default: LQR and MRAC from 3 deg "
                                               "and 5 cm, then a 5 cm setpoint step); results and plots go "
                                               "to results/.")
    simulate.add_argument("scenarios", nargs="*", type=Path, metavar="SCENARIO",
                          help="scenario TOML files (default: cosim/scenarios/*.toml)")
    simulate.add_argument("--out", type=Path, default=RESULTS_DIR, help="results directory")
    simulate.set_defaults(run=run_simulate)

    sweep = commands.add_parser(
        "sweep", help="run a sweep file's runs on a Dask cluster, a Parquet row per run",
        description="Run every run of a sweep file (cosim/sweeps/*.toml: a base scenario, the controllers, "
                    "grids and random samples of scenario fields and FMU parameters) on a local Dask cluster "
                    "of one single-threaded worker process per core, or on an existing cluster "
                    "(--scheduler). Writes OUT/<name>.parquet (a row per run) and its plots; runs already in "
                    "the file are skipped (--force runs them again). docs/sweeps.md has the format.")
    sweep.add_argument("file", type=Path, metavar="FILE", help="sweep TOML file")
    sweep.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker processes of the local cluster (default: one per core)")
    sweep.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="run on the existing Dask cluster of this scheduler instead")
    sweep.add_argument("--out", type=Path, default=RESULTS_DIR / "sweeps", help="results directory")
    sweep.add_argument("--force", action="store_true", help="run again the runs already in the results")
    sweep.add_argument("--max-runs", type=int, default=None, metavar="N",
                       help="refuse a sweep of more runs than this before making any (default: 100000)")
    sweep.add_argument("--no-plots", action="store_true", help="do not write the plots at the end")
    sweep.add_argument("--scenarios", type=Path, default=None, metavar="DIR",
                       help="write each run's scenario as a TOML file into DIR (for ip3d simulate) and exit")
    sweep.set_defaults(run=run_sweep)

    sweep_plot = commands.add_parser("sweep-plot", help="plot the results of sweeps",
                                     description="Write the plots of every sweep result (*.parquet) in DIR: maps "
                                                 "of 2-D grids, curves of 1-D grids, distributions and a "
                                                 "sensitivity ranking of random samples.")
    sweep_plot.add_argument("folder", type=Path, metavar="DIR", help="folder of sweep results (ip3d sweep --out)")
    sweep_plot.set_defaults(run=run_sweep_plot)

    design = commands.add_parser("design", help="design LQR, observer and MRAC from the Rig model",
                                 description="Linearize the Rig FMU at the upright equilibrium and compute "
                                             "the LQR gain, the observer gain and the MRAC design per plane.")
    design.add_argument("--json", action="store_true", help="print the whole design as one JSON object")
    design.add_argument("--config", type=Path, default=None,
                        help="TOML file of design weights (see cosim/design/design_defaults.toml)")
    design.add_argument("--report", nargs="?", type=Path, const=WORK_ROOT / "docs" / "reproduction.md", default=None,
                        metavar="FILE", help="write the reproduction report (default docs/reproduction.md)")
    design.add_argument("--fmu", type=Path, default=None, metavar="PATH",
                        help="design for this plant FMU (any FMU with the Rig's interface: inputs Vx, Vy, the "
                             "eight states in the Rig's order) instead of building build/fmus/Rig.fmu; not with "
                             "--write-modelica, whose Design.mo is stamped with the Rig model")
    design.add_argument("--write-modelica", action="store_true",
                        help="the design stage of the build (make fmus runs it between the Rig and the controller "
                             "FMUs): write the design as the controllers' parameter defaults, "
                             "modelica/InvertedPendulum3D/Controllers/Design.mo (generated; rewritten only when "
                             "it changed)")
    design.set_defaults(run=run_design)


def run_simulate(args) -> int:
    """Check the scenarios and the output folder, build, run; 0 if every scenario ended
    ``ok``, 1 if one did not (or a build failed), 2 for a refused input, 130 on Ctrl-C."""
    from ip3d.fmus import build
    from ip3d.fmus.frontend import ModelicaError

    from ip3d.cosim import open_loop
    from ip3d.cosim.master import SimulationInterrupted
    from ip3d.cosim.scenario import ScenarioError
    from ip3d.cosim.simulate import ScenariosFailed, default_scenarios, load_scenarios, prepare, run_prepared
    from ip3d.cosim.ssp import SspError, build_systems
    from ip3d.fmus.libraries import LibraryError

    try:  # refused before any work: the files, then the output folder
        scenarios = load_scenarios(args.scenarios or default_scenarios())
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    problem = _output_folder_problem(args.out)
    if problem:
        print(f"error: --out {args.out}: {problem}", file=sys.stderr)
        return 2
    progress.say("Building FMUs:")  # messages on stderr; the results (table, files) on stdout
    try:
        fmus = {r.name: r.path for r in build.build_fmus(echo=progress.say, detail=progress.items())}
        build_systems(build.FMU_DIR, SYSTEMS_BUILD_DIR, echo=progress.say, detail=progress.items())
        _build_rigs(scenario.rig for scenario in scenarios)
    except (ModelicaError, build.BuildError, SspError, LibraryError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    try:  # the scenarios against their systems: components, parameters, the size of the record
        prepared = prepare(scenarios)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        progress.say("Open loop:")
        open_loop.run(fmus["Rig"], args.out)
        progress.say("Scenarios (co-simulation of the Rig and controller FMUs):")
        run_prepared(scenarios, prepared, args.out)
    except ScenariosFailed as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except SimulationInterrupted as interrupt:
        entry = interrupt.entry
        kept = f"its results up to then are in {entry['csv']}" if entry["csv"] else "it had no results yet"
        skipped = f"; not run: {', '.join(interrupt.not_run)}" if interrupt.not_run else ""
        print(f"interrupted: {entry['scenario']} at t = {entry['simulated_s']:.3f} s; {kept}; "
              f"summary in {args.out / 'summary.json'}{skipped}", file=sys.stderr)
        return 130
    except OSError as error:
        print(f"error: cannot write {error.filename or args.out}: {error.strerror or error}", file=sys.stderr)
        return 1
    finally:
        for _, ssp in prepared:  # also when the open loop fails or is interrupted
            ssp.cleanup()
    return 0


def _message(line: str) -> None:
    """A progress message (stderr: stdout holds the results; -q silences it)."""
    progress.say(line)


def _output_folder_problem(path: Path) -> str | None:
    """Why results cannot be written into the folder ``path`` (created if missing), or None."""
    import os

    if path.exists() and not path.is_dir():
        return "exists and is not a folder"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        return f"cannot be created ({error.strerror or error})"
    if not os.access(path, os.W_OK | os.X_OK):
        return "is not writable"
    return None


def run_sweep(args) -> int:
    """Check the sweep (file, options, every run), build, run; 0 if every run ran (a fall is a
    finding), 1 if a run failed or the cluster could not be reached, 2 for a refused input, 130 on Ctrl-C."""
    from ip3d.fmus import build
    from ip3d.fmus.frontend import ModelicaError

    from ip3d.cosim.ssp import SspError, build_systems
    from ip3d.cosim.sweeps.sweep import SweepInterrupted, check_sweep, export_scenarios, run_sweep as run
    from ip3d.cosim.sweeps.sweep import outputs_problem
    from ip3d.cosim.sweeps.file import MAX_RUNS, SweepError, load_sweep, sweep_rig
    from ip3d.fmus.libraries import LibraryError

    if args.max_runs is not None and args.max_runs < 1:
        print(f"error: --max-runs must be >= 1, got {args.max_runs}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print(f"error: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    if args.scheduler is not None:
        if args.workers is not None:
            print("error: --workers sets the size of the local cluster; with --scheduler the cluster has its own "
                  "workers", file=sys.stderr)
            return 2
        if not args.scheduler.startswith(("tcp://", "tls://")) or len(args.scheduler.split("://", 1)[1]) == 0:
            print(f"error: --scheduler must be an address tcp://HOST:PORT, got {args.scheduler!r}", file=sys.stderr)
            return 2
    try:
        sweep = load_sweep(args.file, args.max_runs or MAX_RUNS)
    except SweepError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    problem = _output_folder_problem(args.scenarios or args.out) or (
        None if args.scenarios else outputs_problem(args.out, sweep.name))
    if problem:
        print(f"error: {'--scenarios' if args.scenarios else '--out'} {args.scenarios or args.out}: {problem}",
              file=sys.stderr)
        return 2
    progress.say("Building FMUs:")
    try:
        build.build_fmus(echo=progress.say, detail=progress.items())
        build_systems(build.FMU_DIR, SYSTEMS_BUILD_DIR, echo=progress.say, detail=progress.items())
        _build_rigs([sweep_rig(sweep)])
    except (ModelicaError, build.BuildError, SspError, LibraryError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    try:
        checked = check_sweep(sweep)
    except SweepError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.scenarios is not None:
        paths = export_scenarios(checked, args.scenarios)
        print(f"wrote {len(paths)} scenario files into {args.scenarios}")
        return 0
    progress.say(f"Sweep {sweep.name}: {len(checked.runs)} runs ({len(sweep.studies)} studies x "
                 f"{len(sweep.controllers)} controllers)")
    try:
        with _sigterm_as_interrupt():
            summary = run(checked, args.out, workers=args.workers, scheduler=args.scheduler, force=args.force,
                          echo=progress.say)
    except SweepInterrupted as interrupt:
        print(f"interrupted: {interrupt.done} of {interrupt.total} runs done, their rows are in {interrupt.path} "
              "(run the same command again to go on)", file=sys.stderr)
        return 130
    except SweepError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (OSError, TimeoutError) as error:
        where = args.scheduler or "the local cluster"
        print(f"error: {where}: {error}", file=sys.stderr)
        return 1
    print(f"wrote {summary['path']}: {summary['total']} runs ({summary['run']} run now, {summary['skipped']} before), "
          f"{summary['not_ok']} not ok now")
    if not args.no_plots:
        from ip3d.cosim.sweeps.plots import write_plots

        for path in write_plots(summary["path"]):
            print(f"wrote {path}")
    if summary["failed"]:
        print(f"error: {summary['failed']} run(s) failed (status 'failed'; the 'reason' column of "
              f"{summary['path']} says why)", file=sys.stderr)
        return 1
    return 0


def _build_rigs(names) -> None:
    """Build the catalog's rigs that scenarios name (``rig = "RigWithDCDrives"``): they are
    built on demand, with the libraries of the ``MODELICAPATH`` variable (MSL for the DC drives)."""
    from ip3d.fmus import build
    from ip3d.fmus.libraries import library_roots

    names = sorted({name for name in names if name is not None})
    if names:
        build.build_fmus(names, echo=progress.say, detail=progress.items(), libraries=library_roots())


def _sigterm_as_interrupt():
    """A context in which SIGTERM stops the work like Ctrl-C (finished results are kept)."""
    import contextlib
    import signal

    @contextlib.contextmanager
    def context():
        def interrupt(signum, frame):
            raise KeyboardInterrupt
        previous = signal.signal(signal.SIGTERM, interrupt)
        try:
            yield
        finally:
            signal.signal(signal.SIGTERM, previous)
    return context()


def run_sweep_plot(args) -> int:
    from ip3d.cosim.sweeps.file import SweepError
    from ip3d.cosim.sweeps.plots import write_plots

    if not args.folder.is_dir():
        print(f"error: {args.folder}: not a folder", file=sys.stderr)
        return 2
    files = sorted(args.folder.glob("*.parquet"))
    if not files:
        print(f"error: {args.folder}: no sweep results (*.parquet) in it", file=sys.stderr)
        return 2
    try:
        for file in files:
            for path in write_plots(file):
                print(f"wrote {path}")
    except SweepError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def run_design(args) -> int:
    import json

    import numpy as np

    from ip3d.fmus import build
    from ip3d.fmus.frontend import ModelicaError

    from ip3d.cosim.design.controllers import DesignError, design_from_fmu, load_weights
    from ip3d.cosim.files import OutputError, check_output

    try:  # refused before any work: a missing or wrong weights file, a report that could not be written
        weights = load_weights(args.config)
        if args.report:
            check_output(args.report, "report")
        if args.fmu is not None and args.write_modelica:
            raise DesignError("--fmu and --write-modelica together: Design.mo is the design of the Rig model "
                              "(make fmus); design for another FMU with --fmu alone (and --report, --json)")
        if args.fmu is not None and not args.fmu.is_file():
            raise DesignError(f"--fmu {args.fmu}: no such file")
    except DesignError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OutputError as error:
        print(f"error: --report {error}", file=sys.stderr)
        return 2
    if args.write_modelica:
        from ip3d.cosim.design.modelica_design import DESIGN_FILE, write_design

        try:
            changed = write_design(build.PACKAGE_DIR, build.FMU_DIR, echo=_message, config=args.config)
        except (ModelicaError, build.BuildError, DesignError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        except OSError as error:
            print(f"error: cannot write {build.PACKAGE_DIR / DESIGN_FILE}: {error.strerror}", file=sys.stderr)
            return 1
        if not changed:
            progress.say(f"  {build.PACKAGE_DIR / DESIGN_FILE}: up to date")
        if not (args.report or args.json):
            return 0
    try:
        if args.fmu is not None:  # a plant FMU of the user's, with the Rig's interface
            plant = args.fmu
        else:
            (rig,) = build.build_fmus(["Rig"], echo=progress.say, detail=progress.items())
            plant = rig.path
        result = design_from_fmu(plant, weights)
    except (ModelicaError, build.BuildError, DesignError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    status = 0
    if args.report:
        from ip3d.cosim.design.report import write_report

        _, disagreements = write_report(result, args.report, plant, echo=progress.say)
        if disagreements:  # the report is kept: it says where
            print(f"error: {len(disagreements)} check(s) of the report disagree:", file=sys.stderr)
            for line in disagreements:
                print(f"  {line}", file=sys.stderr)
            status = 1
    if args.json:
        print(json.dumps(result.to_json(), indent=1))
        return status
    np.set_printoptions(precision=4, suppress=True, linewidth=120)
    print("LQR gain K (rows Vx, Vy; columns psi, psi_dot, x, x_dot, theta, theta_dot, y, y_dot):")
    print(result.K)
    print("Observer gain L^T (rows psi, x, theta, y):")
    print(result.L.T)
    for name, poles in result.poles.items():
        print(f"{name} poles [1/s]:", np.sort_complex(poles))
    for plane, margins in result.margins.items():
        print(f"plane {plane}: phase margin {margins['phase_margin_deg']:.1f} deg, "
              f"gain reduction margin {margins['gain_margin']:.3f}")
    for plane, m in result.mrac.items():
        print(f"MRAC {plane}: K0 = {m.K0[0]}, matching gain K* = {m.K_match[0]}")
    return status
