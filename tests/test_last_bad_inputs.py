"""The last bad inputs of issue 19: each is refused before any work with exit status 2 and a
message naming the option, field or file (or, for the FMU, said and survived)."""
from __future__ import annotations

import re

import pytest

from ip3d.cosim.scenario import rig_travel_limit
from ip3d.cli import main
from tests.test_hostile_cosim import simulate_cli, write

LQR = 'system = "LQRLoop"\nduration = 1\n'


@pytest.mark.parametrize("text, message", [
    # the hang: one fmi2DoStep of 1e-4 s took 6 s; here the default step 1e-3 s
    (LQR + '[parameters.rig]\n"solver.fixed_step" = 1e-11\n',
     r"\[parameters\.rig\]: field 'solver\.fixed_step' = 1e-11 s would take 1e\+08 integrator steps per "
     r"communication step \(0\.001 s\); an FMU takes at most 1000000 per step"),
    (LQR + 'step = 1e-4\n[parameters.controller]\n"solver.fixed_step" = 1e-11\n',
     r"\[parameters\.controller\]: field 'solver\.fixed_step' = 1e-11 s would take 1e\+07 integrator steps"),
    (LQR + '[parameters.rig]\n"solver.fixed_step" = -1e-3\n',
     r"\[parameters\.rig\]: field 'solver\.fixed_step' must be >= 0 \(0: the adaptive integrator\), got -0\.001"),
    # the 300-digit cart offset
    (LQR + '[[setpoint]]\ntime = 0.5\nx_ref = 1e300\n',
     r"\[\[setpoint\]\] #1: field 'x_ref' = 1e\+300 m is beyond the rig's travel \(\|x_ref\| < 0\.3 m, "
     r"Plant\.RigWithEndStops\.travel_limit\)"),
    (LQR + '[[setpoint]]\ntime = 0.5\ny_ref = -0.3\n', r"\[\[setpoint\]\] #1: field 'y_ref' = -0\.3 m is beyond the rig's travel"),
    (LQR + '[initial]\nx = 2\n', r"\[initial\]: field 'x' = 2 m is beyond the rig's travel"),
])
def test_scenarios_that_would_hang_or_leave_the_rig_are_refused(capsys, tmp_path, text, message):
    status, out, err, _ = simulate_cli(capsys, tmp_path, write(tmp_path, text))
    assert status == 2
    assert re.search(r"^error: .*s\.toml " + message, err, re.M), err
    assert "Building FMUs" not in out + err  # nothing was done


def test_the_travel_is_the_models():
    from ip3d.paths import PACKAGE_DIR

    text = (PACKAGE_DIR / "Plant" / "RigWithEndStops.mo").read_text()
    assert "parameter Units.Position travel_limit = 0.3 " in text and rig_travel_limit() == 0.3


# ---- sweeps: the run count before the grid is made, --out before the runs ------------

def _sweep(tmp_path, *edits):
    from tests.test_sweep import SWEEP

    text = SWEEP
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / "small.toml"
    path.write_text(text)
    return path


def _sweep_refused(capsys, *argv) -> str:
    code = main(["sweep", *map(str, argv)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and "Building FMUs" not in err, err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize("edits, message", [
    ([("num = 3 }", "num = 1000000000 }")],
     r"^error: .*small\.toml \[\[study\]\] #1 'tilt_voltage' \[\[study\.grid\]\] #1 range: num = 1000000000 runs "
     r"exceed the limit of 100000 runs \(--max-runs raises it\)$"),
    ([("num = 3 }", "num = 40000 }"), ("values = [12.0, 24.0]", "range = { start = 6.0, stop = 24.0, num = 40000 }")],
     r"^error: .*small\.toml: 3200000012 runs \(1600000000 \+ 3 \+ 2 \+ 1 per controller, 2 controllers\) exceed the "
     r"limit of 100000 runs \(--max-runs raises it\)$"),
    ([("samples = 3", "samples = 1000000000")],
     r"^error: .*small\.toml: 2000000018 runs \(6 \+ 1000000000 \+ 2 \+ 1 per controller, 2 controllers\) exceed"),
])
def test_a_sweep_of_too_many_runs_is_refused_before_its_grid_is_made(capsys, tmp_path, edits, message):
    assert re.search(message, _sweep_refused(capsys, _sweep(tmp_path, *edits), "--out", tmp_path / "out"))


def test_max_runs_raises_the_limit(capsys, tmp_path):
    from ip3d.cosim.sweeps.file import load_sweep

    path = _sweep(tmp_path)
    assert "24 runs (6 + 3 + 2 + 1 per controller, 2 controllers) exceed the limit of 23 runs" in _sweep_refused(
        capsys, path, "--max-runs", "23", "--out", tmp_path / "out")
    assert "--max-runs must be >= 1, got 0" in _sweep_refused(capsys, path, "--max-runs", "0")
    assert len(load_sweep(path, max_runs=24).studies) == 4  # at the limit: taken


@pytest.mark.parametrize("name, message", [
    ("small.parquet", "small.parquet exists and is not a file"),
    ("small.parts", "small.parts exists and is not a folder"),
])
def test_a_sweep_whose_out_cannot_take_its_results_is_refused_before_the_runs(capsys, tmp_path, name, message):
    out = tmp_path / "out"
    out.mkdir()
    if name.endswith(".parquet"):
        (out / name).mkdir()
    else:
        (out / name).write_text("")
    last = _sweep_refused(capsys, _sweep(tmp_path), "--out", out)
    assert last.startswith(f"error: --out {out}: {out / name}") and message in last and "move it away" in last, last


# ---- ip3d design --config -------------------------------------------------------------

@pytest.mark.parametrize("content, message", [
    (b'[lqr]\nR = ["a", 0.0038]\n',
     r"lqr\.R must be a list of finite numbers \(a diagonal\) or a square list of such lists \(a matrix\), got \['a', 0\.0038\]"),
    (b'[mrac]\ngamma = "big"\n', r"mrac\.gamma must be a finite number, got 'big'"),
    (b'[mrac]\nwn = true\n', r"mrac\.wn must be a finite number, got True"),
    (b'[lqr]\nQ = [[1, 2], [3]]\n', r"lqr\.Q must be a list of finite numbers"),
    (b'[lqr]\nQ = [30, 0, 1000, 0, nan, 0, 1000, 0]\n', r"lqr\.Q must be a list of finite numbers"),
    (b'# \xff\xfe weights\n[lqr]\nR = [1, 1]\n', r"not a UTF-8 text file \(byte 0xff at offset 2\); TOML is UTF-8"),
])
def test_design_config_of_bad_types_is_refused_before_any_work(capsys, tmp_path, content, message):
    config = tmp_path / "weights.toml"
    config.write_bytes(content)
    code = main(["design", "--config", str(config)])
    captured = capsys.readouterr()
    assert code == 2 and "Traceback" not in captured.err and "this is a bug" not in captured.err
    assert re.search(rf"^error: {re.escape(str(config))}: " + message, captured.err, re.M), captured.err
    assert "Building FMUs" not in captured.out + captured.err


def test_design_with_extreme_weights_says_why_without_numpy_warnings(tmp_path, fmu_paths):
    import subprocess
    import sys

    from tests.conftest import ROOT

    config = tmp_path / "weights.toml"
    config.write_text("[lqr]\nQ = [1e300, 1, 1, 1, 1, 1, 1, 1]\n")
    completed = subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--config", str(config)], cwd=ROOT,
                               capture_output=True, text=True, timeout=300)
    assert completed.returncode == 1 and "error: lqr: no stabilizing Riccati solution" in completed.stderr
    assert "Warning" not in completed.stderr and "ps = ps.astype" not in completed.stderr, completed.stderr


# ---- ip3d build: --out and --class before compiling --------------------------------------

@pytest.fixture()
def package(tmp_path):
    """A package P with a model M (its file with the within clause)."""
    folder = tmp_path / "P"
    folder.mkdir()
    (folder / "package.mo").write_text("package P\nend P;\n")
    (folder / "package.order").write_text("M\n")
    (folder / "M.mo").write_text("within P;\nmodel M\n  Real x(start = 1);\nequation\n  der(x) = -x;\nend M;\n")
    return folder


def _build_refused(capsys, *argv) -> str:
    code = main(["build", *map(str, argv)])
    captured = capsys.readouterr()
    assert code == 2 and "Traceback" not in captured.err and "Building FMUs" not in captured.err, captured.err
    return captured.err.strip().splitlines()[-1]


def test_build_out_that_is_a_file_is_refused_before_compiling(capsys, tmp_path, package):
    for argv in (["--package", package, "--class", "P.M", "--out", "/etc/passwd"], ["Rig", "--out", "/etc/passwd"]):
        assert _build_refused(capsys, *argv) == "error: --out /etc/passwd: exists and is not a folder"
    blocked = tmp_path / "file"
    blocked.write_text("")
    assert _build_refused(capsys, "--package", package, "--class", "P.M", "--out", blocked / "fmus") == \
        f"error: --out {blocked / 'fmus'}: {blocked} is not a folder"


def test_build_of_a_class_file_without_its_within_clause_names_the_file(capsys, package):
    (package / "M.mo").write_text("// a model\nmodel M\n  Real x(start = 1);\nequation\n  der(x) = -x;\nend M;\n")
    assert _build_refused(capsys, "--package", package, "--class", "P.M", "--out", package.parent / "out") == \
        f"error: {package / 'M.mo'}:1: no 'within P;' clause: a class file in a package's folder starts with it " \
        "(--class P.M)"
    (package / "M.mo").write_text("within Q;\nmodel M\nend M;\n")
    assert "'within Q;' but the file is in P (--class P.M)" in _build_refused(
        capsys, "--package", package, "--class", "P.M")


def test_build_of_a_package_is_refused_naming_it(capsys, package):
    assert _build_refused(capsys, "--package", package, "--class", "P", "--out", package.parent / "out") == \
        f"error: --class P names a package ({package / 'package.mo'}), not a model: give one of its classes, " \
        "e.g. --class P.<Model>"


# ---- ip3d calibrate --camera on a video that is not one --------------------------------

def _video(path, frames: int = 30):
    import cv2
    import numpy as np

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120), False)
    for k in range(frames):
        writer.write((np.random.default_rng(k).random((120, 160)) * 255).astype(np.uint8))
    writer.release()
    return path


def _calibrate(tmp_path, video):
    import subprocess
    import sys

    from tests.conftest import ROOT

    return subprocess.run([sys.executable, "-m", "ip3d.cli", "calibrate", "--camera", str(video), "--out",
                           str(tmp_path / "calibration.json")], cwd=ROOT, capture_output=True, text=True,
                          errors="replace", timeout=120)  # OpenCV's own lines held raw bytes of the file


def test_calibrate_on_a_corrupt_video_is_refused_without_opencvs_noise(tmp_path):
    import os

    for name in ("corrupt.avi", "corrupt.mp4"):
        video = tmp_path / name
        video.write_bytes(os.urandom(5000))
        completed = _calibrate(tmp_path, video)
        assert completed.returncode == 2, completed.stderr
        assert completed.stderr == (f"error: --camera {video}: not a video OpenCV can read (corrupt, or a format or "
                                    "codec it lacks)\n")  # one line: no "moov atom not found", no device guess
        assert not (tmp_path / "calibration.json").exists()


def test_calibrate_on_a_truncated_video_says_so_at_its_end(tmp_path):
    data = _video(tmp_path / "whole.avi").read_bytes()
    video = tmp_path / "truncated.avi"
    video.write_bytes(data[:len(data) // 10])  # 3 of its 30 frames
    completed = _calibrate(tmp_path, video)
    assert completed.returncode == 1
    assert completed.stderr.strip().splitlines()[-1] == (
        f"error: --camera {video}: the video ended after 3 frames, 8 needed (--frames; truncated?)")
    assert "overread" not in completed.stderr and not (tmp_path / "calibration.json").exists()
    head = tmp_path / "head.avi"
    head.write_bytes(data[:200])  # not even one frame
    completed = _calibrate(tmp_path, head)
    assert completed.returncode == 2, completed.stderr
    # one line: not OpenCV's "Unexpected element. Expected: LIST. Got: ..." before it
    assert completed.stderr == f"error: --camera {head}: not a video OpenCV can read (corrupt, or a format or codec " \
        "it lacks)\n"
