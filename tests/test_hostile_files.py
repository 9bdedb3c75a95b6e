"""Hostile input to ``ip3d calibrate``, ``ip3d plot-log`` and ``ip3d identify`` (issue 9):
every bad file or option is a one-line error naming the file (and line/column), exit 2
before any work, exit 1 for a run that failed, never a traceback, and no output is left
half written or written over an input.

The commands run in-process through ``ip3d.cli.main``; the logs are small synthetic ones
written with the bridge's own log writer and columns.
"""
from __future__ import annotations

import json
import os
import re
import struct
import zlib

import numpy as np
import pytest

from ip3d.cosim.files import OutputError, atomic_write
from ip3d.cosim.results import units_path
from ip3d.cosim.vision.images import MAX_PIXELS, ImageError
from ip3d.hardware_io.log import LOG_COLUMNS
from ip3d.hardware_io.log import CycleLog
from ip3d.cli import main

A, B = 20.0, 0.5  # the synthetic cart [1/s], [m/(s2.V)]


def run(capsys, *argv):
    """Exit status, stdout and stderr of ``ip3d ARGV``; fails on a traceback."""
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return status, out, err


def single_error(err: str) -> str:
    """The one error line of stderr (no warnings or other lines around it)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


# --- logs ---------------------------------------------------------------------------------

def write_log(path, rows: int = 400, columns=LOG_COLUMNS, change=None, a=A):
    """A bridge log of an x voltage step program on a cart with ``a`` (default A) and B, one
    row per 1 ms cycle; ``change(k, row)`` may alter row k (a dict of the columns) before it
    is written."""
    log = CycleLog(path, columns)
    x = v = voltage = 0.0
    dt = 1e-3
    e = np.exp(-a * dt)
    g = (1 - e) / a
    for k in range(rows):
        if k:  # the cart moves under the voltage of the last interval, which the telemetry reports
            voltage = 3.0 if 50 <= k < 200 else (-2.0 if k >= 200 else 0.0)
            x += v * g + (B / a) * voltage * (dt - g)
            v = e * v + (B / a) * (1 - e) * voltage
        row = dict.fromkeys(LOG_COLUMNS, 0.0)
        row.update(time=k * dt, cycle=k, period=dt, x_m=x, vision_ok=1.0, Vx_cmd=voltage, Vx_applied=voltage,
                   status=1, rig_time=k * dt, rig_seq=k)
        if change:
            change(k, row)
        log.write([row[name] for name in columns])
    log.close()
    return path


def test_a_good_log_is_identified_and_plotted(tmp_path, capsys):
    """The reference for the hostile cases below: the same synthetic log, unharmed."""
    log = write_log(tmp_path / "run.csv")
    status, out, err = run(capsys, "identify", log)
    assert status == 0, err
    assert float(out.split("a_x = ")[1].split()[0]) == pytest.approx(A, rel=1e-3)
    status, out, err = run(capsys, "plot-log", log)
    assert status == 0 and out.strip() == f"wrote {tmp_path / 'run.png'}", err
    assert (tmp_path / "run.png").stat().st_size > 10000


@pytest.mark.parametrize("command", ["identify", "plot-log"])
def test_missing_file_is_named_once(tmp_path, capsys, command):
    status, _, err = run(capsys, command, tmp_path / "nosuch.csv")
    assert status == 2
    assert single_error(err) == f"error: {tmp_path / 'nosuch.csv'}: no such file"


def hostile_logs(tmp_path):
    """(file, (file named, message after 'error: FILE NAMED: ')) of logs (a CSV and its units
    file) that are not usable by either command."""
    good = write_log(tmp_path / "good.csv").read_bytes()
    lines = good.split(b"\n")
    header = lines[0]
    units = dict(LOG_COLUMNS)
    cases = {}

    def make(name, content: bytes, message, units=units, named=None):
        (tmp_path / name).write_bytes(content)
        sidecar = units_path(tmp_path / name)
        if units is not None:
            sidecar.write_bytes(units if isinstance(units, bytes) else json.dumps(units).encode())
        cases[name] = (sidecar if named == "units" else tmp_path / name, message)

    def renamed(old: bytes, new: bytes) -> bytes:
        """The log with a column renamed in its header."""
        cells = header.split(b",")
        return b"\n".join([b",".join(new if cell == old else cell for cell in cells)] + lines[1:])

    make("latin1.csv", renamed(b"time", b"t\xe9mps"), "line 1 is not UTF-8 text (byte 0xe9), not a bridge log")
    make("utf16.csv", good.decode().encode("utf-16"), "line 1 is not UTF-8 text (byte 0xff), not a bridge log")
    make("binary.csv", b"\x89PNG\r\n\x1a\n" + bytes(range(256)), "line 1 is not UTF-8 text (byte 0x89), not a bridge log")
    make("nul.csv", b"\n".join(lines[:3] + [b"\0\0\0\0"] + lines[4:]), "line 4 holds a NUL byte (binary data), not a bridge log")
    make("empty.csv", b"", "empty file, not a bridge log")
    make("blank.csv", b"\n \n", "line 1 is empty: no header, not a bridge log")
    make("header_only.csv", header + b"\n", "no cycles in the log (only its header): nothing for {command}")
    make("torn_header.csv", header[:20], "the header has no line end: no complete line, not a bridge log")
    make("no_time.csv", renamed(b"time", b"clock"), "line 1: no 'time' column in the header, not a bridge log")
    make("no_x.csv", renamed(b"x_m", b"x_mm"), "no column 'x_m' in the header ({command} needs",
         units={("x_mm" if name == "x_m" else name): unit for name, unit in units.items()})
    make("mm.csv", good, "column 'x_m' has [mm], expected [m]", units={**units, "x_m": "mm"}, named="units")
    make("no_unit.csv", good, "column 'x_m' has no unit, expected [m]", units={**units, "x_m": ""}, named="units")
    make("twice.csv", renamed(b"y_m", b"x_m"), "line 1: column 'x_m' appears twice in the header")
    make("no_units_file.csv", good, f"no units file {tmp_path / 'no_units_file.units.json'} beside it", units=None)
    make("units_not_json.csv", good, "line 1: not JSON (", units=b"time: s\n", named="units")
    make("units_list.csv", good, "expected a JSON object of column -> unit, got list", units=b"[]", named="units")
    make("unit_number.csv", good, "the unit of 'x_m' is 1, not a string", units={**units, "x_m": 1}, named="units")
    make("units_short.csv", good, "no unit for the column 'rig_seq' of",
         units={name: unit for name, unit in units.items() if name != "rig_seq"}, named="units")
    make("units_extra.csv", good, "unit for 'z_m', not column of", units={**units, "z_m": "m"}, named="units")
    cells = lines[6].split(b",")
    make("text_cell.csv", b"\n".join(lines[:6] + [b",".join([cells[0], b"five", *cells[2:]])] + lines[7:]),
         "line 7, column 'cycle': 'five' is not a number")
    make("fields.csv", b"\n".join(lines[:8] + [lines[8] + b",7"] + lines[9:]),
         f"line 9 has {len(LOG_COLUMNS) + 1} fields, the header {len(LOG_COLUMNS)}")
    make("gap.csv", b"\n".join(lines[:9] + [b""] + lines[9:]), "line 10 is empty")
    make("quote.csv", b"\n".join(lines[:9] + [b'"0.1,2'] + lines[9:]),
         "line 10 has 1 field, the header 23 (a quoted field runs from there to line")
    make("long_field.csv", b"\n".join(lines[:9] + [b"9" * 200000] + lines[9:]),
         "line 10: field larger than field limit (131072), not a bridge log")
    make("long_line.csv", b"\n".join(lines[:9] + [b"9," * 600000] + lines[9:]),
         "line 10 is longer than 1048576 bytes, not a bridge log")
    return cases


@pytest.mark.parametrize("command", ["identify", "plot-log"])
def test_unusable_logs_are_refused_with_file_and_line(tmp_path, capsys, command):
    (tmp_path / "a_directory.csv").mkdir()
    os.mkfifo(tmp_path / "a_pipe.csv")  # reading it would wait for a writer for ever
    cases = hostile_logs(tmp_path)
    cases["a_directory.csv"] = (tmp_path / "a_directory.csv", "is a directory, not a bridge log")
    cases["a_pipe.csv"] = (tmp_path / "a_pipe.csv", "not a regular file, not a bridge log")
    for name, (named, message) in cases.items():
        status, out, err = run(capsys, command, tmp_path / name)
        line = single_error(err)
        assert status == 2, (name, err)
        assert line.startswith(f"error: {named}: {message.format(command=command)}"), (name, line)
        assert not out and not (tmp_path / name).with_suffix(".png").exists()


def test_log_with_x_all_nan(tmp_path, capsys):
    log = write_log(tmp_path / "no_x.csv", change=lambda k, row: row.update(x_m=np.nan))
    status, _, err = run(capsys, "identify", log)
    assert status == 2 and single_error(err) == f"error: {log}: axis x: no values in column 'x_m'"
    # the plot is drawn and says which trace has no values
    status, out, err = run(capsys, "plot-log", log)
    assert status == 0 and not err and (tmp_path / "no_x.png").exists()


def test_plot_traces_say_what_they_cannot_show():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ip3d.hardware_io.plot import _trace

    figure, axes = plt.subplots()
    t = np.arange(10.0)
    _trace(axes, t, np.full(10, np.nan), 100, "-", "x")
    _trace(axes, t, np.where(t % 3 == 0, 1e308, 0.1), 100, "-", "y")  # 1e310 cm: beyond a float
    _trace(axes, t, np.where(t == 4, np.inf, 0.1), 1, "-", "V")
    _trace(axes, t, np.where(t == 4, np.nan, 0.1), 1, "-", "period")  # a missing value is not hidden
    assert [line.get_label() for line in axes.get_lines()] == [
        "x (no values)", "y (4 values too large to draw)", "V (1 value too large to draw)", "period"]
    plt.close(figure)


def test_plot_log_refuses_a_log_without_times(tmp_path, capsys):
    log = write_log(tmp_path / "no_time.csv", change=lambda k, row: row.update(time=np.nan))
    status, _, err = run(capsys, "plot-log", log)
    assert status == 2 and single_error(err) == f"error: {log}: no values in column 'time': nothing to plot against"


def test_log_without_psi_is_refused_by_plot_log_not_by_identify(tmp_path, capsys):
    columns = {name: unit for name, unit in LOG_COLUMNS.items() if name != "psi_m"}
    log = write_log(tmp_path / "no_psi.csv", columns=columns)
    status, _, err = run(capsys, "plot-log", log)
    assert status == 2 and single_error(err).startswith(f"error: {log}: no column 'psi_m' in the header (plot-log needs")
    status, out, _ = run(capsys, "identify", log)
    assert status == 0 and "a_x = " in out


def test_a_fit_with_a_residual_that_is_not_finite_is_an_error(tmp_path, capsys):
    """x_m = 1e308 in every tenth row: the residual overflows; it used to print the initial
    guess with 'residual inf mm' and exit 0."""
    log = write_log(tmp_path / "huge.csv", change=lambda k, row: row.update(x_m=1e308) if k % 10 == 5 else None)
    status, out, err = run(capsys, "identify", log)
    assert status == 1 and not out
    assert single_error(err) == (f"error: {log}: axis x: the fit did not converge: its residual is not finite "
                                 f"(the largest x_m is 1e+308 m, at line 7)")
    # plot-log draws the rest and says how many values it could not draw
    status, _, err = run(capsys, "plot-log", log)
    assert status == 0 and not err


def test_a_fit_that_is_not_a_cart_is_an_error(tmp_path, capsys):
    """A cart whose speed grows by itself (a = -5 1/s): the fit finds it, and says it is not
    the rig's cart (a bound on a used to stop the fit short of it and print that)."""
    log = write_log(tmp_path / "unstable.csv", a=-5.0)
    status, out, err = run(capsys, "identify", log)
    assert status == 1 and not out
    line = single_error(err)
    assert line.startswith(f"error: {log}: axis x: the fit gives a = -5 1/s (residual ")
    assert line.endswith("mm RMS): a speed that does not decay by itself is not the rig's cart (v' = -a v + b V with a > 0)")


def test_identify_refuses_samples_out_of_time_order(tmp_path, capsys):
    log = write_log(tmp_path / "back.csv", change=lambda k, row: row.update(rig_time=0.1) if k == 300 else None)
    status, _, err = run(capsys, "identify", log)
    assert status == 2
    assert single_error(err) == (f"error: {log}: line 302: rig_time 0.1 s is not after the 0.299 s of line 301: "
                                 "the samples must be in time order")


def test_identify_log_without_steps_or_samples(tmp_path, capsys):
    flat = write_log(tmp_path / "flat.csv", change=lambda k, row: row.update(Vx_applied=0.0))
    status, _, err = run(capsys, "identify", flat)
    assert status == 2 and single_error(err) == (f"error: {flat}: no voltage steps in the log (Vx_applied and "
                                                 "Vy_applied are 0 throughout)")
    short = write_log(tmp_path / "short.csv", rows=60, change=lambda k, row: row.update(x_m=np.nan) if k % 2 else None)
    status, _, err = run(capsys, "identify", short)
    assert status == 2 and single_error(err) == (f"error: {short}: axis x: 30 samples with a finite time, x_m and "
                                                 "Vx_applied, need at least 50")


def test_identify_refuses_bad_sequence_numbers(tmp_path, capsys):
    log = write_log(tmp_path / "seq.csv", change=lambda k, row: row.update(rig_seq=70000.5) if k == 7 else None)
    status, _, err = run(capsys, "identify", log)
    assert status == 2 and single_error(err) == (f"error: {log}: line 9: rig_seq 70000.5 is not a 16-bit sequence "
                                                 "number (an integer 0 to 65535)")
    # -1, the bridge's value before the first telemetry, is not an error
    log = write_log(tmp_path / "start.csv", change=lambda k, row: row.update(rig_seq=-1) if k < 3 else None)
    status, out, err = run(capsys, "identify", log)
    assert status == 0 and "a_x = " in out, err


def test_identify_refuses_a_closed_loop_log_with_losses(tmp_path, capsys):
    """A voltage that changes every cycle with packets lost: every loss is an interval of
    unknown voltage, two more parameters each; the fit would take minutes (25 s for 5000
    rows), so it is refused before fitting."""
    voltages = np.random.default_rng(1).normal(0, 2, 1000).round(2)

    def change(k, row):
        row.update(Vx_applied=float(voltages[k]), rig_seq=k + k // 20)  # a packet lost every 20
    log = write_log(tmp_path / "closed_loop.csv", rows=1000, change=change)
    status, _, err = run(capsys, "identify", log)
    found = re.fullmatch(f"error: {re.escape(str(log))}: axis x: ([0-9]+) intervals of unknown voltage \\(telemetry "
                         "lost while Vx_applied changed\\), more than the 20 a fit takes: identify needs a log of a few "
                         "voltage steps \\(ip3d bridge --voltage-steps\\), not one whose voltage changes every cycle",
                         single_error(err))
    assert status == 2 and found and 40 < int(found[1]) <= 49  # of the 49 losses, those across a change


def test_a_byte_order_mark_is_not_part_of_the_header(tmp_path, capsys):
    log = write_log(tmp_path / "exported.csv")
    log.write_bytes(b"\xef\xbb\xbf" + log.read_bytes())
    status, out, err = run(capsys, "identify", log)
    assert status == 0 and "a_x = " in out, err


def test_torn_last_line_is_dropped_even_when_it_looks_complete(tmp_path, capsys):
    """A crash can cut the last value short ('0.0123' -> '0.01'): a last line without its
    line end is never read."""
    log = write_log(tmp_path / "run.csv")
    with log.open("a") as handle:
        handle.write(",".join(["9"] * len(LOG_COLUMNS)))
    from ip3d.hardware_io.log import read_log

    data = read_log(log)
    assert len(data["time"]) == 400 and data["time"][-1] == pytest.approx(0.399)
    assert data.lines[0] == 2 and data.lines[-1] == 401


def test_plot_log_never_writes_over_its_input_or_into_nowhere(tmp_path, capsys):
    log = write_log(tmp_path / "run.csv")
    before = log.read_bytes()
    status, _, err = run(capsys, "plot-log", log, "--out", log)
    assert status == 2 and single_error(err) == f"error: the plot {log} would overwrite the log itself; give --out"
    assert log.read_bytes() == before
    (tmp_path / "file").write_text("")
    status, _, err = run(capsys, "plot-log", log, "--out", tmp_path / "file" / "run.png")
    assert status == 2
    assert single_error(err) == f"error: --out {tmp_path / 'file' / 'run.png'}: cannot write the plot: {tmp_path / 'file'} is not a directory"
    status, _, err = run(capsys, "plot-log", log, "--out", tmp_path)
    assert status == 2 and single_error(err) == f"error: --out {tmp_path}: is a directory; give a file name for the plot"
    status, _, err = run(capsys, "plot-log", log, "--out", tmp_path / "run.pdf")
    assert status == 2 and single_error(err) == (f"error: --out {tmp_path / 'run.pdf'}: the plot is written as PNG: "
                                                 "give a file name ending with .png")
    assert not (tmp_path / "run.pdf").exists()
    assert not list(tmp_path.glob(".*partial"))


# --- calibrate ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    path = tmp_path_factory.mktemp("sheet") / "sheet.png"
    assert main(["calibrate", "--render-example", str(path)]) == 0
    return path


def uniform_png(path, width, height):
    """A valid greyscale PNG of a uniform image, compressed row by row (a 14000 x 14000 one
    is about 200 kB and never exists in memory)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    compressor = zlib.compressobj(9)
    row = bytes(width + 1)  # filter byte 0, then the pixels
    data = b"".join(compressor.compress(row) for _ in range(height)) + compressor.flush()
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", data) + chunk(b"IEND", b""))
    return path


def test_an_image_too_large_is_refused_from_its_header(tmp_path, capsys):
    image = uniform_png(tmp_path / "huge.png", 14000, 14000)
    assert image.stat().st_size < 1_000_000
    status, _, err = run(capsys, "calibrate", image, "--out", tmp_path / "calibration.json")
    assert status == 2
    assert single_error(err) == (f"error: {image}: 14000 x 14000 pixels (196.0 megapixels), more than the "
                                 f"{MAX_PIXELS / 1e6:g} megapixels an image may have")
    assert not (tmp_path / "calibration.json").exists()


def test_an_image_at_the_limit_is_read(tmp_path):
    from ip3d.cosim.vision.images import read_grey

    width = 8000
    image = uniform_png(tmp_path / "big.png", width, MAX_PIXELS // width)
    assert read_grey(image).shape == (MAX_PIXELS // width, width)
    with pytest.raises(ImageError, match="more than the 40 megapixels"):
        read_grey(uniform_png(tmp_path / "bigger.png", width, MAX_PIXELS // width + 1))


def test_an_unwritable_overlay_is_refused_before_the_calibration_is_written(sheet, tmp_path, capsys):
    calibration = tmp_path / "calibration.json"
    calibration.write_text("the previous calibration\n")
    (tmp_path / "file").write_text("")
    for overlay, reason in ((tmp_path / "file" / "overlay.png", f"{tmp_path / 'file'} is not a directory"),
                            (tmp_path / "nowhere" / "overlay.png", f"directory {tmp_path / 'nowhere'} does not exist")):
        status, out, err = run(capsys, "calibrate", sheet, "--out", calibration, "--overlay", overlay)
        assert status == 2 and not out
        assert single_error(err) == f"error: --overlay {overlay}: cannot write the overlay: {reason}"
        assert calibration.read_text() == "the previous calibration\n"
    status, out, err = run(capsys, "calibrate", sheet, "--out", calibration, "--overlay", tmp_path / "overlay.png")
    assert status == 2 and single_error(err).startswith(f"error: --out {calibration}: a calibration is there already")
    assert calibration.read_text() == "the previous calibration\n"  # not replaced without --force
    status, out, err = run(capsys, "calibrate", sheet, "--out", calibration, "--overlay", tmp_path / "overlay.png",
                           "--force")
    assert status == 0, err
    assert calibration.read_text().startswith("{") and (tmp_path / "overlay.png").stat().st_size > 10000
    assert not list(tmp_path.glob(".*partial"))


def test_calibrate_outputs_that_would_overwrite_or_cannot_be(sheet, tmp_path, capsys):
    before = sheet.read_bytes()
    cases = [(["--out", sheet], f"error: --out {sheet} is the IMAGE itself, which the calibration would overwrite"),
             (["--overlay", sheet, "--out", tmp_path / "c.json"],
              f"error: --overlay {sheet} is the IMAGE itself, which the overlay would overwrite"),
             (["--out", tmp_path / "x.png", "--overlay", tmp_path / "x.png"],
              f"error: --out and --overlay are the same file ({tmp_path / 'x.png'})"),
             (["--out", tmp_path], f"error: --out {tmp_path}: is a directory; give a file name for the calibration"),
             (["--overlay", tmp_path / "x.jpg", "--out", tmp_path / "c.json"],
              f"error: --overlay {tmp_path / 'x.jpg'}: the overlay is written as PNG: give a file name ending with .png"),
             (["--pitch", "nan", "--out", tmp_path / "c.json"],
              "error: --pitch: the circle pitch must be a positive length in metres, got nan"),
             (["--pitch", "-0.025", "--out", tmp_path / "c.json"],
              "error: --pitch: the circle pitch must be a positive length in metres, got -0.025")]
    for options, message in cases:
        status, out, err = run(capsys, "calibrate", sheet, *options)
        assert status == 2 and not out and single_error(err) == message, options
    assert sheet.read_bytes() == before
    assert not (tmp_path / "c.json").exists() and not (tmp_path / "x.png").exists()
    status, _, err = run(capsys, "calibrate", "--render-example", tmp_path / "none" / "sheet.png")
    assert status == 2 and single_error(err) == (f"error: --render-example {tmp_path / 'none' / 'sheet.png'}: cannot write "
                                                 f"the example image: directory {tmp_path / 'none'} does not exist")


def test_calibrate_bad_image_files(tmp_path, capsys):
    (tmp_path / "empty.png").write_bytes(b"")
    (tmp_path / "notes.png").write_text("a calibration sheet\n")
    (tmp_path / "folder.png").mkdir()
    os.mkfifo(tmp_path / "pipe.png")
    uniform_png(tmp_path / "whole.png", 64, 48)
    (tmp_path / "cut.png").write_bytes((tmp_path / "whole.png").read_bytes()[:60])
    (tmp_path / "header.pgm").write_bytes(b"P5\n800 600\n255\n")
    width = height = 14000  # a BMP header of 196 megapixels, which Pillow refuses to open
    (tmp_path / "huge.bmp").write_bytes(b"BM" + struct.pack("<IHHI", 1078 + width * height, 0, 0, 1078)
                                        + struct.pack("<IiiHHIIiiII", 40, width, height, 1, 8, 0, width * height,
                                                      2835, 2835, 256, 0) + bytes(1024))
    cases = {"missing.png": "no such file",
             "empty.png": "not a PNG or PGM image (an empty file)",
             "notes.png": "not a PNG or PGM image (starts with b'a calibration sh')",
             "folder.png": "is a directory, not a PNG or PGM image",
             "pipe.png": "not a regular file, not a PNG or PGM image",
             "cut.png": "unreadable PNG image (",
             "header.pgm": "unreadable PGM image (image file is truncated",
             "huge.bmp": "an image of another format (too large for Pillow to open), not a PNG or PGM image"}
    for name, message in cases.items():
        status, out, err = run(capsys, "calibrate", tmp_path / name, "--out", tmp_path / "c.json")
        assert status == 2 and not out, (name, err)
        assert single_error(err).startswith(f"error: {tmp_path / name}: {message}"), (name, err)
    # a readable image without the sheet: the calibration fails (exit 1), naming the image
    status, _, err = run(capsys, "calibrate", tmp_path / "whole.png", "--out", tmp_path / "c.json")
    assert status == 1 and single_error(err).startswith(f"error: {tmp_path / 'whole.png'}: blank image")
    assert not (tmp_path / "c.json").exists()


def test_atomic_write_keeps_the_previous_file_when_writing_fails(tmp_path):
    target = tmp_path / "calibration.json"
    target.write_text("previous\n")
    with pytest.raises(RuntimeError):
        with atomic_write(target, "calibration") as partial:
            partial.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "previous\n" and not list(tmp_path.glob(".*partial"))
    with pytest.raises(OutputError, match=r"calibration\.json: cannot write the calibration \(No space left on device\)"):
        with atomic_write(target, "calibration") as partial:
            partial.write_text("half")
            raise OSError(28, "No space left on device")
    assert target.read_text() == "previous\n" and not list(tmp_path.glob(".*partial"))
