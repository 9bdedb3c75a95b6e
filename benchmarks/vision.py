"""Cost of the vision pipeline (``ip3d.cosim.vision``) against the camera's frame rate.

Four measurements, each the best of a few repeats with garbage collection off (as in
``fmu_calls``); the frames and the calibration sheet are rendered outside the clock:

* sphere detection (``SphereDetector``) on 800 x 600 frames with sensor noise, the sphere
  at a few positions: tracking (a previous position near the sphere) and full search
  (``reset()`` before every frame);
* rendering one frame of sphere, rod and cart with noise, as the vision sensor does once
  per camera frame;
* calibration (``calibrate``) on a rendered sheet, and its parts;
* the LQR scenario with ``sensor.kind = "vision"`` against ``sensor.kind = "ideal"``;
* parts a, b and d again with the renderer and detector of ``PREVIOUS_VISION`` (before
  issue 12), side by side in the same run (``time_previous``).

``python -m benchmarks.vision --previous DIR --systems DIR --repeats N`` is the subprocess
of ``time_previous``: it imports ``DIR/render.py`` and ``DIR/detect.py`` as
``ip3d.cosim.vision.render`` and ``ip3d.cosim.vision.detect`` and prints parts a, b and d as JSON.
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from .fmu_calls import _timed

__all__ = ["time_detection", "time_rendering", "time_calibration", "time_sensor_in_loop", "time_previous", "accuracy",
           "format_part", "TARGETS", "PREVIOUS_VISION"]

TARGETS = {"tracking_ms": 0.10, "full_ms": 0.40, "render_ms": 0.30, "real_time": 20.0,
           "detection_px": 0.05, "calibration_mm": 0.2, "angle_deg": 0.1}
"""Issue 12's targets (times on an idle machine) and the accuracy bounds of the tests
(tests/test_vision.py, tests/test_calibration.py), printed next to the figures."""

POSITIONS = ((0.0, 0.0, 0.0), (0.08, 0.05, 0.0), (-0.2, 0.12, 0.0), (0.3, -0.25, 0.0))
"""Sphere centres [m] in the sphere plane (z = 0); the camera looks down from 1.2 m."""
FRAMES = 16
"""Frames per position, each with its own noise (``default_rng(k)``)."""
PASSES = 8
"""Passes over the frames of a position per repeat."""
TRACK_OFFSET_PX = (3.0, -2.0)
"""Where the tracker's previous position is, relative to the sphere's image centre [px]."""
TILT = math.radians(3.0)
"""Tilt of the rod in the rendered frames of part b (on both axes)."""
CALIBRATIONS = 5
"""Calls per repeat of ``calibrate`` and of each of its parts."""
SCENARIO = "lqr"
"""The scenario of part d, ``cosim/scenarios/<name>.toml``."""
PREVIOUS_VISION = "f92a75d"
"""The revision issue 12 was filed against: its ``render.py`` and ``detect.py`` are timed
beside today's (the rest of the code, the camera and the sensor block are today's)."""


def _camera():
    from ip3d.cosim.vision.camera import Camera

    return Camera()


def _radius_px(camera) -> float:
    """The sphere's image radius [px] directly below the camera, as ``VisionSensor`` sets it."""
    from ip3d.cosim.vision.render import Scene

    return camera.focal_px * Scene().sphere_radius / camera.position[2]


def _detect_all(detector, frames, reset: bool) -> list:
    results = []
    for _ in range(PASSES):
        for frame in frames:
            if reset:
                detector.reset()
            results.append(detector.detect(frame))
    return results


def time_detection(repeats: int) -> dict:
    """Tracking and full search on ``FRAMES`` noisy frames at each of ``POSITIONS``.

    Raises ``RuntimeError`` if a timed detection misses the sphere or runs in the other
    mode, so the figures are those of the path they are labelled with.

    Returns
    -------
    dict
        ``width``, ``height``, ``frame_rate``, ``detections`` (per position and mode per
        repeat), ``rows`` (one per position: ``centre``, ``radius_px``, ``tracking_s`` and
        ``full_s``, best seconds per frame, ``error_px``, the largest distance of a
        detection from the exact silhouette centre), ``tracking_s`` and ``full_s`` (the mean
        over the positions).
    """
    from ip3d.cosim.vision.detect import SphereDetector
    from ip3d.cosim.vision.render import Scene, render_sphere_frame

    camera = _camera()
    radius = Scene().sphere_radius
    rows = []
    for centre in POSITIONS:
        frames = [render_sphere_frame(camera, centre, rng=np.random.default_rng(k)) for k in range(FRAMES)]
        truth = camera.sphere_image_centre(np.asarray(centre), radius)
        detector = SphereDetector(expected_radius_px=_radius_px(camera))
        detector.detect(frames[0])  # compiled code loaded (or compiled) before the clock
        times, errors = {"tracking": [], "full": []}, []
        for _ in range(repeats):
            for mode in ("tracking", "full"):
                detector.last = (truth[0] + TRACK_OFFSET_PX[0], truth[1] + TRACK_OFFSET_PX[1])
                out = []
                times[mode].append(_timed(lambda: out.extend(_detect_all(detector, frames, mode == "full")))
                                   / len(out))
                bad = [d for d in out if not d.found or d.mode != mode]
                if bad:
                    raise RuntimeError(f"sphere at {centre}: {len(bad)} of {len(out)} {mode} detections "
                                       f"{'missed' if not bad[0].found else 'ran as ' + bad[0].mode} ({bad[0].reason})")
                errors += [math.hypot(d.u - truth[0], d.v - truth[1]) for d in out[:FRAMES]]
        rows.append({"centre": centre, "radius_px": _radius_px(camera),
                     "tracking_s": min(times["tracking"]), "full_s": min(times["full"]), "error_px": max(errors)})
    return {"width": camera.width, "height": camera.height, "frame_rate": camera.frame_rate,
            "detections": FRAMES * PASSES, "rows": rows,
            "tracking_s": float(np.mean([r["tracking_s"] for r in rows])),
            "full_s": float(np.mean([r["full_s"] for r in rows]))}


def time_rendering(repeats: int) -> dict:
    """``render_sphere_frame`` with the rod and the cart and noise, at each of ``POSITIONS``.

    The sphere is at the position, the cart below it so that the rod leans by ``TILT`` on
    both axes; a new generator per frame, as ``VisionSensor`` makes one. The bank of noise
    fields (built on the first noisy frame of a process) is built before the clock.

    Returns
    -------
    dict
        ``frames`` (per repeat), ``render_s`` (best seconds per frame).
    """
    from ip3d.cosim.vision.render import Scene, render_sphere_frame

    camera, scene = _camera(), Scene()
    lean = scene.rod_length * math.sin(TILT)
    poses = [(np.asarray(c), (c[0] - lean, c[1] - lean)) for c in POSITIONS]
    render_sphere_frame(camera, poses[0][0], scene, cart=poses[0][1], rng=np.random.default_rng(0))

    def loop():
        for k in range(FRAMES):
            for centre, cart in poses:
                render_sphere_frame(camera, centre, scene, cart=cart, rng=np.random.default_rng([0, k]))

    frames = FRAMES * len(poses)
    return {"frames": frames, "render_s": min(_timed(loop) for _ in range(repeats)) / frames}


def time_calibration(repeats: int) -> dict:
    """``calibrate`` on a rendered sheet, and ``find_circles``, ``order_grid``, ``fit`` alone.

    One untimed call first (imports, caches). The sheet is rendered as the scenarios
    render it (``default_rng(7)``); its rendering is timed too, as the co-simulation does
    it once per camera set-up and process.

    Returns
    -------
    dict
        ``calibrate_s``, ``find_circles_s``, ``order_grid_s``, ``fit_s``, ``sheet_s`` (best
        seconds per call), ``rms_mm``, ``max_mm`` (the fit's residuals in the sheet plane).
    """
    from ip3d.cosim.vision.calibration import calibrate, find_circles, fit, grid_world, order_grid
    from ip3d.cosim.vision.render import render_calibration_sheet

    camera = _camera()
    sheet = []
    sheet_s = min(_timed(lambda: sheet.append(render_calibration_sheet(camera, rng=np.random.default_rng(7))))
                  for _ in range(repeats))
    image = sheet[0]
    result = calibrate(image)
    centres = find_circles(image)
    grid = order_grid(centres)
    points, world = centres[grid].reshape(-1, 2), grid_world().reshape(-1, 2)
    calls = {"calibrate_s": lambda: calibrate(image), "find_circles_s": lambda: find_circles(image),
             "order_grid_s": lambda: order_grid(centres), "fit_s": lambda: fit(points, world)}
    out = {"sheet_s": sheet_s, "rms_mm": result.rms_mm, "max_mm": result.max_mm}
    for key, call in calls.items():
        out[key] = min(_timed(lambda: [call() for _ in range(CALIBRATIONS)]) for _ in range(repeats)) / CALIBRATIONS
    return out


def time_sensor_in_loop(systems_dir: Path, repeats: int) -> dict:
    """``run_scenario`` of ``SCENARIO`` with ``sensor.kind = "vision"`` and ``"ideal"``.

    Both include building the system (FMU extraction and instantiation). The vision
    sensor's calibration (cached per process and camera set-up) is done before the clock
    by one untimed ``build_system``.

    Returns
    -------
    dict
        ``label``, ``duration``, ``step``, ``camera_rate``, ``frames`` (camera frames of
        the run), ``vision_s``, ``ideal_s`` (best wall seconds), ``vision_ok`` (share of the
        vision run's steps with a fresh, good measurement held).
    """
    from ip3d.cosim.scenario import SCENARIO_DIR, build_system, load_scenario, run_scenario

    scenarios = {}
    for kind in ("vision", "ideal"):
        scenarios[kind] = load_scenario(SCENARIO_DIR / f"{SCENARIO}.toml", systems_dir)
        scenarios[kind].sensor.kind = kind
    _, ssp = build_system(scenarios["vision"])
    ssp.cleanup()
    times, results = {"vision": [], "ideal": []}, {}
    for _ in range(repeats):
        for kind, scenario in scenarios.items():
            times[kind].append(_timed(lambda: results.update({kind: run_scenario(scenario)})))
    scenario = scenarios["vision"]
    for kind, result in results.items():
        if not result.complete:
            raise RuntimeError(f"{scenario.label} with sensor.kind = {kind!r} did not run to the end")
    return {"label": scenario.label, "duration": scenario.duration, "step": scenario.step,
            "camera_rate": scenario.sensor.camera_rate_hz,
            "frames": int(math.floor(scenario.duration * scenario.sensor.camera_rate_hz + 1e-9)) + 1,
            "vision_s": min(times["vision"]), "ideal_s": min(times["ideal"]),
            "vision_ok": float(np.mean(results["vision"]["camera.vision_ok"]))}


def time_previous(work: Path, systems_dir: Path, repeats: int, revision: str = PREVIOUS_VISION) -> dict:
    """Parts a, b and d with ``render.py`` and ``detect.py`` of ``revision`` (from git), in
    a subprocess (``python -m benchmarks.vision --previous``).

    Returns
    -------
    dict
        ``revision``, and ``detection``, ``rendering``, ``loop`` as :func:`time_detection`,
        :func:`time_rendering`, :func:`time_sensor_in_loop` give them; or ``revision`` and
        ``error`` (why not: no git history, the revision missing, the run failed).
    """
    from ip3d.paths import SOURCE_ROOT

    folder = work / f"vision-{revision}"
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("render", "detect"):
        shown = subprocess.run(["git", "-C", str(SOURCE_ROOT), "show", f"{revision}:cosim/vision/{name}.py"],
                               capture_output=True, text=True)
        if shown.returncode != 0:
            return {"revision": revision, "error": (shown.stderr.strip().splitlines() or ["git failed"])[-1]}
        (folder / f"{name}.py").write_text(shown.stdout)
    run = subprocess.run([sys.executable, "-m", "benchmarks.vision", "--previous", str(folder), "--systems",
                          str(systems_dir), "--repeats", str(repeats)], cwd=str(SOURCE_ROOT), capture_output=True,
                         text=True)
    if run.returncode != 0:
        return {"revision": revision, "error": (run.stderr.strip().splitlines() or ["failed"])[-1]}
    return {"revision": revision, **json.loads(run.stdout.strip().splitlines()[-1])}


def _install_previous(folder: Path) -> None:
    """Import ``folder/render.py`` and ``folder/detect.py`` as ``ip3d.cosim.vision.render`` and
    ``ip3d.cosim.vision.detect``, before anything imports those (the sensor block then uses them)."""
    import importlib.util

    import ip3d.cosim.vision  # noqa: F401  (the package of the relative imports)

    for name in ("render", "detect"):
        spec = importlib.util.spec_from_file_location(f"ip3d.cosim.vision.{name}", folder / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.vision",
                                     description="parts a, b and d with another render.py and detect.py, as JSON")
    parser.add_argument("--previous", type=Path, required=True, help="folder holding render.py and detect.py")
    parser.add_argument("--systems", type=Path, required=True, help="folder of the packed .ssp systems")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    _install_previous(args.previous)
    results = {"detection": time_detection(args.repeats), "rendering": time_rendering(args.repeats),
               "loop": time_sensor_in_loop(args.systems, args.repeats)}
    print(json.dumps(results, default=float))
    return 0


def accuracy() -> dict:
    """The accuracy the tests bound, measured as they measure it.

    Returns
    -------
    dict
        ``detection_px``: the largest distance of a detection from the exact silhouette
        centre over 60 noise-free frames at random positions in the field of view
        (tests/test_vision.py); ``angle_deg``: the RMS angle error of the whole pipeline
        (render with noise, detect, calibration, parallax-corrected angles) over a 7 x 7
        sweep of tilts up to 15 degrees with the cart at random.
    """
    from ip3d.cosim.vision.angles import tilt_angles
    from ip3d.cosim.vision.calibration import calibrate
    from ip3d.cosim.vision.camera import Camera
    from ip3d.cosim.vision.detect import SphereDetector, detect_sphere
    from ip3d.cosim.vision.render import Scene, render_calibration_sheet, render_sphere_frame

    quiet = Camera(noise_std=0.0)
    rng = np.random.default_rng(0)
    radius = Scene().sphere_radius
    worst = 0.0
    for _ in range(60):
        centre = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.25), rng.uniform(-0.04, 0.0)])
        found = detect_sphere(render_sphere_frame(quiet, centre))
        truth = quiet.sphere_image_centre(centre, radius)
        worst = max(worst, math.hypot(found.u - truth[0], found.v - truth[1]) if found.found else math.inf)
    camera, length = _camera(), Scene().rod_length
    mapping = calibrate(render_calibration_sheet(camera, rng=np.random.default_rng(3)))
    detector, errors = SphereDetector(), []
    for psi in np.radians(np.linspace(-15, 15, 7)):
        for theta in np.radians(np.linspace(-15, 15, 7)):
            cart = rng.uniform(-0.1, 0.1, 2)
            centre = np.array([cart[0] + length * math.cos(theta) * math.sin(psi), cart[1] + length * math.sin(theta),
                               length * math.cos(theta) * math.cos(psi) - length])
            found = detector.detect(render_sphere_frame(camera, centre, cart=cart, rng=rng))
            X, Y = mapping.to_world(found.u, found.v) if found.found else (math.nan, math.nan)
            tilt = tilt_angles(float(X), float(Y), *cart, length, camera.position)
            errors += [tilt.psi - psi, tilt.theta - theta]
    return {"detection_px": worst, "angle_deg": math.degrees(math.sqrt(np.mean(np.square(errors))))}


def _met(value: float, target: float, at_most: bool = True) -> str:
    """``target <= 0.1: met`` (or ``NOT met``)."""
    ok = value <= target if at_most else value >= target
    return f"target {'<=' if at_most else '>='} {target:g}: {'met' if ok else 'NOT met'}"


def _rate(seconds: float, frame_rate: float) -> str:
    """``ms/frame  frames/s  x camera`` columns."""
    return f"{seconds * 1e3:9.3f} {1.0 / seconds:9.0f} {1.0 / (seconds * frame_rate):8.1f}x"


def format_part(results: dict, repeats: int) -> list[str]:
    """The lines of part 6 (``results``: ``detection``, ``rendering``, ``calibration``, ``loop``)."""
    d = results["detection"]
    rate = d["frame_rate"]
    head = f"{'ms/frame':>9} {'frames/s':>9} {'x camera':>9}"
    lines = [f"6. Vision: ip3d.cosim.vision at {d['width']}x{d['height']} against the camera's {rate:g} frames/s "
             f"(best of {repeats}, garbage collection off)",
             f"  a. Sphere detection (SphereDetector, radius {d['rows'][0]['radius_px']:.1f} px), "
             f"{d['detections']} detections per position and mode, noisy frames rendered before the clock",
             f"     tracking: previous position {math.hypot(*TRACK_OFFSET_PX):.1f} px off the sphere; "
             "full search: reset() before each frame",
             f"  {'sphere at [m]':<19} {'tracking':^29}   {'full search':^29} {'error':>8}",
             f"  {'':<19} {head}   {head} {'[px]':>8}"]
    for row in d["rows"]:
        where = "(" + ", ".join(f"{x:g}" for x in row["centre"][:2]) + ")"
        lines.append(f"  {where:<19} {_rate(row['tracking_s'], rate)}   {_rate(row['full_s'], rate)} "
                     f"{row['error_px']:8.3f}")
    lines += [f"  {'mean':<19} {_rate(d['tracking_s'], rate)}   {_rate(d['full_s'], rate)}",
              f"  {'':<19} {_met(d['tracking_s'] * 1e3, TARGETS['tracking_ms']):>29}   "
              f"{_met(d['full_s'] * 1e3, TARGETS['full_ms']):>29}",
              "  (x camera: how many times faster than the camera's frame rate; error: largest distance of a "
              "detection from the exact silhouette centre)",
              ""]
    r = results["rendering"]
    lines += [f"  b. Rendering one frame (render_sphere_frame: sphere, rod and cart, noise), {r['frames']} frames "
              "at the positions above, rod tilted 3 deg",
              f"  {'':<19} {head}",
              f"  {'render':<19} {_rate(r['render_s'], rate)}   {_met(r['render_s'] * 1e3, TARGETS['render_ms'])}",
              f"  {'render + tracking':<19} {_rate(r['render_s'] + d['tracking_s'], rate)}",
              ""]
    c = results["calibration"]
    lines += [f"  c. Calibration on a rendered sheet of 49 circles (RMS {c['rms_mm']:.3f} mm, "
              f"largest {c['max_mm']:.3f} mm in the sheet plane; {_met(c['rms_mm'], TARGETS['calibration_mm'])}), "
              f"{CALIBRATIONS} calls per repeat",
              f"  {'':<48} {'ms':>8}",
              f"  {'calibrate(image)':<48} {c['calibrate_s'] * 1e3:8.2f}",
              f"  {'  find_circles (threshold, blobs, centroids)':<48} {c['find_circles_s'] * 1e3:8.2f}",
              f"  {'  order_grid (7 x 7 labelling)':<48} {c['order_grid_s'] * 1e3:8.2f}",
              f"  {'  fit (8 parameters, least squares)':<48} {c['fit_s'] * 1e3:8.2f}",
              f"  {'render_calibration_sheet (not part of calibrate)':<48} {c['sheet_s'] * 1e3:8.2f}",
              ""]
    o = results["loop"]
    extra = (o["vision_s"] - o["ideal_s"]) / o["frames"]
    lines += [f"  d. The vision sensor in the loop: {o['label']} scenario, {o['duration']:g} s at "
              f"{o['step'] * 1e3:g} ms, {o['frames']} camera frames at {o['camera_rate']:g} frames/s, run_scenario",
              f"     only sensor.kind differs (the same camera rate and latency, {SCENARIO}.toml otherwise)",
              f"  {'sensor.kind':<48} {'wall [s]':>9} {'real-time':>10}",
              f"  {'vision (render, detect, calibration, angles)':<48} {o['vision_s']:9.3f} "
              f"{o['duration'] / o['vision_s']:9.2f}x   {_met(o['duration'] / o['vision_s'], TARGETS['real_time'], False)}",
              f"  {'ideal (sampled angles)':<48} {o['ideal_s']:9.3f} {o['duration'] / o['ideal_s']:9.2f}x",
              f"  {'ratio vision/ideal':<48} {o['vision_s'] / o['ideal_s']:8.1f}x",
              f"  {'extra cost per camera frame [ms]':<48} {extra * 1e3:9.3f}",
              f"  (both build the system; vision_ok over the run: {100 * o['vision_ok']:.1f} % of the steps)"]
    a = results.get("accuracy")
    if a is not None:
        lines += ["",
                  "  e. Accuracy (the tests' bounds; must not move with the speed)",
                  f"  {'detection error, 60 noise-free frames, largest [px]':<56} {a['detection_px']:8.4f}   "
                  f"{_met(a['detection_px'], TARGETS['detection_px'])}",
                  f"  {'calibration residual, RMS [mm] (c.)':<56} {c['rms_mm']:8.4f}   "
                  f"{_met(c['rms_mm'], TARGETS['calibration_mm'])}",
                  f"  {'angle error, 7 x 7 tilts to 15 deg with noise, RMS [deg]':<56} {a['angle_deg']:8.4f}   "
                  f"{_met(a['angle_deg'], TARGETS['angle_deg'])}"]
    p = results.get("previous")
    if p is not None:
        before = " (before issue 12)" if p["revision"] == PREVIOUS_VISION else ""
        lines += ["", f"  f. Side by side with the renderer and detector of {p['revision']}{before}, "
                      "measured in this run as a to d"]
        if "error" in p:
            lines.append(f"  (not measured: {p['error']})")
        else:
            pd, pl = p["detection"], p["loop"]
            rows = [("tracking, mean [ms/frame]", d["tracking_s"] * 1e3, pd["tracking_s"] * 1e3, "tracking_ms", True),
                    ("full search, mean [ms/frame]", d["full_s"] * 1e3, pd["full_s"] * 1e3, "full_ms", True),
                    ("rendering [ms/frame]", r["render_s"] * 1e3, p["rendering"]["render_s"] * 1e3, "render_ms", True),
                    (f"{o['label']} scenario, vision sensor [x real time]", o["duration"] / o["vision_s"],
                     pl["duration"] / pl["vision_s"], "real_time", False),
                    ("  the same, ideal sensor [x real time]", o["duration"] / o["ideal_s"],
                     pl["duration"] / pl["ideal_s"], None, False)]
            lines.append(f"  {'':<48} {'now':>9} {p['revision']:>9} {'speed-up':>9}")
            for label, now, before, target, time_like in rows:
                gain = before / now if time_like else now / before
                met = "" if target is None else "   " + _met(now, TARGETS[target], time_like)
                lines.append(f"  {label:<48} {now:9.3f} {before:9.3f} {gain:8.1f}x{met}")
    return lines


if __name__ == "__main__":
    sys.exit(_main())
