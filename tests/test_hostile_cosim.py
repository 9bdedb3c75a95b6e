"""Hostile input to ``ip3d simulate`` (issue 9): refused with the file and field named
(exit 2), runs that fall or lose tracking end with that outcome (exit 1), Ctrl-C keeps
the results (exit 130), nothing is left in the temporary folder, no traceback."""
from __future__ import annotations

import json
import math
import re
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ip3d.cosim.blocks import Block, PulseDisturbance, SetpointSchedule
from ip3d.cosim.master import MAX_RECORD_BYTES, SINK_ROWS, Connection, RecordTooLarge, SimulationInterrupted, System, \
    simulate
from ip3d.cosim.results import CsvStream
from ip3d.cli import main

SHORT = 'system = "LQRLoop"\nduration = 0.3\n[sensor]\nkind = "ideal"\n'
DRIVES = "[parameters.rig]\nV_max = 24.0\n[parameters.controller]\nV_max = 24.0\n"


@pytest.fixture()
def private_tmp(tmp_path, monkeypatch):
    """The process's temporary folder, private to the test: what a run leaves there is seen."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def simulate_cli(capsys, tmp_path, *scenarios: Path, out: Path | None = None):
    """``ip3d simulate SCENARIO... --out`` in-process: (exit status, stdout, stderr, out dir)."""
    out = out or tmp_path / "results"
    status = main(["simulate", *map(str, scenarios), "--out", str(out)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return status, captured.out, captured.err, out


def write(tmp_path, text: str, name: str = "s") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def strict_json(path: Path) -> dict:
    def refuse(constant):
        raise AssertionError(f"{path} holds {constant}, which is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


def csv_rows(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


# ---- refused before any work (exit 2) ----

@pytest.mark.parametrize("text, message", [
    ('system = "LQRLoop"\nduration = inf\n', r"s\.toml: field 'duration' must be a finite number, got inf"),
    ('system = "LQRLoop"\nduration = nan\n', r"s\.toml: field 'duration' must be a finite number, got nan"),
    ('system = "LQRLoop"\nduration = 1' + "0" * 400 + "\n", r"s\.toml: field 'duration' = 10+ is too large"),
    ('system = "LQRLoop"\nduration = 1\n[initial]\npsi_deg = nan\n',
     r"s\.toml \[initial\]: field 'psi_deg' must be a finite number, got nan"),
    ('system = "LQRLoop"\nduration = 1\ninitial = 5\n', r"s\.toml: field 'initial' must be a table"),
    ('system = "LQRLoop"\nduration = 1\nsetpoint = 5\n', r"s\.toml: field 'setpoint' must be an array of tables"),
    ('system = "LQRLoop"\nduration = 1\nsetpoint = [1, 2]\n', r"s\.toml: field 'setpoint' must be an array of tables"),
    ('system = "LQRLoop"\nduration = 1\ndisturbance = "Vx"\n', r"field 'disturbance' must be an array of tables"),
    ('system = "LQRLoop"\nduration = 1\nparameters = 5\n', r"s\.toml: field 'parameters' must be a table"),
    ('system = "LQRLoop"\nduration = 1\n[parameters]\nrig = 5\n', r"\[parameters\.rig\]: must be a table"),
    ('system = "LQRLoop"\nduration = 1\nsensor = "vision"\n',
     r"s\.toml: field 'sensor' must be a table \(\[sensor\] kind = "),
    ('system = "LQRLoop"\nduration = 1\n[sensor]\nseed = -1\n', r"\[sensor\]: field 'seed' must be >= 0, got -1"),
    ('system = "LQRLoop"\nduration = 1\n[sensor]\nseed = 1.5\n', r"\[sensor\]: field 'seed' must be a whole number"),
    ('system = "LQRLoop"\nduration = 1\nlabel = 5\n', r"s\.toml: field 'label' must be a non-empty string"),
    ('system = "LQRLoop"\nduration = 1\n[limits]\nfall_deg = 0\n', r"\[limits\]: field 'fall_deg' must be > 0"),
    ('system = "LQRLoop"\nduration = 1\n[limits]\nlost_fraction = 2\n',
     r"\[limits\]: field 'lost_fraction' must be <= 1"),
    ('system = "LQRLoop"\nduration = 1\n[limits]\nfall = 3\n', r"\[limits\]: unknown field\(s\) fall"),
])
def test_malformed_scenarios_are_refused_before_building(capsys, tmp_path, text, message):
    status, out, err, _ = simulate_cli(capsys, tmp_path, write(tmp_path, text))
    assert status == 2
    assert re.search(r"^error: .*" + message, err), err
    assert "Building FMUs" not in out + err  # nothing was done


def test_a_missing_scenario_file_is_refused_before_building(capsys, tmp_path):
    status, out, err, _ = simulate_cli(capsys, tmp_path, tmp_path / "nosuch.toml")
    assert status == 2
    assert "error: " in err and "nosuch.toml: No such file or directory" in err
    assert "Building FMUs" not in out + err


def test_two_scenarios_with_one_label_are_refused(capsys, tmp_path):
    text = 'label = "same"\n' + SHORT
    status, out, err, _ = simulate_cli(capsys, tmp_path, write(tmp_path, text, "a"), write(tmp_path, text, "b"))
    assert status == 2
    assert "a.toml and" in err and "b.toml have the same label 'same'" in err
    assert "Building FMUs" not in out + err


def test_an_output_path_that_is_a_file_is_refused(capsys, tmp_path):
    (tmp_path / "file").write_text("")
    status, out, err, _ = simulate_cli(capsys, tmp_path, write(tmp_path, SHORT), out=tmp_path / "file")
    assert status == 2
    assert f"error: --out {tmp_path / 'file'}: exists and is not a folder" in err


@pytest.mark.parametrize("text, message", [
    (SHORT + "[parameters.nosuch]\nV_max = 3\n",
     r"s\.toml \[parameters\.nosuch\]: system LQRLoop has no component 'nosuch' \(its components: controller, rig\)"),
    (SHORT + "[parameters.rig]\nV_max = -1\n",
     r"s\.toml \[parameters\.rig\]: field 'V_max': V_max = -1 is below its minimum 0 \(Rig\.fmu, modelDescription\.xml\)"),
    (SHORT + "[parameters.rig]\n\"cart.V_max\" = 3\n",
     r"\[parameters\.rig\]: field 'cart\.V_max': Rig\.fmu declares it calculatedParameter"),
    (SHORT.replace("0.3", "1e6"),
     r"s\.toml: fields 'duration' and 'step': 1e\+06 s at a step of 0\.001 s is 1e\+09 communication points x "
     r"\d+ signals = \d+ GiB of results in memory, more than the limit of 1 GiB"),
    (SHORT.replace("0.3", str(10 ** 300)), r"s\.toml: fields 'duration' and 'step': 1e\+300 s"),
])
def test_scenarios_are_checked_against_their_system_before_running(capsys, tmp_path, systems, private_tmp, text,
                                                                   message):
    status, out, err, results = simulate_cli(capsys, tmp_path, write(tmp_path, text))
    assert status == 2
    assert re.search(r"^error: .*" + message, err, re.M), err
    assert "Open loop" not in out and not results.joinpath("open_loop.csv").exists()
    assert list(private_tmp.iterdir()) == []  # the extracted .ssp is gone


def _repacked(tmp_path, systems, name, change):
    """A copy of LQRLoop.ssp with its members changed by ``change(members) -> members``."""
    with zipfile.ZipFile(systems["LQRLoop"]) as archive:
        members = {n: archive.read(n) for n in archive.namelist()}
    path = tmp_path / f"{name}.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for member, data in change(members).items():
            archive.writestr(member, data)
    return path


def _corrupt(path: Path, member: str) -> Path:
    """Flip bytes inside the compressed data of ``member`` (its CRC then fails)."""
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(member)
    raw = bytearray(path.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 1000
    raw[start:start + 64] = bytes(b ^ 0xFF for b in raw[start:start + 64])
    path.write_bytes(bytes(raw))
    return path


SSD = "SystemStructure.ssd"


@pytest.mark.parametrize("name, change, message", [
    ("corrupt", None, r"corrupt\.ssp: member resources/Rig\.fmu cannot be read \(Bad CRC-32"),
    ("notfmu", lambda m: {**m, "resources/Rig.fmu": b"not an FMU"},
     r"notfmu\.ssp: rig \(Rig\.fmu\): not a readable FMU \(BadZipFile"),
    ("emptyzip", lambda m: {**m, "resources/Rig.fmu": _zip_of({"a.txt": b"x"})},
     r"emptyzip\.ssp: rig \(Rig\.fmu\): not a readable FMU \(KeyError: .*modelDescription\.xml"),
    ("latin1", lambda m: {**m, SSD: m[SSD].decode().replace("LQRLoop", "LQRLoop\u00e9", 1).encode("latin-1")},
     r"latin1\.ssp:SystemStructure\.ssd: not UTF-8 text \(byte 0xe9 at offset \d+\)"),
    ("stop", lambda m: {**m, SSD: re.sub(r'stopTime="[^"]*"', 'stopTime="five"', m[SSD].decode()).encode()},
     r"stop\.ssp:SystemStructure\.ssd:\d+: not a valid SSP 1\.0 system structure: .*DefaultExperiment', "
         r"attribute 'stopTime': 'five' is not a valid value of the atomic type 'xs:double'"),
    ("nanparam", lambda m: {**m, SSD: _first_parameter_value(m[SSD], "nan")},
     r"nanparam\.ssp:SystemStructure\.ssd: component \w+, parameter \S+: value 'nan' is not finite"),
    ("escape", lambda m: {**m, SSD: m[SSD].replace(b'source="resources/Rig.fmu"', b'source="../../Rig.fmu"')},
     r"escape\.ssp:SystemStructure\.ssd: component rig: source '\.\./\.\./Rig\.fmu' is not a relative path inside"),
])
def test_broken_ssp_archives_are_named(capsys, tmp_path, systems, private_tmp, name, change, message):
    path = _repacked(tmp_path, systems, name, change or (lambda m: m))
    if name == "corrupt":
        _corrupt(path, "resources/Rig.fmu")
    status, out, err, _ = simulate_cli(capsys, tmp_path, write(tmp_path, SHORT.replace('"LQRLoop"', f'"{path}"')))
    assert status == 2
    assert re.search(r"^error: .*s\.toml: field 'system': .*" + message, err, re.M), err
    assert "Open loop" not in out
    assert list(private_tmp.iterdir()) == []


def _zip_of(members: dict) -> bytes:
    import io

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for member, data in members.items():
            archive.writestr(member, data)
    return buffer.getvalue()


def _first_parameter_value(ssd: bytes, value: str) -> bytes:
    text = ssd.decode()
    assert '<ssv:Real value="' in text
    return re.sub(r'<ssv:Real value="[^"]*"', f'<ssv:Real value="{value}"', text, count=1).encode()


# ---- runs that end early: fell, lost tracking, a failing FMU, Ctrl-C ----

@pytest.mark.parametrize("psi, theta, limits, fell_by", [(40.0, 20.0, "", 0.0), (15.0, 10.0, "", 0.6),
                                                         (2.0, 0.0, "[limits]\nfall_deg = 2.1\n", 1.2)])
def test_a_rod_that_falls_is_reported_as_fell(capsys, tmp_path, systems, private_tmp, psi, theta, limits, fell_by):
    text = (SHORT.replace("0.3", "2.0") + limits + f"[initial]\npsi_deg = {psi}\ntheta_deg = {theta}\n"
            + "[[setpoint]]\ntime = 1.0\nx_ref = 0.05\n")
    status, out, err, results = simulate_cli(capsys, tmp_path, write(tmp_path, text))
    limit = 2.1 if limits else 20.0
    assert status == 1
    assert re.search(rf"s: fell: the rod fell at t = [\d.]+ s: \|(psi|theta)\| = [\d.]+ deg(, \|theta\| = [\d.]+ deg)?, beyond the fall limit "
                     rf"of {limit:g} deg \(\[limits\] fall_deg\) \(results up to t = [\d.]+ s kept in .*s\.csv\)", err), err
    assert "error: scenario(s) not successful: s (fell)" in err
    assert re.search(r"outcome\s+fell", out)
    entry = strict_json(results / "summary.json")["s"]
    assert entry["outcome"] == "fell" and 0.0 <= entry["simulated_s"] <= fell_by
    rows = csv_rows(results / "s.csv")
    assert rows[-1, 0] == pytest.approx(entry["simulated_s"])
    header = (results / "s.csv").read_text().splitlines()[0].split(",")
    tilt = np.degrees(np.abs(rows[:, [header.index("rig.psi"), header.index("rig.theta")]]))
    assert tilt.max(axis=1)[-1] > limit and np.all(tilt.max(axis=1)[:-1] <= limit)  # stopped at the crossing
    assert entry["peak_tilt_deg"] == pytest.approx(tilt.max(), rel=1e-6)
    assert list(private_tmp.iterdir()) == []


def test_summary_json_holds_null_not_nan(capsys, tmp_path, systems):
    text = SHORT.replace("0.3", "2.0") + "[initial]\npsi_deg = 15.0\ntheta_deg = 10.0\n"
    simulate_cli(capsys, tmp_path, write(tmp_path, text))
    entry = strict_json(tmp_path / "results" / "summary.json")["s"]
    assert entry["settling_time_tilt_s"] is None  # NaN (not settled) before
    assert "NaN" not in (tmp_path / "results" / "summary.json").read_text()


# the sphere just beyond the image's top border (its centre 6 px outside): the camera tilted
# 13.9 deg towards -y brings the border inside the rig's travel (a setpoint beyond it is refused)
VISION_EDGE = ('system = "LQRLoop"\nduration = 0.5\n[initial]\ny = 0.204\n[[setpoint]]\ntime = 0.0\n'
               'y_ref = 0.204\n[sensor]\nkind = "vision"\ncamera_tilt_deg = 13.9\n' + DRIVES)


def test_lost_tracking_beyond_the_timeout_stops_the_run(capsys, tmp_path, systems):
    # the sphere at the image border: the detector loses it for stretches
    status, out, err, results = simulate_cli(capsys, tmp_path, write(tmp_path, VISION_EDGE))
    assert status == 1
    assert re.search(r"s: lost tracking: lost tracking at t = [\d.]+ s: no sphere found for [\d.]+ ms \(the newest good "
                     r"frame was exposed at t = [\d.]+ s\), longer than the timeout of 60 ms \(\[limits\] "
                     r"lost_tracking_s\)", err), err
    assert "error: scenario(s) not successful: s (lost tracking)" in err
    entry = strict_json(results / "summary.json")["s"]
    assert entry["outcome"] == "lost tracking" and entry["simulated_s"] < 0.5
    assert csv_rows(results / "s.csv")[-1, 0] == pytest.approx(entry["simulated_s"])


def test_too_many_lost_frames_fail_the_run(capsys, tmp_path, systems):
    text = VISION_EDGE + "[limits]\nlost_tracking_s = 1.0\n"
    status, out, err, results = simulate_cli(capsys, tmp_path, write(tmp_path, text))
    assert status == 1
    entry = strict_json(results / "summary.json")["s"]
    assert entry["outcome"] == "lost tracking" and entry["simulated_s"] == pytest.approx(0.5)
    assert entry["vision_lost_fraction"] > 0.05
    assert re.search(r"s: lost tracking: no usable camera frame for [\d.]+% of the run, more than the limit of 5\.0% "
                     r"\(\[limits\] lost_fraction\)", err), err
    assert re.search(r"vision: frames lost\s+[\d.]+%", out) and re.search(r"outcome\s+lost tracking", out)
    # allowed by the scenario: the same run is a success
    status, out, err, results = simulate_cli(capsys, tmp_path, write(tmp_path, text + "lost_fraction = 0.9\n"))
    assert status == 0, err
    assert strict_json(results / "summary.json")["s"]["outcome"] == "ok"


def test_a_sphere_never_seen_stops_at_the_first_frame(capsys, tmp_path, systems):
    text = VISION_EDGE.replace("0.204", "0.27")  # its centre 51 px outside: never in the frame
    status, out, err, results = simulate_cli(capsys, tmp_path, write(tmp_path, text))
    assert status == 1
    assert ("s: lost tracking: lost tracking at t = 0.000 s: no sphere found in the first frame (exposed at "
            "t = 0.000 s) ([limits] lost_tracking_s) (no results: it ended before the first communication point)") in err
    assert not (results / "s.csv").exists()  # no header-only file
    assert strict_json(results / "summary.json")["s"]["outcome"] == "lost tracking"


def test_an_fmu_failing_at_start_says_its_message_and_leaves_nothing(capsys, tmp_path, systems, private_tmp):
    def broken_binary(members):
        with zipfile.ZipFile(__import__("io").BytesIO(members["resources/Rig.fmu"])) as fmu:
            inner = {n: fmu.read(n) for n in fmu.namelist()}
        binary = next(n for n in inner if n.startswith("binaries/") and n.endswith(".so"))
        return {**members, "resources/Rig.fmu": _zip_of({**inner, binary: b"not a shared library"})}

    path = _repacked(tmp_path, systems, "badso", broken_binary)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "s.csv").write_text("an older run\n")
    status, out, err, results = simulate_cli(capsys, tmp_path, write(tmp_path, SHORT.replace('"LQRLoop"', f'"{path}"')))
    assert status == 1
    assert re.search(r"s: failed: rig: load failed at t = 0 s: .*(invalid ELF|not a shared library|file too short).*"
                     r"\(no results: it ended before the first communication point\)", err), err
    assert "error: scenario(s) not successful: s (failed)" in err
    assert not (results / "s.csv").exists()  # neither a header-only file nor the older run posing as this one
    entry = strict_json(results / "summary.json")["s"]
    assert entry["outcome"] == "failed" and entry["csv"] is None and "load failed" in entry["reason"]
    assert list(private_tmp.iterdir()) == []  # the FMU's and the archive's folders are removed


def test_ctrl_c_keeps_the_run_so_far_and_exits_130(capsys, tmp_path, systems, private_tmp, monkeypatch):
    from ip3d.cosim import master

    original = master._Progress.update

    def interrupted_at(self, t):  # as a Ctrl-C arrives while the loop runs: seen between its stretches of rows
        if t >= 0.25:
            raise KeyboardInterrupt
        return original(self, t)

    monkeypatch.setattr(master._Progress, "update", interrupted_at)
    first, second = write(tmp_path, SHORT.replace("0.3", "2.0"), "first"), write(tmp_path, SHORT, "second")
    status, out, err, results = simulate_cli(capsys, tmp_path, first, second)
    assert status == 130
    assert (f"interrupted: {first} at t = 0.999 s; its results up to then are in {results / 'first.csv'}; "
            f"summary in {results / 'summary.json'}; not run: second") in err
    rows = csv_rows(results / "first.csv")
    assert len(rows) == SINK_ROWS and rows[-1, 0] == pytest.approx(0.999)
    summary = strict_json(results / "summary.json")
    assert summary["first"]["outcome"] == "interrupted" and summary["first"]["simulated_s"] == pytest.approx(0.999)
    assert summary["second"]["outcome"] == "not run"
    assert not (results / "second.csv").exists()
    assert list(private_tmp.iterdir()) == []


# ---- the master ----

class _Interrupter(Block):
    """Raises KeyboardInterrupt at ``at`` [s], after checking what the sink has on disk."""

    def __init__(self, at: float, stream: CsvStream):
        self.name, self.at, self.stream = "interrupter", at, stream
        self.inputs, self.outputs, self.units, self.feedthrough = [], ["y"], {}, {"y": set()}
        self.rows_on_disk = None

    def set_inputs(self, t, inputs):
        pass

    def get_outputs(self, t):
        if t >= self.at:
            self.rows_on_disk = len(self.stream.path.read_text().splitlines()) - 1
            raise KeyboardInterrupt
        return {"y": t}


def test_the_master_streams_rows_and_keeps_them_on_ctrl_c(tmp_path):
    stream = CsvStream(tmp_path / "run.csv")
    interrupter = _Interrupter(1.5, stream)
    system = System({"interrupter": interrupter, "pulse": PulseDisturbance("pulse", 1.0, 0.0, 10.0)},
                    [Connection("interrupter", "y", "pulse", "u")])
    with pytest.raises(SimulationInterrupted) as caught:
        simulate(system, 10.0, 1e-3, sink=stream)
    stream.close()
    assert interrupter.rows_on_disk == SINK_ROWS  # on disk while the run went on
    partial = caught.value.result
    assert partial.outcome == "interrupted" and not partial.complete
    assert partial.time[-1] == pytest.approx(1.499) and len(partial.time) == 1500
    rows = csv_rows(stream.path)
    np.testing.assert_allclose(rows[:, 0], partial.time)
    np.testing.assert_allclose(rows[:, 2], partial["pulse.y"], rtol=1e-8)


def test_the_master_refuses_a_record_beyond_its_memory_limit():
    system = System({"pulse": PulseDisturbance("pulse", 1.0, 0.0, 1.0)})
    duration = 1e-3 * (MAX_RECORD_BYTES / 8 + 10)  # one signal: just over the limit
    with pytest.raises(RecordTooLarge, match=r"more than the limit of 1 GiB"):
        simulate(system, duration, 1e-3)
    with pytest.raises(ValueError, match="finite"):
        simulate(system, math.inf, 1e-3)
