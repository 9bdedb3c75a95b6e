"""The MSL subset of `make test` (marker ``msl``; ``make msl`` runs every example): a user's
package built with ``--library`` on MSL 4.0.0, and MSL examples built, run in CS and ME and
compared with the Modelica Association's reference results (ip3d.fmus.msl_check).

Plant.RigWithDCDrives (the Rig with MSL DC machines, gears, racks and cart masses on its
axes) is here too, so that one test worker parses MSL once for all of them: its
voltage-to-velocity response matches the identified first-order cart of Rig within 1 % over
the drive's range, and scenarios and sweeps run on it (``rig = "RigWithDCDrives"``)."""
from __future__ import annotations


import numpy as np
import pandas as pd
import pytest
from fmpy import read_model_description, simulate_fmu

from ip3d.fmus import msl_check
from ip3d.cli import main
from ip3d.fmus.build import build_fmus
from ip3d.fmus.libraries import library_roots

pytestmark = [pytest.mark.msl,
              pytest.mark.skipif(not (msl_check.MSL_DIR / "Modelica" / "package.mo").is_file(),
                                 reason=f"MSL 4.0.0 not at {msl_check.MSL_DIR} (set IP3D_MSL)")]

@pytest.fixture(autouse=True)
def patient_front_end(monkeypatch):
    """The first class of a session parses MSL: minutes on a loaded machine (not a build's limit)."""
    from ip3d.fmus import frontend

    monkeypatch.setattr(frontend, "FRONTEND_TIMEOUT", 1800.0)


RC_FROM_MSL = """within;
package UsesMSL
  model RC "A capacitor charged through a resistor, from MSL's components"
    Modelica.Electrical.Analog.Sources.ConstantVoltage source(V = 10);
    Modelica.Electrical.Analog.Basic.Resistor resistor(R = 100);
    Modelica.Electrical.Analog.Basic.Capacitor capacitor(C = 1e-3, v(start = 0, fixed = true));
    Modelica.Electrical.Analog.Basic.Ground ground;
  equation
    connect(source.p, resistor.p);
    connect(resistor.n, capacitor.p);
    connect(capacitor.n, source.n);
    connect(source.n, ground.p);
    annotation(experiment(StopTime = 0.5));
  end RC;
end UsesMSL;
"""


def test_a_users_package_builds_with_msl_as_a_library(tmp_path, capsys):
    package = tmp_path / "UsesMSL"
    package.mkdir()
    (package / "package.mo").write_text(RC_FROM_MSL)
    code = main(["build", "--package", str(package), "--class", "UsesMSL.RC", "--library", str(msl_check.MSL_DIR),
                 "--out", str(tmp_path / "out")])
    assert code == 0, capsys.readouterr().err
    for fmi_type in ("CoSimulation", "ModelExchange"):
        result = simulate_fmu(str(tmp_path / "out" / "RC.fmu"), fmi_type=fmi_type, stop_time=0.5,
                              output_interval=0.01, relative_tolerance=1e-10, output=["capacitor.v"])
        exact = 10 * (1 - np.exp(-result["time"] / 0.1))
        assert np.max(np.abs(result["capacitor.v"] - exact)) < 1e-5


TABLES_FROM_MSL = """within;
package UsesTables
  model Tables "MSL's table sources with their tables in the model (constant segments)"
    Modelica.Blocks.Sources.BooleanTable b(table = {0.5, 1.5, 2.25}) "false, true from 0.5, false from 1.5, true from 2.25";
    Modelica.Blocks.Sources.IntegerTable k(table = [0, 1; 1, 3; 1, 5; 2, 7]) "1, 5 from 1 (the last of two rows at 1), 7 from 2";
    Modelica.Blocks.Sources.CombiTimeTable c(table = [0, 2; 1, 4],
      smoothness = Modelica.Blocks.Types.Smoothness.ConstantSegments,
      extrapolation = Modelica.Blocks.Types.Extrapolation.HoldLastPoint, startTime = 0.25, offset = {10})
      "10 (the offset) before 0.25, then the table shifted by the start time: 12 from 0.25, 14 from 1.25";
    Real x(start = 0, fixed = true) "Integral of c.y[1] + k.y";
  equation
    der(x) = c.y[1] + k.y;
    annotation(experiment(StopTime = 3));
  end Tables;
  model Linear "A table with linear segments (CombiTimeTable's default): refused"
    Modelica.Blocks.Sources.CombiTimeTable c(table = [0, 2; 1, 4]);
  end Linear;
end UsesTables;
"""


def test_table_sources_with_constant_segments_change_at_their_time_points(tmp_path, capsys):
    """CombiTimeTable's external table object, evaluated by the back end (fmus/tables.py):
    the values by hand, each change a time event (exact in CS and ME), x their integral."""
    package = tmp_path / "UsesTables"
    package.mkdir()
    (package / "package.mo").write_text(TABLES_FROM_MSL)
    code = main(["build", "--package", str(package), "--class", "UsesTables.Tables", "--library",
                 str(msl_check.MSL_DIR), "--out", str(tmp_path / "out")])
    assert code == 0, capsys.readouterr().err
    for fmi_type in ("CoSimulation", "ModelExchange"):
        result = simulate_fmu(str(tmp_path / "out" / "Tables.fmu"), fmi_type=fmi_type, stop_time=3.0,
                              output_interval=0.05, relative_tolerance=1e-10, output=["b.y", "k.y", "c.y[1]", "x"])
        t = result["time"]
        away = np.min(np.abs(t[:, None] - np.array([0.25, 0.5, 1, 1.25, 1.5, 2, 2.25])), axis=1) > 1e-9
        b = ((t >= 0.5) & (t < 1.5)) | (t >= 2.25)
        k = np.where(t < 1, 1, np.where(t < 2, 5, 7))
        c = np.where(t < 0.25, 10, np.where(t < 1.25, 12, 14))
        assert (result["b.y"][away] == b[away]).all() and (result["k.y"][away] == k[away]).all()
        assert (result["c.y[1]"][away] == c[away]).all()
        knots = [0, 0.25, 1, 1.25, 2, 3]
        rates = [11, 13, 17, 19, 21]
        exact = sum(rate * np.clip(t - a, 0, b_ - a) for rate, a, b_ in zip(rates, knots, knots[1:]))
        assert np.abs(result["x"] - exact).max() < 1e-8
    code = main(["build", "--package", str(package), "--class", "UsesTables.Linear", "--library",
                 str(msl_check.MSL_DIR), "--out", str(tmp_path / "out")])
    error = capsys.readouterr().err
    assert code == 1 and "has smoothness Modelica.Blocks.Types.Smoothness.LinearSegments" in error, error
    assert "Modelica/Blocks/Sources.mo:1617" in error, error


@pytest.mark.parametrize("model", ["Modelica.Mechanics.Rotational.Examples.First",
                                   "Modelica.Thermal.HeatTransfer.Examples.TwoMasses"])
def test_msl_examples_verified_against_the_reference_results(model, tmp_path_factory):
    example, = [e for e in msl_check.examples() if e.model == model]
    outcome = msl_check.check_example(example, tmp_path_factory.mktemp("msl"))
    assert outcome.status == "verified", f"{outcome.stage}: {outcome.reason}"
    assert set(outcome.worst) == {"CS", "ME"}


def test_msl_refusals_name_their_construct_and_their_stage(tmp_path_factory):
    """CombiTimeTable with linear segments (its external object's C functions interpolate) is
    refused naming the table and its smoothness; rumoca 0.10.2's Resolve refuses MassWithStopAndFriction (it extends a class
    nested in itself) and the check says it is rumoca's refusal, not the back end's."""
    outcomes = {}
    for model in ("Modelica.Mechanics.Translational.Examples.Vehicle",
                  "Modelica.Mechanics.Translational.Examples.Friction"):
        example, = [e for e in msl_check.examples() if e.model == model]
        outcomes[model.rsplit(".", 1)[-1]] = msl_check.check_example(example, tmp_path_factory.mktemp("msl"))
    vehicle, friction = outcomes["Vehicle"], outcomes["Friction"]
    assert (vehicle.status, vehicle.stage) == ("refused", "back end")
    assert "the table timeTableTorqueInclination.tableID has smoothness Modelica.Blocks.Types.Smoothness." \
        "LinearSegments: only ConstantSegments is supported" in vehicle.reason
    assert vehicle.where.endswith("Sources.mo:1617:15"), vehicle.where
    assert (friction.status, friction.stage) == ("refused", "rumoca")
    assert "from a lexically nested class is not allowed" in friction.reason


def test_the_tube_catches_a_result_off_by_more_than_its_band():
    t = np.linspace(0, 1, 501)
    reference = np.sin(2 * np.pi * t)
    assert msl_check.inside_tube(t, reference, t, reference, 1.0) == 0.0
    # half-height 0.002 * range = 0.004; a shift of 0.003 stays inside, 0.006 does not
    assert msl_check.inside_tube(t, reference, t, reference + 0.003, 1.0) == 0.0
    assert msl_check.inside_tube(t, reference, t, reference + 0.006, 1.0) > 0.0
    # a late step inside the tube's half-width in time (0.002 s) is inside; one 0.01 s late is not
    step = (t >= 0.5).astype(float)
    assert msl_check.inside_tube(t, step, t, (t >= 0.502).astype(float), 1.0) == 0.0
    assert msl_check.inside_tube(t, step, t, (t >= 0.51).astype(float), 1.0) > 0.0
    assert msl_check.inside_tube(t, reference, t, np.where(t > 0.9, np.nan, reference), 1.0) == float("inf")


# ---- Plant.RigWithDCDrives -----------------------------------------------------------------

@pytest.fixture(scope="module")
def patient_front_end_for_the_module():
    """The first class of a session parses MSL: minutes on a loaded machine."""
    from ip3d.fmus import frontend

    saved, frontend.FRONTEND_TIMEOUT = frontend.FRONTEND_TIMEOUT, 1800.0
    yield
    frontend.FRONTEND_TIMEOUT = saved


@pytest.fixture(scope="module")
def drives_fmu(patient_front_end_for_the_module):
    """The catalog's RigWithDCDrives, built on demand into build/fmus (as a scenario's
    ``rig = "RigWithDCDrives"`` builds it)."""
    (result,) = build_fmus(["RigWithDCDrives"], echo=lambda *_: None,
                           libraries=library_roots([msl_check.MSL_DIR], environ={}))
    return result.path


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("volts", [1.0, 12.0, 24.0, -24.0])
def test_velocity_response_matches_the_identified_cart(drives_fmu, fmi_type, volts):
    inputs = np.array([(0.0, volts, volts)], dtype=[("time", float), ("Vx", float), ("Vy", float)])
    result = simulate_fmu(str(drives_fmu), fmi_type=fmi_type, stop_time=0.5, output_interval=0.001,
                          relative_tolerance=1e-8, input=inputs, output=["x_dot", "y_dot", "x", "psi"],
                          start_values={"psi_0": 0.0, "theta_0": 0.0})
    t = result["time"]
    # the identified cart of Rig (Plant.Cart): x'' = -a x' + b V, a and b the FMU's own defaults
    starts = {v.name: float(v.start) for v in read_model_description(str(drives_fmu)).modelVariables
              if v.name in ("a_x", "b_x", "a_y", "b_y")}
    for name, a, b in (("x_dot", starts["a_x"], starts["b_x"]), ("y_dot", starts["a_y"], starts["b_y"])):
        first_order = b * volts / a * (1 - np.exp(-a * t))
        error = np.max(np.abs(result[name] - first_order)) / abs(b * volts / a)
        assert error < 0.01, f"{name}: {100 * error:.2f} % of the final velocity"


SCENARIO = """
label = "{label}"
system = "LQRLoop"
{rig}
duration = 3.0
[initial]
psi_deg = 3.0
theta_deg = 3.0
x = 0.05
y = 0.05
[sensor]
kind = "ideal"
"""


def test_a_scenario_runs_on_the_dc_drives_and_agrees_with_the_rig(drives_fmu, fmu_paths, tmp_path, capsys,
                                                                     monkeypatch):
    """``rig = "RigWithDCDrives"`` in a scenario, as docs/cosim.md shows it: ``ip3d simulate``
    builds the rig on demand with MSL from MODELICAPATH and runs the system with it."""
    monkeypatch.setenv("MODELICAPATH", str(msl_check.MSL_DIR))
    drives, rig = tmp_path / "drives.toml", tmp_path / "rig.toml"
    drives.write_text(SCENARIO.format(label="DC drives", rig='rig = "RigWithDCDrives"'))
    rig.write_text(SCENARIO.format(label="Rig", rig=""))
    code = main(["simulate", str(drives), str(rig), "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 0, err
    a, b = pd.read_csv(tmp_path / "out" / "drives.csv"), pd.read_csv(tmp_path / "out" / "rig.csv")
    assert len(a) == len(b) > 2900
    # the drives match the first-order cart within 1 %: the closed loops agree to about 1e-4
    # (measured 9e-5 rad, 5e-5 m), and differ (the run used the drives, not the system's Rig)
    difference = {name: float(np.abs(a[name] - b[name]).max()) for name in ("rig.psi", "rig.theta", "rig.x", "rig.y")}
    assert all(1e-7 < d < 5e-4 for d in difference.values()), difference


def test_a_sweep_runs_on_the_dc_drives(drives_fmu, fmu_paths, tmp_path, capsys, monkeypatch):
    """``[set] rig = "RigWithDCDrives"`` in a sweep file: every run on the drives; a study
    that varies the rig is refused (one rig per sweep)."""
    import pyarrow.parquet as pq

    from tests.test_sweep import SWEEP

    monkeypatch.setenv("MODELICAPATH", str(msl_check.MSL_DIR))
    text = SWEEP.replace('"sensor.kind" = "ideal"', '"sensor.kind" = "ideal"\nrig = "RigWithDCDrives"')
    text = text[:text.index("[[study]]\nname = \"noise\"")]
    path = tmp_path / "drives.toml"
    path.write_text(text)
    code = main(["sweep", str(path), "--workers", "1", "--out", str(tmp_path / "out"), "--no-plots"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rows = pq.read_table(tmp_path / "out" / "small.parquet").to_pylist()
    assert len(rows) == 12 and all(row["status"] == "ok" or row["status"] == "fell" for row in rows), rows
    assert {row["status"] for row in rows} >= {"ok"}

    varied = tmp_path / "varied.toml"
    varied.write_text(text.replace('name = "V_max"\nfields = ["parameters.rig.V_max", "parameters.controller.V_max"]',
                                   'name = "V_max"\nfields = ["parameters.rig.V_max", "rig"]'))
    code = main(["sweep", str(varied), "--out", str(tmp_path / "out2")])
    err = capsys.readouterr().err
    assert code == 2 and "field 'rig' is one for the whole sweep" in err, err


# ---- the check's own bounds (last in this file: the timeout ends the front end's workers) ----

def test_resume_keeps_the_outcomes_of_an_earlier_run(tmp_path, capsys):
    from dataclasses import asdict

    model = "Modelica.Mechanics.Rotational.Examples.FirstGrounded"  # the only example the pattern matches
    (example,) = [e for e in msl_check.examples() if e.model == model]
    kept = msl_check.Outcome(model, example.sublibrary, "verified")
    (tmp_path / "outcomes.json").write_text(__import__("json").dumps([asdict(kept)]))
    code = msl_check.main([model, "--resume", "--out", str(tmp_path), "--report", str(tmp_path / "msl.md")])
    err = capsys.readouterr().err
    assert code == 0 and "1 examples (1 kept from" in err, err
    assert f"| {model.removeprefix('Modelica.')} | verified |" in (tmp_path / "msl.md").read_text()


def test_a_build_beyond_the_time_limit_is_refused_and_named(tmp_path, monkeypatch):
    import time

    from ip3d.fmus import build

    def slow_build(*args, **kwargs):  # a build that would take a minute (the front end's loops once did)
        time.sleep(60)

    monkeypatch.setattr(msl_check, "BUILD_TIMEOUT", 0.2)
    monkeypatch.setattr(msl_check, "_LIBRARY_PARSED", True)
    monkeypatch.setattr(build, "build_class", slow_build)
    (example,) = [e for e in msl_check.examples() if e.model == "Modelica.Mechanics.Rotational.Examples.First"]
    started = time.monotonic()
    outcome = msl_check.check_example(example, tmp_path)
    assert time.monotonic() - started < 30
    assert (outcome.status, outcome.stage) == ("refused", "back end")
    assert outcome.reason.startswith("the build took more than 0 s"), outcome.reason


def test_the_library_parse_is_not_counted_in_the_first_build(tmp_path, monkeypatch):
    """rumoca parses MSL on its first load (over 150 s on a loaded machine): the check has it
    parsed before the first example's clock starts, so a quick build is not refused as slow."""
    import time

    from ip3d.fmus import build, frontend

    parsed = []

    def slow_first_parse(package_dir, model, **kwargs):
        time.sleep(1.0)
        parsed.append(model)

    def quick_build(*args, **kwargs):
        raise build.BuildError("a quick refusal")

    monkeypatch.setattr(msl_check, "BUILD_TIMEOUT", 0.5)
    monkeypatch.setattr(msl_check, "_LIBRARY_PARSED", False)
    monkeypatch.setattr(frontend, "flatten", slow_first_parse)
    monkeypatch.setattr(build, "build_class", quick_build)
    (example,) = [e for e in msl_check.examples() if e.model == "Modelica.Mechanics.Rotational.Examples.First"]
    first = msl_check.check_example(example, tmp_path)
    second = msl_check.check_example(example, tmp_path)
    assert parsed == [msl_check.WARM_UP_CLASS]  # once per process
    assert first.reason == second.reason == "a quick refusal", first.reason


def test_a_build_timeout_that_is_not_positive_is_refused(capsys):
    assert msl_check.main(["--build-timeout", "0"]) == 2
    assert "error: --build-timeout must be > 0 s, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_a_failed_run_is_named_by_what_the_fmu_said(tmp_path, fmi_type):
    """A run that fails is refused with the FMU's own error message (the construct, the file and
    line), not only FMPy's "fmi2DoStep failed with status 3"."""
    from pathlib import Path

    from ip3d.fmus.build import build_class

    features = Path(__file__).parent / "modelica" / "Features"
    fmu = build_class("Features.Guarded", features, tmp_path).path
    run = msl_check._run_one({"fmu": str(fmu), "fmi_type": fmi_type, "start": 0.0, "stop": 2.0, "interval": 0.1,
                              "tolerance": 1e-6, "signals": ["h"]})
    assert "the tank ran dry" in run["error"] and "Guarded.mo:7" in run["error"], run


def test_the_report_names_a_sub_library_below_the_target(tmp_path):
    """The target holds per sub-library: one below 90 % of what rumoca flattens is named."""
    outcomes = [msl_check.Outcome(f"Modelica.Mechanics.Rotational.Examples.E{k}", "Modelica.Mechanics.Rotational",
                                  "verified" if k < 5 else "refused", "" if k < 5 else "CS run", "" if k < 5 else "x")
                for k in range(6)]
    report = tmp_path / "msl.md"
    msl_check.write_report(outcomes, report, 60.0, 2)
    below = report.read_text().split("below 90 %: ")[1].split("; wrong")[0]
    assert "Mechanics.Rotational (5 of 6, 83 %)" in below, below  # (the others: no outcome here, 0 %)
    outcomes[5] = msl_check.Outcome(outcomes[5].model, outcomes[5].sublibrary, "verified")
    msl_check.write_report(outcomes, report, 60.0, 2)
    below = report.read_text().split("below 90 %: ")[1].split("; wrong")[0]
    assert "Rotational" not in below and "Electrical.Analog (0 of 44, 0 %)" in below, below
