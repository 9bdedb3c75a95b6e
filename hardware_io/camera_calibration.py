"""``ip3d calibrate``: the camera's calibration from an image of the 49-circle sheet, or from
frames of the rig's camera (``--camera``: a camera source of the bridge, :mod:`ip3d.hardware_io.camera_source`).

The command lives with the hardware because its camera source does; the calibration itself
is :mod:`ip3d.cosim.vision.calibration`. An existing calibration (``--out``) is kept unless
``--force``: it may be the one made from the rig's camera.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ip3d.paths import CALIBRATION_FILE

__all__ = ["add_command", "run_calibrate"]


def add_command(commands) -> None:
    """``ip3d calibrate`` on ``commands`` (an argparse sub-parsers object)."""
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
    calibrate.add_argument("--force", action="store_true",
                           help="replace the calibration --out names when there is one (without it, an existing "
                                "calibration is kept and the command refused: it may be the rig camera's)")
    calibrate.add_argument("--overlay", type=Path, default=None, metavar="FILE",
                           help="also write a PNG of the detected centres with their grid indices (row, column)")
    calibrate.add_argument("--pitch", type=float, default=0.025, metavar="METRES",
                           help="spacing of the circles [m] (default 0.025)")
    calibrate.add_argument("--render-example", type=Path, default=None, metavar="FILE",
                           help="write a rendered example image of the sheet to FILE (PNG) and exit")
    calibrate.set_defaults(run=run_calibrate)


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
    """``count`` frames from an opened camera source (ip3d.hardware_io.camera_source), within
    ``wait_s`` [s] (a video file: before it ends); the source is closed."""
    import time

    from ip3d.hardware_io.transport import LinkError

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


def run_calibrate(args) -> int:
    from ip3d.cosim.files import OutputError, check_output, same_file
    from ip3d.cosim.vision.calibration import (CalibrationError, average_frames, calibrate, check_pitch, render_example,
                                     write_overlay)
    from ip3d.cosim.vision.images import ImageError, read_grey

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
    if args.out.is_file() and not args.force:  # a user's calibration (of the rig's camera?) is not replaced by default
        print(f"error: --out {args.out}: a calibration is there already; give another --out FILE, or --force to "
              "replace it", file=sys.stderr)
        return 2
    if args.camera is not None:
        from ip3d.hardware_io.camera_source import CameraSource
        from ip3d.hardware_io.transport import LinkError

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
