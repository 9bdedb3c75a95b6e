"""Index reduction (fmus/index_reduction.py: Pantelides and dummy derivatives): high-index
DAEs that connect() makes, built and run in Co-Simulation and Model Exchange against exact
solutions; stateSelect and fixed starts of the states made algebraic (a redundant one checked
against the others at the initialization); and the refusals (dynamic state selection, a
structurally singular model that no differentiation mends)."""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from scipy.linalg import expm

from ip3d.fmus.build import BuildError, build_class
from tests.conftest import one_model_package, recording_callbacks

FEATURES = Path(__file__).parent / "modelica" / "Features"
BOTH = ["CoSimulation", "ModelExchange"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("index")

    @functools.cache
    def fmu(name: str) -> Path:
        return build_class(f"Features.{name}", FEATURES, out).path

    return fmu


def variant(root: Path, model: str, replacements: dict[str, str]) -> Path:
    """A package ``Variant`` holding Features.<model> with its text replaced as given."""
    directory = root / "Variant"
    directory.mkdir()
    (directory / "package.mo").write_text("package Variant\nend Variant;\n")
    text = (FEATURES / f"{model}.mo").read_text().replace("within Features;", "within Variant;")
    for old, new in replacements.items():
        assert old in text, old
        text = text.replace(old, new)
    (directory / f"{model}.mo").write_text(text)
    return directory


def states_of(path) -> set[str]:
    description = read_model_description(str(path))
    return {v.name[4:-1] for v in description.modelVariables if v.name.startswith("der(")}


# ---- capacitor loops: c1 across an ideal sine source; c4 parallel to c2 and c3 in series --------

A, W, R, C1, C2, C3, C4 = 2.0, 3.0, 2.0, 0.5, 0.2, 0.6, 0.15


@pytest.mark.parametrize("fmi_type", BOTH)
def test_capacitor_loops_against_the_exact_solution(built, fmi_type):
    path = built("CapacitorLoop")
    assert states_of(path) == {"c2.v", "c4.v"}  # c1.v is the source's voltage, c3.v = c4.v - c2.v
    result = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=3, output_interval=0.01, relative_tolerance=1e-10,
                          output=["c1.v", "c2.v", "c3.v", "c4.v", "c1.i", "c3.i", "source.i"])
    t = result["time"]
    tau = R * (C4 + C2 * C3 / (C2 + C3))  # (C4 + the series C2, C3) v' = (A sin(W t) - v) / R, v(0) = 0
    v = A / (1 + (W * tau) ** 2) * (np.sin(W * t) - W * tau * np.cos(W * t) + W * tau * np.exp(-t / tau))
    dv = (A * np.sin(W * t) - v) / tau
    tolerance = 1e-10 if fmi_type == "CoSimulation" else 1e-7
    assert np.max(np.abs(result["c4.v"] - v)) < tolerance
    assert np.max(np.abs(result["c2.v"] - C3 / (C2 + C3) * v)) < tolerance  # one charge on the series pair
    assert np.max(np.abs(result["c3.v"] - C2 / (C2 + C3) * v)) < tolerance
    assert np.max(np.abs(result["c1.v"] - A * np.sin(W * t))) < 1e-12
    # the derivative of the source's voltage, exact: i = C1 A W cos(W t)
    assert np.max(np.abs(result["c1.i"] - C1 * A * W * np.cos(W * t))) < 1e-12
    assert np.max(np.abs(result["c3.i"] - C2 * C3 / (C2 + C3) * dv)) < tolerance
    assert np.max(np.abs(result["source.i"] + C1 * A * W * np.cos(W * t) + (A * np.sin(W * t) - v) / R)) < tolerance


def test_a_redundant_fixed_start_is_checked_against_the_other_initial_conditions(tmp_path):
    # c2, c3 and c4 all fixed = true (start 0): c2.v + c3.v = c4.v makes one of them algebraic
    # and its fixed start redundant; it agrees with the others here, so the model runs (as
    # tools do: a redundant consistent initial condition is dropped), and a start of a kept
    # state set apart makes it inconsistent: fmi2Error at the initialization, naming it
    package = variant(tmp_path, "CapacitorLoop", {"Capacitor c3(C = 0.6);": "Capacitor c3(C = 0.6, v(fixed = true));"})
    path = build_class("Variant.CapacitorLoop", package, tmp_path / "out").path
    kept = states_of(path)
    demoted = {"c2.v", "c3.v", "c4.v"} - kept
    assert len(kept) == 2 and len(demoted) == 1, kept
    result = simulate_fmu(str(path), stop_time=3, output_interval=0.01, relative_tolerance=1e-10, output=["c4.v"])
    t = result["time"]
    tau = R * (C4 + C2 * C3 / (C2 + C3))
    v = A / (1 + (W * tau) ** 2) * (np.sin(W * t) - W * tau * np.cos(W * t) + W * tau * np.exp(-t / tau))
    assert np.max(np.abs(result["c4.v"] - v)) < 1e-10

    description = read_model_description(str(path))
    reference = {v.name: v.valueReference for v in description.modelVariables}
    messages = []
    callbacks = recording_callbacks(messages)
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="inconsistent")
    fmu.instantiate(callbacks=callbacks)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([reference[sorted(kept)[0]]], [1.0])
        with pytest.raises(Exception):
            fmu.exitInitializationMode()
        (name,) = demoted
        assert any("the initial conditions are inconsistent" in text and f"{name} = 0" in text
                   for _, text in messages), messages
    finally:
        fmu.freeInstance()


# ---- three masses joined by an ideal pulley (index 3) -----------------------------------------

M1, M2, M3, K1, K2, K3, F = 1.0, 2.0, 0.5, 3.0, 1.0, 5.0, 2.0


def pulley_exact(t, x0):
    """s1, s2, v1, v2 of the pulley masses in the coordinates (s1, s2), s3 = (s1 + s2) / 2."""
    mass = np.diag([M1, M2]) + M3 / 4 * np.ones((2, 2))
    stiffness = np.diag([K1, K2]) + K3 / 4 * np.ones((2, 2))
    inverse = np.linalg.inv(mass)
    system = np.zeros((5, 5))
    system[:2, 2:4] = np.eye(2)
    system[2:4, :2] = -inverse @ stiffness
    system[2:4, 4] = inverse @ [F, 0.0]
    states = np.array([(expm(system * ti) @ np.append(x0, 1.0))[:4] for ti in t])
    acceleration = (inverse @ (-stiffness @ states[:, :2].T + np.array([[F], [0.0]]))).T
    return states, acceleration


@pytest.mark.parametrize("fmi_type", BOTH)
def test_masses_joined_by_a_pulley_against_the_exact_solution(built, fmi_type):
    path = built("PulleyMasses")
    assert states_of(path) == {"m1.s", "m1.v", "m2.s", "m2.v"}
    result = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=5, output_interval=0.05, relative_tolerance=1e-10,
                          output=["m1.s", "m2.s", "m3.s", "m3.v", "pulley.a.f"])
    x, acceleration = pulley_exact(result["time"], [0.1, -0.2, 0.0, 0.0])
    tolerance = 1e-9 if fmi_type == "CoSimulation" else 1e-6
    assert np.max(np.abs(result["m1.s"] - x[:, 0])) < tolerance
    assert np.max(np.abs(result["m2.s"] - x[:, 1])) < tolerance
    assert np.max(np.abs(result["m3.s"] - (x[:, 0] + x[:, 1]) / 2)) < tolerance
    assert np.max(np.abs(result["m3.v"] - (x[:, 2] + x[:, 3]) / 2)) < tolerance
    tension = -K2 * x[:, 1] - M2 * acceleration[:, 1]  # mass 2: M2 s2'' = -K2 s2 - T
    assert np.max(np.abs(result["pulley.a.f"] - tension)) < tolerance


@pytest.mark.parametrize("fmi_type", BOTH)
def test_state_select_avoid_demotes_a_fixed_state_whose_start_becomes_an_initial_equation(tmp_path, fmi_type):
    package = variant(tmp_path, "PulleyMasses", {
        "Mass m1(m = 1, s(start = 0.1, fixed = true), v(fixed = true));":
            "Mass m1(m = 1, s(start = 0.1, fixed = true, stateSelect = StateSelect.avoid), v(fixed = true));",
        "Mass m3(m = 0.5);": "Mass m3(m = 0.5, s(start = 3));"})
    path = build_class("Variant.PulleyMasses", package, tmp_path / "out").path
    assert states_of(path) == {"m2.s", "m3.s", "m1.v", "m2.v"}  # m1.s avoided: m3.s is the state
    result = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=5, output_interval=0.05, relative_tolerance=1e-10,
                          output=["m1.s", "m2.s", "m3.s"])
    x, _ = pulley_exact(result["time"], [0.1, -0.2, 0.0, 0.0])  # m1.s(0) = 0.1 through the initialization
    tolerance = 1e-9 if fmi_type == "CoSimulation" else 1e-6
    assert result["m3.s"][0] == pytest.approx(-0.05, abs=1e-10)  # solved, not its start 3
    assert np.max(np.abs(result["m1.s"] - x[:, 0])) < tolerance
    assert np.max(np.abs(result["m3.s"] - (x[:, 0] + x[:, 1]) / 2)) < tolerance


# ---- a coefficient computed from parameters (MSL's R_actual = R*(1 + alpha*(T - T_ref))) ------

RH, ALPHA, TH, TREF, AH, WH = 2.0, 0.01, 350.0, 300.0, 3.0, 2.0


@pytest.mark.parametrize("fmi_type", BOTH)
def test_a_resistance_computed_from_parameters_is_constant_in_the_differentiated_constraint(built, fmi_type):
    # der(i) of v = R_actual*i: R_actual is an algebraic variable of parameters alone, so its
    # derivative is 0 and the dummy derivative der(i) has a coefficient constant in time
    # (before, der(R_actual)*i made the choice "vary in time" and the model was refused)
    path = built("HeatedResistorRate")
    assert states_of(path) == {"q"}  # i is algebraic: its value from v = R_actual*i
    result = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=3, output_interval=0.05, relative_tolerance=1e-10,
                          output=["i", "di", "q", "R_actual"])
    t = result["time"]
    resistance = RH * (1 + ALPHA * (TH - TREF))
    assert np.max(np.abs(result["R_actual"] - resistance)) < 1e-14
    assert np.max(np.abs(result["i"] - AH * np.sin(WH * t) / resistance)) < 1e-12
    assert np.max(np.abs(result["di"] - AH * WH * np.cos(WH * t) / resistance)) < 1e-12
    tolerance = 1e-9 if fmi_type == "CoSimulation" else 1e-6
    assert np.max(np.abs(result["q"] - (0.5 + AH * (1 - np.cos(WH * t)) / (WH * resistance)))) < tolerance


# ---- refusals -----------------------------------------------------------------------------------

PENDULUM = """  parameter Real L = 1;
  parameter Real g = 9.81;
  Real x(start = 1, fixed = true);
  Real y(start = 0);
  Real vx(start = 0, fixed = true);
  Real vy(start = 0);
  Real F "rod force";
equation
  der(x) = vx;
  der(y) = vy;
  der(vx) = -F*x/L;
  der(vy) = -F*y/L - g;
  x^2 + y^2 = L^2;
"""


def test_the_cartesian_pendulum_needs_dynamic_state_selection_and_is_refused(tmp_path):
    package = one_model_package(tmp_path, "Pendulum", PENDULUM)
    with pytest.raises(BuildError) as error:
        build_class("Pendulum.M", package, tmp_path / "out")
    message = str(error.value)
    assert "dynamic state selection is not supported" in message
    line = 1 + next(n for n, text in enumerate((package / "M.mo").read_text().splitlines()) if "x^2 + y^2" in text)
    assert f"{package / 'M.mo'}:{line}:" in message


def test_a_structurally_singular_model_is_not_taken_for_a_high_index_one(tmp_path):
    package = one_model_package(tmp_path, "Singular", "  Real x;\n  Real y;\nequation\n  x = 1;\n  2*x = 2;\n")
    with pytest.raises(BuildError) as error:
        build_class("Singular.M", package, tmp_path / "out")
    assert "structurally singular model (not a high-index DAE" in str(error.value)
    assert "no equation determines y" in str(error.value)
