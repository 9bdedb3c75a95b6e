"""``ip3d sweep``: the same Parquet rows on a local cluster and on a real Dask cluster, the
same figures as ``ip3d simulate`` run by run, a killed sweep resumed without losing or
repeating a run, failing runs as rows, and bad sweep files named with their field."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pq = pytest.importorskip("pyarrow.parquet")

from ip3d.cli import main  # noqa: E402
from tests.conftest import ROOT  # noqa: E402

BIN = Path(sys.executable).parent
LQR = ROOT / "cosim" / "scenarios" / "lqr.toml"
# 12 points x 2 controllers = 24 short runs: a 2-D grid, Latin hypercube samples, a run
# that fails (an FMU error at its first step) and one that starts beyond the fall limit
SWEEP = f"""
name = "small"
base = "{LQR}"
controllers = {{ LQR = "LQRLoop", MRAC = "MRACLoop" }}

[set]
duration = 0.3
"setpoint.1.time" = 0.15
"sensor.kind" = "ideal"

[[study]]
name = "tilt_voltage"
trajectories = [5]
[[study.grid]]
name = "tilt_deg"
fields = ["initial.psi_deg", "initial.theta_deg"]
range = {{ start = 2.0, stop = 10.0, num = 3 }}
[[study.grid]]
name = "V_max"
fields = ["parameters.rig.V_max", "parameters.controller.V_max"]
values = [12.0, 24.0]

[[study]]
name = "noise"
samples = 3
seed = 4
method = "latin"
[[study.random]]
field = "sensor.angle_noise_deg"
low = 0.0
high = 0.3
[[study.random]]
field = "parameters.rig.l"
distribution = "normal"
mean = 0.5
std = 0.02

[[study]]
name = "edge"
[[study.grid]]
fields = ["parameters.rig.a_x"]
name = "a_x"
values = [14.0056, 1e300]

[[study]]
name = "start"
[[study.grid]]
field = "initial.psi_deg"
values = [21.0]
"""
VOLATILE = ("wall_s", "worker")  # the only columns allowed to differ between clusters


def ip3d(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ip3d.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def rows_of(path: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in VOLATILE} for row in pq.read_table(path).to_pylist()]


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory, systems) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "small.toml"
    path.write_text(SWEEP)
    return path


class DaskCluster:
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, stopped at the end."""

    def __init__(self, folder: Path):
        self.folder, self.processes = folder, []
        self.scheduler_file = folder / "scheduler.json"

    def _start(self, *args) -> None:
        log = open(self.folder / f"{len(self.processes)}.log", "w")
        self.processes.append(subprocess.Popen([str(BIN / "dask"), *args], stdout=log, stderr=subprocess.STDOUT,
                                               cwd=ROOT, start_new_session=True))

    def __enter__(self) -> str:
        from distributed import Client

        self._start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                    "--scheduler-file", str(self.scheduler_file))
        deadline = time.monotonic() + 120
        while not self.scheduler_file.is_file():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        for name in ("w1", "w2"):
            self._start("worker", "--scheduler-file", str(self.scheduler_file), "--nthreads", "1", "--nworkers", "1",
                        "--no-dashboard", "--name", name)
        with Client(scheduler_file=str(self.scheduler_file), timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        return json.loads(self.scheduler_file.read_text())["address"]

    def __exit__(self, *exc) -> None:
        for process in reversed(self.processes):
            process.terminate()
        for process in self.processes:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_local_cluster_real_cluster_and_simulate_give_the_same_results(sweep_file, tmp_path, fmu_paths):
    local = ip3d("sweep", sweep_file, "--workers", "2", "--out", tmp_path / "local")
    assert local.returncode == 1, local.stderr  # a run failed: said, and the sweep still finished
    assert "24/24 runs" in local.stderr and "Traceback" not in local.stderr
    assert "error: 2 run(s) failed (status 'failed'; the 'reason' column of" in local.stderr
    with DaskCluster(tmp_path) as address:
        remote = ip3d("sweep", sweep_file, "--scheduler", address, "--out", tmp_path / "remote")
    assert remote.returncode == 1, remote.stderr
    assert f"24 runs on 2 worker(s) ({address})" in remote.stderr
    rows = rows_of(tmp_path / "local" / "small.parquet")
    assert len(rows) == 24 and rows == rows_of(tmp_path / "remote" / "small.parquet")
    workers = {row["worker"] for row in pq.read_table(tmp_path / "remote" / "small.parquet").to_pylist()}
    assert workers <= {"w1", "w2"}

    failed = [row for row in rows if row["status"] == "failed"]
    # a pole of 1e300/s: the states become non-finite in the first step (a solver.fixed_step the
    # FMU would refuse is refused before the sweep now: tests/test_last_bad_inputs.py)
    assert [(row["study"], row["a_x"]) for row in failed] == [("edge", 1e300)] * 2
    assert all("rig: fmi2DoStep failed at t = 0 s" in row["reason"] and "non-finite" in row["reason"]
               for row in failed)
    fell = [row for row in rows if row["study"] == "start"]
    assert [(row["status"], row["balanced"], row["time_to_fall_s"]) for row in fell] == [("fell", False, 0.0)] * 2
    grid = [row for row in rows if row["study"] == "tilt_voltage"]
    assert sorted({row["tilt_deg"] for row in grid}) == [2.0, 6.0, 10.0] and all(row["balanced"] for row in grid)
    assert all(row["rms_effort_V"] > 0 and row["status"] == "ok" for row in grid)
    # the chosen run's every signal (10 degrees, 24 V), from which its figures were computed
    import numpy as np

    kept = [row for row in grid if row["trajectory"]]
    assert [(row["index"], row["tilt_deg"], row["V_max"]) for row in kept] == [(5, 10.0, 24.0)] * 2
    for row in kept:
        signals = pq.read_table(tmp_path / "local" / row["trajectory"]).to_pydict()
        assert len(signals["time"]) == 301 and signals["time"][-1] == pytest.approx(0.3)
        tilt = np.abs(np.concatenate([signals["rig.psi"], signals["rig.theta"]]))
        assert float(np.degrees(tilt.max())) == row["peak_tilt_deg"]
    assert not any(row["trajectory"] for row in rows if row["study"] != "tilt_voltage")

    metadata = pq.read_table(tmp_path / "local" / "small.parquet").schema.metadata
    assert metadata[b"ip3d.sweep_file"].decode() == str(sweep_file)
    assert metadata[b"ip3d.sweep_text"].decode() == SWEEP
    assert len(metadata[b"ip3d.git_revision"].decode()) >= 40
    from fmpy import read_model_description

    guids = json.loads(metadata[b"ip3d.fmu_guids"])
    assert guids["LQR"]["rig"] == read_model_description(str(fmu_paths["Rig"])).guid
    assert guids["MRAC"]["controller"] == read_model_description(str(fmu_paths["MRACController"])).guid

    # the same runs one by one through ip3d simulate: the same figures, bit for bit
    exported = ip3d("sweep", sweep_file, "--scenarios", tmp_path / "scenarios")
    assert exported.returncode == 0 and "wrote 24 scenario files" in exported.stdout, exported.stderr
    simulate = ip3d("simulate", *sorted((tmp_path / "scenarios").glob("*.toml")), "--out", tmp_path / "simulate")
    assert simulate.returncode == 1  # the failed and fallen runs
    summary = json.loads((tmp_path / "simulate" / "summary.json").read_text())
    from ip3d.cosim.sweeps.sweep import FIGURES

    for row in rows:
        entry = summary[f"{row['study']}-{row['controller']}-{row['index']}"]
        assert (entry["outcome"], entry["reason"]) == (row["status"], row["reason"])
        for key in FIGURES:
            if key not in ("time_to_fall_s", "rms_effort_V"):
                assert entry.get(key) == row[key], (row["study"], row["controller"], row["index"], key)


# small tasks (a part file every second at most) so that the interruptions land mid-sweep; runs of 3 s
# (about 10 s of work for the whole sweep on a quiet machine, 40 s at load 8) so that the rest of the
# sweep cannot end between the first part file and the signal (with 1 s runs, on a loaded machine, it
# did: all 52 runs ended before the SIGINT arrived)
LONG = SWEEP.replace("duration = 0.3", "duration = 3.0").replace("num = 3 }", "num = 10 }").replace(
    'controllers =', 'runs_per_task = 2\ncontrollers =')


def _start_sweep(path: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ip3d.cli", "sweep", str(path), "--workers", "1", "--out", str(out),
                             "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            start_new_session=True)


def _wait_for(process: subprocess.Popen, condition, what: str, timeout: float = 300.0) -> None:
    """Wait for ``condition`` while ``process`` runs (generous: the machine may be loaded)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if process.poll() is not None:
            _, err = process.communicate()
            pytest.fail(f"the sweep ended (status {process.returncode}) before {what}:\n{err[-2000:]}")
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_interrupted_and_killed_sweeps_resume_without_losing_or_repeating_runs(tmp_path, systems):
    sweep = tmp_path / "long.toml"
    sweep.write_text(LONG.replace('name = "small"', 'name = "long"'))
    out, parts = tmp_path / "out", tmp_path / "out" / "long.parts"
    total = 2 * (10 * 2 + 3 + 2 + 1)

    # Ctrl-C (SIGINT to the whole process group, as a terminal sends it): 130, rows kept, no traceback
    process = _start_sweep(sweep, out)
    _wait_for(process, lambda: parts.is_dir() and any(parts.glob("part-*.parquet")), "a first part file")
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert "Traceback" not in err
    assert f"of {total} runs done, their rows are in {out / 'long.parquet'} (run the same command again" in err
    first = pq.read_table(out / "long.parquet").to_pylist()
    assert 0 < len(first) < total and not parts.exists()

    # killed outright (SIGKILL to the sweep and its workers) once it has written new rows
    process = _start_sweep(sweep, out)
    _wait_for(process, lambda: parts.is_dir() and any(parts.glob("part-*.parquet")), "a part file after the resume")
    os.killpg(process.pid, signal.SIGKILL)
    process.communicate(timeout=60)
    before = {row["key"]: row for path in sorted(parts.glob("part-*.parquet")) for row in pq.read_table(path).to_pylist()}
    before.update({row["key"]: row for row in first})
    assert len(first) < len(before) < total

    process = _start_sweep(sweep, out)
    _, err = process.communicate(timeout=300)
    assert process.returncode == 1, err  # the failing runs of the sweep
    assert f"{len(before)} of {total} runs are in {out / 'long.parquet'} already" in err
    assert f"{total - len(before)} runs on 1 worker(s)" in err
    final = pq.read_table(out / "long.parquet").to_pylist()
    keys = [row["key"] for row in final]
    assert len(keys) == total == len(set(keys))
    # a run finished before the interruptions was not run again: its row (wall time included) is the same
    assert all(before[row["key"]] == row for row in final if row["key"] in before)
    assert not parts.exists()
    again = _start_sweep(sweep, out)
    _, err = again.communicate(timeout=120)
    assert again.returncode == 1 and f"{total} of {total} runs are in" in err and "nothing to run" in err
    assert "error: 2 run(s) failed" in err  # the failed rows of the file, whenever they ran


def _refused(capsys, *argv) -> str:
    code = main(["sweep", *map(str, argv)])
    err = capsys.readouterr().err
    assert code == 2, err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize("edit, message", [
    (("name = \"small\"", "name = \"small\"\nworkers = 2"), r"small.toml: unknown field\(s\) workers"),
    ((", num = 3 }", " }"), r"small.toml \[\[study\]\] #1 'tilt_voltage' \[\[study.grid\]\] #1 range: missing field 'num'"),
    (("field = \"initial.psi_deg\"", "field = \"system\""),
     r"\[\[study\]\] #4 'start' \[\[study.grid\]\] #1: field 'system': 'system' is set by \[controllers\]"),
    (("\"setpoint.1.time\"", "\"setpoint.2.time\""),
     r"small.toml \[set\]: field 'setpoint.2.time': setpoint fields are setpoint.<n>.<field> with n from 1 to the 1"),
    (("method = \"latin\"", "method = \"sobol\""), r"'noise': field 'method' must be \"random\" or \"latin\""),
    (("std = 0.02", "std = -0.02"), r"'noise' \[\[study.random\]\] #2: field 'std' must be > 0, got -0.02"),
    (("values = [12.0, 24.0]", "values = [12.0, 12.0]"), r"'tilt_voltage' \[\[study.grid\]\] #2: field 'values' lists"),
    (("trajectories = [5]", "trajectories = [6]"),
     r"'tilt_voltage': field 'trajectories': run 6 does not exist \(the study has runs 0 to 5\)"),
    (("trajectories = [5]", "trajectories = \"all\""), r"'tilt_voltage': field 'trajectories' must be true"),
])
def test_bad_sweep_files_are_refused_naming_file_and_field(capsys, tmp_path, edit, message):
    import re

    path = tmp_path / "small.toml"
    assert SWEEP.count(edit[0]) == 1
    path.write_text(SWEEP.replace(*edit))
    assert re.search(message, _refused(capsys, path, "--out", tmp_path / "out"))


@pytest.mark.parametrize("edit, message", [
    (("values = [21.0]", "values = [21.0]\n[[study.grid]]\nfield = \"initial.tilt\"\nvalues = [1.0]"),
     r"\[\[study\]\] 'start', controller LQR, run 0 \(initial.psi_deg = 21.0, initial.tilt = 1.0\): .*lqr.toml "
     r"\[initial\]: unknown field\(s\) tilt"),
    (("values = [12.0, 24.0]", "values = [12.0, -24.0]"),
     r"'tilt_voltage', controller LQR, run 1 \(.*parameters.rig.V_max = -24.0.*\): .*\[parameters.rig\]: field "
     r"'V_max': V_max = -24 is below its minimum"),
    (("field = \"initial.psi_deg\"", "field = \"parameters.controller.K[1,1]\""),
     r"'start', controller MRAC, run 0 .*: .*\[parameters.controller\]: field 'K\[1,1\]': controller "
     r"\(MRACController.fmu\): no variable 'K\[1,1\]'"),
])
def test_runs_the_fmus_refuse_are_named_before_any_work(capsys, tmp_path, systems, edit, message):
    import re

    path = tmp_path / "small.toml"
    assert SWEEP.count(edit[0]) == 1
    path.write_text(SWEEP.replace(*edit))
    assert re.search(message, _refused(capsys, path, "--out", tmp_path / "out"))
    assert not (tmp_path / "out" / "small.parquet").exists()


def test_bad_options_are_refused(capsys, tmp_path, sweep_file):
    assert "--workers must be >= 1, got 0" in _refused(capsys, sweep_file, "--workers", "0")
    assert "with --scheduler the cluster has its own workers" in _refused(
        capsys, sweep_file, "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786")
    assert "--scheduler must be an address tcp://HOST:PORT, got '127.0.0.1:8786'" in _refused(
        capsys, sweep_file, "--scheduler", "127.0.0.1:8786")
    (tmp_path / "file").write_text("")
    assert "--out " in _refused(capsys, sweep_file, "--out", tmp_path / "file")


def test_latin_hypercube_samples_each_stratum_once():
    from ip3d.cosim.sweeps.file import _points, Study, RandomAxis

    study = Study("s", random=[RandomAxis("a", ["initial.x"], "uniform", 0.0, 1.0),
                              RandomAxis("b", ["initial.y"], "uniform", -1.0, 1.0)], samples=10, seed=3, method="latin")
    points = _points(study)
    assert sorted(math.floor(p["a"] * 10) for p in points) == list(range(10))
    assert sorted(math.floor((p["b"] + 1) / 2 * 10) for p in points) == list(range(10))
    assert points == _points(study)  # seeded


# ---- the compiled stepping loop ----------------------------------------------------------------------
def _both_masters(scenario):
    """The Python master's and the compiled loop's result of a scenario (an exception is a result)."""
    from ip3d.cosim.master import SimulationError, simulate
    from ip3d.cosim.scenario import build_system
    from ip3d.cosim.stepper import simulate_compiled

    results = []
    for master in (simulate, simulate_compiled):
        system, ssp = build_system(scenario)
        try:
            results.append(master(system, scenario.duration, scenario.step))
        except SimulationError as error:
            results.append(error.result)
        finally:
            ssp.cleanup()
    return results


def _identical(a, b) -> bool:
    import numpy as np

    return (list(a.columns) == list(b.columns) and np.array_equal(a.time, b.time)
            and all(np.array_equal(a.columns[k], b.columns[k], equal_nan=True) for k in a.columns)
            and (a.complete, a.outcome, a.reason) == (b.complete, b.outcome, b.reason))


@pytest.mark.parametrize("name", ["lqr", "mrac"])
@pytest.mark.parametrize("kind, duration", [("ideal", 8.0), ("direct", 8.0), ("vision", 0.5)])
def test_compiled_loop_is_bit_identical_to_the_python_master(systems, name, kind, duration):
    from ip3d.cosim.scenario import SCENARIO_DIR, load_scenario

    scenario = load_scenario(SCENARIO_DIR / f"{name}.toml")
    scenario.sensor.kind, scenario.duration = kind, duration
    python, compiled = _both_masters(scenario)
    assert python.complete and len(python.time) == round(duration / scenario.step) + 1
    assert _identical(python, compiled)


def test_compiled_loop_ends_runs_as_the_python_master_does(systems):
    from ip3d.cosim.scenario import SCENARIO_DIR, load_scenario

    fell = load_scenario(SCENARIO_DIR / "lqr.toml")
    fell.sensor.kind = "ideal"
    fell.parameters.update({"rig": {"V_max": 6.0}, "controller": {"V_max": 6.0}})  # weak drives: the rod falls
    python, compiled = _both_masters(fell)
    assert python.outcome == "fell" and "the rod fell at t = " in python.reason and _identical(python, compiled)
    failed = load_scenario(SCENARIO_DIR / "mrac.toml")
    failed.sensor.kind, failed.duration = "direct", 0.1
    failed.parameters.setdefault("rig", {})["solver.fixed_step"] = 1e-13
    python, compiled = _both_masters(failed)
    assert python.outcome == "failed" and "rig: fmi2DoStep failed at t = 0 s" in python.reason
    assert _identical(python, compiled)


def test_compiled_loop_is_bit_identical_with_every_block_a_scenario_adds(systems):
    from ip3d.cosim.scenario import SCENARIO_DIR, load_scenario

    scenario = load_scenario(SCENARIO_DIR / "lqr.toml")
    scenario.duration = 4.5  # past the setpoint step at 4 s
    sensor = scenario.sensor
    sensor.kind, sensor.camera_latency_s, sensor.seed = "ideal", 0.00813, 3
    sensor.angle_noise_deg, sensor.angle_quantum_deg = 0.05, 0.01
    sensor.position_noise_m, sensor.encoder_quantum_m = 2e-5, 1e-5
    scenario.disturbances = [("Vx", 3.0, 1.0, 0.05), ("Vy", -2.0, 2.0005, 0.1)]
    python, compiled = _both_masters(scenario)
    assert python.complete and _identical(python, compiled)
    assert len(set(python["camera.psi_m"])) > 100 and (python["disturbance_2.y"] != python["controller.Vy"]).any()


def test_the_progress_writes_to_the_stderr_of_the_moment(monkeypatch):
    """Not to the one of the module's import (a second sweep in one process, under pytest's
    capture, wrote to a closed stream: "I/O operation on closed file")."""
    import io

    from ip3d.cosim.sweeps.sweep import SweepProgress

    now = io.StringIO()
    monkeypatch.setattr(sys, "stderr", now)
    assert SweepProgress(3, 0).stream is now
