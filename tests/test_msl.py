"""The MSL subset of `make test` (marker ``msl``; ``make msl`` runs every example): a user's
package built with ``--library`` on MSL 4.0.0, and MSL examples built, run in CS and ME and
compared with the Modelica Association's reference results (ip3d.fmus.msl_check)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from ip3d.fmus import msl_check
from ip3d.cli import main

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


@pytest.mark.parametrize("model", ["Modelica.Mechanics.Rotational.Examples.First",
                                   "Modelica.Thermal.HeatTransfer.Examples.TwoMasses"])
def test_msl_examples_verified_against_the_reference_results(model, tmp_path_factory):
    example, = [e for e in msl_check.examples() if e.model == model]
    outcome = msl_check.check_example(example, tmp_path_factory.mktemp("msl"))
    assert outcome.status == "verified", f"{outcome.stage}: {outcome.reason}"
    assert set(outcome.worst) == {"CS", "ME"}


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
