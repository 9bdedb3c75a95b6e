"""``ip3d simulate``: run the default scenarios and write results and plots."""
from __future__ import annotations

import sys
from pathlib import Path

from ip3d.paths import CALIBRATION_FILE, RESULTS_DIR, SYSTEMS_BUILD_DIR, WORK_ROOT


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
                        help="TOML file of design weights (see cosim/design_defaults.toml)")
    design.add_argument("--report", nargs="?", type=Path, const=WORK_ROOT / "docs" / "reproduction.md", default=None,
                        metavar="FILE", help="write the reproduction report (default docs/reproduction.md)")
    design.add_argument("--write-modelica", action="store_true",
                        help="the design stage of the build (make fmus runs it between the Rig and the controller "
                             "FMUs): write the design as the controllers' parameter defaults, "
                             "modelica/InvertedPendulum3D/Controllers/Design.mo (generated; rewritten only when "
                             "it changed)")
    design.set_defaults(run=run_design)

    calibrate = commands.add_parser(
        "calibrate", help="calibrate the camera from an image of the 49-circle sheet",
        description="Find the 49 circle centres in a PNG or PGM image of the calibration sheet (7 x 7 white "
                    "circles 2.5 cm apart on black, laid in the sphere's plane, its centre circle at the "
                    "world origin), order them into the grid and fit the 8 parameters of the inverted "
                    "pinhole model X = (N_XU U + N_XV V + N_X)/(D_U U + D_V V + 1), Y likewise (world "
                    "metres; image pixels, U right, V down, origin at the top-left pixel's centre). "
                    "Prints the RMS and largest residual in mm and writes the calibration as JSON. The "
                    "sheet has no orientation mark: lay its rows along the table's x axis so that the x "
                    "axis appears within 45 degrees of the image rows; world x is then the image's right, "
                    "world y its top. No rig? 'ip3d calibrate --render-example sheet.png' renders an "
                    "example image (slightly turned and tilted camera, sensor noise), then "
                    "'ip3d calibrate sheet.png --overlay overlay.png'.")
    calibrate.add_argument("image", nargs="?", type=Path, metavar="IMAGE", help="PNG or PGM image of the sheet")
    calibrate.add_argument("--camera", default=None, metavar="SOURCE",
                           help="take the image from this camera instead of IMAGE: any camera source of ip3d "
                                "bridge (udp://HOST:PORT of a rig, a directory of frames, a video file, "
                                "/dev/videoN or its index); the average of --frames frames is calibrated")
    calibrate.add_argument("--frames", type=int, default=8, metavar="N",
                           help="with --camera: frames to average (default 8)")
    calibrate.add_argument("--camera-wait-s", type=float, default=10.0, metavar="SECONDS",
                           help="with --camera: give up when the frames have not come within this time [s] "
                                "(default 10)")
    calibrate.add_argument("--out", type=Path, default=CALIBRATION_FILE, metavar="FILE",
                           help=f"calibration JSON to write (default {CALIBRATION_FILE})")
    calibrate.add_argument("--overlay", type=Path, default=None, metavar="FILE",
                           help="also write a PNG of the detected centres with their grid indices (row, column)")
    calibrate.add_argument("--pitch", type=float, default=0.025, metavar="METRES",
                           help="spacing of the circles [m] (default 0.025)")
    calibrate.add_argument("--render-example", type=Path, default=None, metavar="FILE",
                           help="write a rendered example image of the sheet to FILE (PNG) and exit")
    calibrate.set_defaults(run=run_calibrate)


def run_simulate(args) -> int:
    """Check the scenarios and the output folder, build, run; 0 if every scenario ended
    ``ok``, 1 if one did not (or a build failed), 2 for a refused input, 130 on Ctrl-C."""
    from fmus import build
    from fmus.frontend import ModelicaError

    from . import open_loop
    from .master import SimulationInterrupted
    from .scenario import ScenarioError
    from .simulate import ScenariosFailed, default_scenarios, load_scenarios, prepare, run_prepared
    from .ssp import SspError, build_systems

    try:  # refused before any work: the files, then the output folder
        scenarios = load_scenarios(args.scenarios or default_scenarios())
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    problem = _output_folder_problem(args.out)
    if problem:
        print(f"error: --out {args.out}: {problem}", file=sys.stderr)
        return 2
    print("Building FMUs:", file=sys.stderr)  # messages on stderr; the results (table, files) on stdout
    try:
        fmus = {r.name: r.path for r in build.build_fmus(echo=_message)}
        build_systems(build.FMU_DIR, SYSTEMS_BUILD_DIR, echo=_message)
    except (ModelicaError, build.BuildError, SspError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    try:  # the scenarios against their systems: components, parameters, the size of the record
        prepared = prepare(scenarios)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        print("Open loop:", file=sys.stderr)
        open_loop.run(fmus["Rig"], args.out)
        print("Scenarios (co-simulation of the Rig and controller FMUs):", file=sys.stderr)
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
    """A progress message (stderr: stdout holds the results)."""
    print(line, file=sys.stderr)


def _camera_options_problem(args) -> str | None:
    """Why IMAGE, --camera, --frames and --camera-wait-s cannot go together, or None."""
    import math

    if args.image is None and args.camera is None:
        return "give the IMAGE of the calibration sheet or --camera SOURCE (or --render-example FILE to make one)"
    if args.image is not None and args.camera is not None:
        return "give either IMAGE or --camera SOURCE, not both"
    if not 1 <= args.frames <= 1000:
        return f"--frames must be 1..1000, got {args.frames}"
    if not (math.isfinite(args.camera_wait_s) and args.camera_wait_s > 0):
        return f"--camera-wait-s must be a positive number of seconds, got {args.camera_wait_s}"
    return None


def _grab_frames(camera, count: int, wait_s: float) -> list:
    """``count`` frames from an opened camera source (hardware_io.camera_source), within
    ``wait_s`` [s] (a video file: before it ends); the source is closed."""
    import time

    from hardware_io.transport import LinkError

    frames = []
    try:
        started = time.monotonic()
        while len(frames) < count:
            now = time.monotonic()
            if now - started > wait_s:
                raise LinkError(f"{len(frames)} of {count} frames came within {wait_s:g} s (--camera-wait-s); "
                                "is the camera streaming?")
            ended = getattr(camera, "ended", False)  # a video file at its end: no more frames will come
            frames += [image for _, image in camera.poll(now)]
            if ended and len(frames) < count:
                raise LinkError(f"the video ended after {camera.frames_read} frames, {count} needed (--frames; "
                                "truncated?)")
            time.sleep(0.002)
    finally:
        camera.close()
    return frames[:count]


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
    from fmus import build
    from fmus.frontend import ModelicaError

    from .ssp import SspError, build_systems
    from .sweep import SweepInterrupted, check_sweep, export_scenarios, run_sweep as run
    from .sweep import outputs_problem
    from .sweep_file import MAX_RUNS, SweepError, load_sweep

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
    print("Building FMUs:", file=sys.stderr)
    try:
        build.build_fmus(echo=lambda line: print(line, file=sys.stderr))
        build_systems(build.FMU_DIR, SYSTEMS_BUILD_DIR, echo=lambda line: print(line, file=sys.stderr))
    except (ModelicaError, build.BuildError, SspError) as error:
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
    print(f"Sweep {sweep.name}: {len(checked.runs)} runs ({len(sweep.studies)} studies x "
          f"{len(sweep.controllers)} controllers)", file=sys.stderr)
    try:
        with _sigterm_as_interrupt():
            summary = run(checked, args.out, workers=args.workers, scheduler=args.scheduler, force=args.force,
                          echo=lambda line: print(line, file=sys.stderr))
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
        from .sweep_plots import write_plots

        for path in write_plots(summary["path"]):
            print(f"wrote {path}")
    if summary["failed"]:
        print(f"error: {summary['failed']} run(s) failed (status 'failed'; the 'reason' column of "
              f"{summary['path']} says why)", file=sys.stderr)
        return 1
    return 0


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
    from .sweep_file import SweepError
    from .sweep_plots import write_plots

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

    from fmus import build
    from fmus.frontend import ModelicaError

    from .design import DesignError, design_from_fmu, load_weights
    from .files import OutputError, check_output

    try:  # refused before any work: a missing or wrong weights file, a report that could not be written
        weights = load_weights(args.config)
        if args.report:
            check_output(args.report, "report")
    except DesignError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OutputError as error:
        print(f"error: --report {error}", file=sys.stderr)
        return 2
    if args.write_modelica:
        from .modelica_design import DESIGN_FILE, write_design

        try:
            changed = write_design(build.PACKAGE_DIR, build.FMU_DIR, echo=_message, config=args.config)
        except (ModelicaError, build.BuildError, DesignError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        except OSError as error:
            print(f"error: cannot write {build.PACKAGE_DIR / DESIGN_FILE}: {error.strerror}", file=sys.stderr)
            return 1
        if not changed:
            print(f"  {build.PACKAGE_DIR / DESIGN_FILE}: up to date", file=sys.stderr)
        if not (args.report or args.json):
            return 0
    try:
        (rig,) = build.build_fmus(["Rig"], echo=_message)
        result = design_from_fmu(rig.path, weights)
    except (ModelicaError, build.BuildError, DesignError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if args.report:
        from .report import write_report

        print(f"wrote {write_report(result, args.report, rig.path)}", file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_json(), indent=1))
        return 0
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
    return 0


def run_calibrate(args) -> int:
    from .files import OutputError, check_output, same_file
    from .vision.calibration import (CalibrationError, average_frames, calibrate, check_pitch, render_example,
                                     write_overlay)
    from .vision.images import ImageError, read_grey

    if args.render_example is not None:
        if args.image is not None or args.camera is not None:
            print("error: give either IMAGE, --camera SOURCE or --render-example FILE, not two", file=sys.stderr)
            return 2
        try:
            check_output(args.render_example, "example image", suffix=".png")
        except OutputError as error:
            print(f"error: --render-example {error}", file=sys.stderr)
            return 2
        try:
            render_example(args.render_example)
        except (ImageError, OutputError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        print(f"wrote {args.render_example} (a rendered image of the calibration sheet); "
              f"try: ip3d calibrate {args.render_example} --overlay overlay.png")
        return 0
    problem = _camera_options_problem(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    # refused before any work: bad options, outputs that could not be written, an unreadable image
    outputs = [("--out", args.out, "calibration", None)] + ([("--overlay", args.overlay, "overlay", ".png")]
                                                           if args.overlay else [])
    try:
        check_pitch(args.pitch)
    except CalibrationError as error:
        print(f"error: --pitch: {error}", file=sys.stderr)
        return 2
    for option, path, what, suffix in outputs:
        if args.image is not None and same_file(path, args.image):
            print(f"error: {option} {path} is the IMAGE itself, which the {what} would overwrite", file=sys.stderr)
            return 2
        try:
            check_output(path, what, suffix)
        except OutputError as error:
            print(f"error: {option} {error}", file=sys.stderr)
            return 2
    if args.overlay and same_file(args.out, args.overlay):
        print(f"error: --out and --overlay are the same file ({args.out})", file=sys.stderr)
        return 2
    if args.camera is not None:
        from hardware_io.camera_source import CameraSource
        from hardware_io.transport import LinkError

        try:
            CameraSource.check(args.camera)
            camera = CameraSource(args.camera)  # a video file that cannot be read is refused here
        except LinkError as error:
            print(f"error: --camera {error}", file=sys.stderr)
            return 2
        try:
            image = average_frames(_grab_frames(camera, args.frames, args.camera_wait_s))
        except (LinkError, OSError, ImageError, CalibrationError) as error:
            print(f"error: --camera {args.camera}: {error}", file=sys.stderr)
            return 1
        name = f"{args.camera} ({args.frames} frames averaged)"
    else:
        try:
            image = read_grey(args.image)
        except ImageError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        name = str(args.image)
    try:
        calibration = calibrate(image, pitch=args.pitch, name=name)
    except CalibrationError as error:
        print(f"error: {name}: {error}", file=sys.stderr)
        return 1
    try:
        calibration.save(args.out)
    except OutputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if args.overlay is not None:
        try:
            write_overlay(args.overlay, image, calibration)
        except OutputError as error:
            print(f"error: {error} (the calibration was written to {args.out})", file=sys.stderr)
            return 1
    print(f"49 circles found in {name}: residual RMS {calibration.rms_mm:.3f} mm, "
          f"largest {calibration.max_mm:.3f} mm")
    print(f"wrote {args.out}" + (f" and {args.overlay}" if args.overlay is not None else ""))
    return 0
