"""Sphere detection, tilt angles and the vision sensor block."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ip3d.cosim.vision.angles import tilt_angles
from ip3d.cosim.vision.camera import Camera
from ip3d.cosim.vision.detect import SphereDetector, detect_sphere
from ip3d.cosim.vision.render import Scene, render_calibration_sheet, render_sphere_frame

DEG = math.pi / 180
L = 0.5


@pytest.fixture(scope="module")
def camera():
    return Camera()


@pytest.fixture(scope="module")
def calibration(camera):
    from ip3d.cosim.vision.calibration import calibrate

    return calibrate(render_calibration_sheet(camera, rng=np.random.default_rng(3)))


def sphere_position(psi, theta, x=0.0, y=0.0):
    """World position of the sphere centre (z = 0 is the upright sphere's height)."""
    return np.array([x + L * math.cos(theta) * math.sin(psi), y + L * math.sin(theta),
                     L * math.cos(theta) * math.cos(psi) - L])


def test_detection_is_within_005_px_without_noise():
    camera = Camera(noise_std=0.0)
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(60):
        centre = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.25), rng.uniform(-0.04, 0.0)])
        found = detect_sphere(render_sphere_frame(camera, centre))
        assert found.found
        errors.append(np.hypot(*(np.array([found.u, found.v]) - camera.sphere_image_centre(centre, 0.02))))
    assert max(errors) < 0.05


def test_tracking_uses_the_window_and_falls_back_to_the_full_search(camera):
    rng = np.random.default_rng(1)
    detector = SphereDetector()
    first = detector.detect(render_sphere_frame(camera, [0.0, 0.0, 0.0], rng=rng))
    assert first.found and first.mode == "full"
    near = detector.detect(render_sphere_frame(camera, [0.01, 0.0, 0.0], rng=rng))
    assert near.found and near.mode == "tracking"
    jump = detector.detect(render_sphere_frame(camera, [0.3, -0.2, 0.0], rng=rng))  # far outside the window
    assert jump.found and jump.mode == "full"
    assert abs(jump.u - camera.project([0.3, -0.2, 0.0])[0]) < 0.5


def test_not_found_is_a_result_and_the_tracker_forgets(camera):
    detector = SphereDetector()
    assert detector.detect(render_sphere_frame(camera, [0.0, 0.0, 0.0])).found
    lost = detector.detect(render_sphere_frame(camera, [3.0, 0.0, 0.0], rng=np.random.default_rng(2)))  # out of view
    assert not lost.found and math.isnan(lost.u) and lost.reason
    assert detector.last is None  # no stale position is kept as the track
    blank = detector.detect(np.zeros((600, 800), dtype=np.uint8))
    assert not blank.found and "no bright object" in blank.reason
    assert not detector.detect(np.zeros((5, 5, 3), dtype=np.uint8)).found


def test_small_and_odd_sized_frames(camera):
    small = Camera(width=160, height=120, focal_px=140.0)
    frame = render_sphere_frame(small, [0.02, 0.01, 0.0])
    found = SphereDetector(expected_radius_px=2.5).detect(frame)
    assert found.found and abs(found.u - small.project([0.02, 0.01, 0.0])[0]) < 0.2


@pytest.mark.parametrize("case, limit_px", [("gradient", 0.1), ("glare", 0.1), ("occluded", 0.5)])
def test_real_frame_conditions_stay_within_documented_limits(camera, case, limit_px):
    """Uneven lighting and glare barely move the centre; a sphere a third hidden is found by
    fitting the visible arc, to half a pixel."""
    centre = [0.08, -0.05, -0.01]
    true = camera.sphere_image_centre(centre, 0.02)
    scene = Scene(light_gradient=0.6) if case == "gradient" else Scene(glare=200.0) if case == "glare" else Scene()
    occluder = None
    if case == "occluded":  # cover a quarter of the sphere's image
        u, v = int(true[0]), int(true[1])
        occluder = (u + 3, v - 20, u + 20, v + 20)
    frame = render_sphere_frame(camera, centre, scene, rng=np.random.default_rng(4), occluder=occluder)
    found = detect_sphere(frame)
    assert found.found
    assert np.hypot(found.u - true[0], found.v - true[1]) < limit_px


def test_angles_formula_and_status():
    tilt = tilt_angles(*sphere_position(0.1, -0.2)[:2], 0.0, 0.0, L)
    assert tilt.ok and tilt.psi == pytest.approx(0.1) and tilt.theta == pytest.approx(-0.2)
    bad = tilt_angles(0.0, 0.6, 0.0, 0.0, L)
    assert not bad.ok and math.isnan(bad.psi) and "exceeds l" in bad.status
    bad_psi = tilt_angles(0.49, 0.1, 0.0, 0.0, L)
    assert not bad_psi.ok and "l cos(theta)" in bad_psi.status


def test_angle_error_over_a_tilt_sweep_at_nominal_noise(camera, calibration):
    """Full pipeline: render with noise, detect, calibration, angles; tilts up to 15 degrees."""
    rng = np.random.default_rng(5)
    detector = SphereDetector()
    errors, errors_plain = [], []
    for psi_deg in np.linspace(-15, 15, 7):
        for theta_deg in np.linspace(-15, 15, 7):
            psi, theta = psi_deg * DEG, theta_deg * DEG
            cart = (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1))
            centre = sphere_position(psi, theta, *cart)
            found = detector.detect(render_sphere_frame(camera, centre, cart=cart, rng=rng))
            assert found.found
            X, Y = calibration.to_world(found.u, found.v)
            tilt = tilt_angles(float(X), float(Y), *cart, L, camera.position)
            plain = tilt_angles(float(X), float(Y), *cart, L)
            errors += [tilt.psi - psi, tilt.theta - theta]
            errors_plain += [plain.psi - psi, plain.theta - theta]
    rms = math.degrees(math.sqrt(np.mean(np.square(errors))))
    rms_plain = math.degrees(math.sqrt(np.mean(np.square(errors_plain))))
    assert rms < 0.1
    assert rms_plain > 2 * rms  # the paper's formula alone carries the parallax of the lowered sphere


def test_vision_sensor_holds_and_flags_when_the_sphere_is_lost(camera, calibration):
    from ip3d.cosim.vision.sensor import VisionSensor

    sensor = VisionSensor("camera", camera, calibration, rod_length=L, latency=0.0, seed=1)
    sensor.start(0.0)
    t, h = 0.0, 1e-3
    inputs = dict(zip(("X_B", "Y_B", "Z_B"), sphere_position(2 * DEG, -1 * DEG)), x=0.0, y=0.0, psi=2 * DEG,
                  theta=-1 * DEG)
    inputs["Z_B"] += L  # the plant's Z_B is the height above the joint
    sensor.set_inputs(t, inputs)
    good = sensor.get_outputs(t)
    assert good["vision_ok"] == 1.0 and good["psi_m"] == pytest.approx(2 * DEG, abs=0.05 * DEG)
    sensor.step(t, h)
    lost_inputs = {**inputs, "X_B": 5.0}  # far out of view
    for k in range(1, 30):
        t = k * h
        sensor.set_inputs(t, lost_inputs)
        out = sensor.get_outputs(t)
        sensor.step(t, h)
    assert out["vision_ok"] == 0.0 and out["psi_m"] == good["psi_m"]  # held, flagged
    assert sensor.lost_frames >= 3


def test_motion_blur_is_found_at_the_middle_of_the_exposure():
    camera = Camera(noise_std=0.0, exposure_s=0.004)
    path = [np.array([0.05 + 0.002 * k, -0.02, 0.0]) for k in range(5)]  # 8 mm in one exposure
    found = detect_sphere(render_sphere_frame(camera, path))
    middle = np.mean([camera.sphere_image_centre(c, 0.02) for c in path], axis=0)
    assert found.found and np.hypot(found.u - middle[0], found.v - middle[1]) < 0.1
