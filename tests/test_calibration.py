"""Camera calibration from the 49-circle sheet: accuracy on rendered images, the grid
labelling under any rotation, the errors for bad images and files, and ``ip3d calibrate``."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from ip3d.cosim.vision.calibration import (PARAMETERS, Calibration, CalibrationError, calibrate, find_circles,
                                      grid_world, order_grid)
from ip3d.cosim.vision.camera import Camera, rotation
from ip3d.cosim.vision.images import ImageError, read_grey, write_png
from ip3d.cosim.vision.render import render_calibration_sheet

# (yaw, tilt_x, tilt_y) [deg], position [m]
CAMERAS = {
    "straight": ((0, 0, 0), (0.0, 0.0, 1.2)),
    "yaw30_tilted": ((30, 8, 5), (0.03, -0.02, 1.15)),
    "yaw120_tilted": ((120, 5, -8), (-0.02, 0.01, 1.25)),
}


def camera(name) -> Camera:
    angles, position = CAMERAS[name]
    return Camera(R=rotation(*angles), position=np.array(position))


@pytest.fixture(scope="module")
def sheets():
    """Rendered sheet images (distortion off, sensor noise on) of each camera."""
    return {name: render_calibration_sheet(camera(name), rng=np.random.default_rng(5)) for name in CAMERAS}


def quarter_turn(yaw_deg) -> np.ndarray:
    """The sheet frame of the labelling chosen for a camera turned by ``yaw``: the world frame
    turned by the multiple of 90 degrees nearest to ``yaw`` (p_sheet = Rz(-k 90) p)."""
    k = round(yaw_deg / 90)
    c, s = round(math.cos(k * math.pi / 2)), round(math.sin(k * math.pi / 2))
    return np.array([[c, s], [-s, c]])


@pytest.mark.parametrize("name", CAMERAS)
def test_recovers_the_camera_on_the_sheet_plane(sheets, name):
    cal = calibrate(sheets[name])
    assert cal.rms_mm < 0.2 and cal.max_mm < 0.5
    # a fine grid over the sheet: its images through the true camera map back to the points
    g = np.linspace(-0.09, 0.09, 37)
    X, Y = np.meshgrid(g, g)
    points = np.stack([X, Y, np.zeros_like(X)], axis=-1).reshape(-1, 3)
    uv = camera(name).project(points)
    x, y = cal.to_world(uv[:, 0], uv[:, 1])
    expected = points[:, :2] @ quarter_turn(CAMERAS[name][0][0]).T
    error_mm = np.hypot(x - expected[:, 0], y - expected[:, 1]) * 1000
    assert np.sqrt(np.mean(error_mm ** 2)) < 0.2
    assert error_mm.max() < 0.4
    # the centres are ordered by grid row and column; the centre circle maps to the origin
    assert cal.centres.shape == (7, 7, 2)
    assert np.allclose(cal.to_world(*cal.centres[3, 3]), 0, atol=2e-4)
    back = np.stack(cal.to_image(*cal.to_world(uv[:, 0], uv[:, 1])), axis=-1)
    assert np.allclose(back, uv, atol=1e-6)


@pytest.mark.parametrize("yaw", [-170, -100, -35, 7, 30, 37, 55, 120, 145, 179])
def test_grid_labelling_for_any_rotation_and_perspective(yaw):
    """Shuffled exact projections of the circle centres: the labelling is the sheet's turn
    nearest to the camera's nominal orientation (world x to the right). (Within a few degrees
    of 45 the apparent angle in the image decides, which the tilt and perspective shift.)"""
    cam = Camera(R=rotation(yaw, 12, -9), position=np.array([0.05, -0.04, 0.8]))
    world = grid_world(0.025)
    uv = cam.project(np.concatenate([world, np.zeros((7, 7, 1))], axis=-1)).reshape(-1, 2)
    order = np.random.default_rng(yaw + 1000).permutation(49)
    grid = order_grid(uv[order])
    labelled = uv[order][grid]  # image centres by the found (row, column)
    expected = world.reshape(-1, 2) @ quarter_turn(yaw)  # world of each labelled point, in the true frame
    truth = cam.project(np.concatenate([expected, np.zeros((49, 1))], axis=-1))
    assert np.allclose(labelled.reshape(-1, 2), truth, atol=1e-9)


def test_pgm_and_colour_png_read_as_grey(sheets, tmp_path):
    from PIL import Image

    image = sheets["straight"]
    Image.fromarray(image).save(tmp_path / "sheet.pgm")
    assert np.array_equal(read_grey(tmp_path / "sheet.pgm"), image)
    Image.fromarray(np.stack([image] * 3, axis=-1)).save(tmp_path / "colour.png")
    assert np.array_equal(read_grey(tmp_path / "colour.png"), image)
    cal = calibrate(tmp_path / "sheet.pgm")
    assert cal.image == str(tmp_path / "sheet.pgm") and cal.rms_mm < 0.2


# --- bad images --------------------------------------------------------------------------

def calibration_error(image) -> str:
    with pytest.raises(CalibrationError) as caught:
        calibrate(image)
    return str(caught.value)


def test_blank_image():
    image = np.full((600, 800), 90, dtype=np.uint8) + np.random.default_rng(1).integers(0, 6, (600, 800), dtype=np.uint8)
    assert calibration_error(image).startswith("blank image (99.9 % of the pixels within 5 grey levels")


def test_saturated_image(sheets):
    image = np.clip(sheets["straight"].astype(int) * 3, 0, 255).astype(np.uint8)  # the grey table clips
    message = calibration_error(image)
    assert message.startswith("saturated image (") and "% of pixels at 255" in message


def test_fewer_circles_covered_or_cut(sheets):
    cam = camera("straight")
    last_column_u = cam.project([0.075, 0, 0])[0]
    covered = sheets["straight"].copy()
    covered[:, int(last_column_u) - 6:int(last_column_u) + 12] = 8  # black tape over the last column
    assert calibration_error(covered).startswith("found 42 circles, need 49:")
    cropped = sheets["straight"][:, :int(last_column_u) + 1]  # the image border cuts the last column
    message = calibration_error(cropped)
    assert message.startswith("found 42 circles, need 49 (7 more bright blobs touching the image border were ignored)")


def test_extra_bright_blobs(sheets):
    cam = camera("straight")
    image = sheets["straight"].copy()
    V, U = np.mgrid[:image.shape[0], :image.shape[1]]
    spots = cam.project(np.array([[0.0125, 0.0125, 0], [-0.0375, 0.0625, 0], [0.0875, -0.09, 0]]))
    for (u, v), radius in zip(spots, (2.5, 2.0, 1.6)):  # between circles and in the margin
        image[(U - u) ** 2 + (V - v) ** 2 <= radius ** 2] = 250
    message = calibration_error(image)
    assert message.startswith("found 52 bright blobs: 3 more than the 49 circles (largest extra at ")
    u, v = spots[0]
    assert f"largest extra at U={u:.1f}, V={v:.1f}" in message


def test_circles_not_in_a_grid():
    points = np.random.default_rng(3).uniform(100, 500, (49, 2))
    with pytest.raises(CalibrationError, match="could not order the 49 circles into a 7 x 7 grid"):
        order_grid(points)


def test_tiny_specks_are_ignored(sheets):
    image = sheets["straight"].copy()
    rng = np.random.default_rng(2)
    image[rng.integers(0, 600, 300), rng.integers(0, 800, 300)] = 255  # hot pixels
    assert len(find_circles(image)) == 49


def test_wrong_file_type_and_missing_file(tmp_path):
    from PIL import Image

    text = tmp_path / "notes.png"
    text.write_text("not an image\n")
    with pytest.raises(ImageError, match=r"notes\.png: not a PNG or PGM image"):
        calibrate(text)
    jpeg = tmp_path / "photo.png"
    Image.new("L", (8, 8)).save(jpeg, format="JPEG")
    with pytest.raises(ImageError, match=r"photo\.png: a JPEG image, not a PNG or PGM image"):
        read_grey(jpeg)
    with pytest.raises(ImageError, match=r"missing\.png: no such file"):
        calibrate(tmp_path / "missing.png")


# --- calibration files -------------------------------------------------------------------

def test_json_round_trip(sheets, tmp_path):
    cal = calibrate(sheets["yaw30_tilted"], name="sheet.png")
    path = cal.save(tmp_path / "calibration.json")
    again = Calibration.from_json(path)
    assert again == cal
    u, v = np.meshgrid(np.arange(0, 800, 50.0), np.arange(0, 600, 50.0))
    assert np.array_equal(np.stack(again.to_world(u, v)), np.stack(cal.to_world(u, v)))
    assert set(json.loads(path.read_text())) == {*PARAMETERS, "rms_mm", "max_mm", "image", "pitch_m"}


@pytest.mark.parametrize("text, message", [
    ('{"N_XU": 1', "not valid JSON (line 1"),
    ("[1, 2]", "expected a JSON object of the calibration fields, got list"),
    ('{"N_XU": 0.0016, "N_XV": 0, "N_X": 0, "N_YU": 0, "N_YV": 0, "N_Y": 0, "D_U": 0}', "missing field 'D_V'"),
    ('{"N_XU": "0.0016", "N_XV": 0, "N_X": 0, "N_YU": 0, "N_YV": 0, "N_Y": 0, "D_U": 0, "D_V": 0}',
     "field 'N_XU' must be a finite number, got '0.0016'"),
    ('{"N_XU": 1, "N_XV": 0, "N_X": 0, "N_YU": 0, "N_YV": 1, "N_Y": 0, "D_U": 0, "D_V": 0, "pitch_m": -1}',
     "field 'pitch_m' must be positive"),
    ('{"N_XU": 1, "N_XV": 0, "N_X": 0, "N_YU": 0, "N_YV": 1, "N_Y": 0, "D_U": 0, "D_V": 0, "N_xu": 1}',
     "unknown field 'N_xu'"),
])
def test_malformed_calibration_file(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(CalibrationError) as caught:
        Calibration.from_json(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(CalibrationError, match="no such calibration file"):
        Calibration.from_json(tmp_path / "none.json")


# --- the command -------------------------------------------------------------------------

def ip3d(*args, cwd):
    return subprocess.run([sys.executable, "-m", "ip3d.cli", "calibrate", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_cli_end_to_end(tmp_path):
    """As a new user without a rig: render the example image, calibrate it, get the JSON and the overlay."""
    made = ip3d("--render-example", "sheet.png", cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    assert read_grey(tmp_path / "sheet.png").shape == (600, 800)
    run = ip3d("sheet.png", "--overlay", "overlay.png", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "residual RMS" in run.stdout and "wrote calibration.json and overlay.png" in run.stdout
    data = json.loads((tmp_path / "calibration.json").read_text())
    assert list(data) == [*PARAMETERS, "rms_mm", "max_mm", "image", "pitch_m"]
    assert data["image"] == "sheet.png" and data["pitch_m"] == 0.025 and data["rms_mm"] < 0.2
    assert all(isinstance(data[name], float) for name in PARAMETERS)
    assert read_grey(tmp_path / "overlay.png").shape[0] > 100
    # a bad image: exit 1 and a one-line error
    write_png(tmp_path / "black.png", np.zeros((600, 800), dtype=np.uint8))
    bad = ip3d("black.png", "--out", "other.json", cwd=tmp_path)
    assert bad.returncode == 1 and bad.stderr.startswith("error: black.png: blank image")
    assert not (tmp_path / "other.json").exists()


def test_an_existing_calibration_is_replaced_only_with_force(tmp_path):
    """The issue's loss: a calibration of a rendered sheet silently replaced the rig camera's."""
    made = ip3d("--render-example", "sheet.png", cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    rigs = tmp_path / "calibration.json"
    rigs.write_text('{"made": "from the rig camera"}\n')
    refused = ip3d("sheet.png", "--overlay", "overlay.png", cwd=tmp_path)
    assert refused.returncode == 2, refused.stderr
    assert refused.stderr == ("error: --out calibration.json: a calibration is there already; give another "
                              "--out FILE, or --force to replace it\n")
    assert rigs.read_text() == '{"made": "from the rig camera"}\n'
    assert not (tmp_path / "overlay.png").exists()  # refused before any work
    replaced = ip3d("sheet.png", "--force", cwd=tmp_path)
    assert replaced.returncode == 0, replaced.stderr
    assert json.loads(rigs.read_text())["image"] == "sheet.png"
