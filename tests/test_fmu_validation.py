"""Every FMU passes FMPy's validation and simulates as Co-Simulation and Model Exchange."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

NAMES = ["Pendulum3D", "Cart", "Rig", "LQRController", "MRACController", "ClosedLoopLQR",
         "ClosedLoopMRAC"]
START = {
    "Pendulum3D": {"psi_0": 0.05, "theta_0": -0.03, "x_ddot": 0.2},
    "Cart": {"Vx": 2.0, "Vy": -1.0},
    "Rig": {"psi_0": 0.05, "theta_0": -0.03, "Vx": 1.0},
    "LQRController": {"psi_m": 0.01, "x_m": 0.02, "theta_m": -0.01, "y_m": 0.0},
    "MRACController": {"psi_m": 0.01, "x_m": 0.02, "theta_m": -0.01, "y_m": 0.0},
    "ClosedLoopLQR": {},
    "ClosedLoopMRAC": {},
}


@pytest.mark.parametrize("name", NAMES)
def test_validation_reports_no_problem(fmu_paths, name):
    assert validate_fmu(str(fmu_paths[name])) == []


@pytest.mark.parametrize("name", NAMES)
def test_simulates_as_cs_and_me_alike(fmu_paths, name):
    path = str(fmu_paths[name])
    kwargs = dict(stop_time=0.5, output_interval=0.01, start_values=START[name], relative_tolerance=1e-8)
    cs = simulate_fmu(path, fmi_type="CoSimulation", **kwargs)
    me = simulate_fmu(path, fmi_type="ModelExchange", **kwargs)  # FMPy's CVODE
    assert len(cs) == len(me) == 51
    for field in cs.dtype.names[1:]:
        scale = max(np.abs(cs[field]).max(), 1e-3)
        assert np.abs(cs[field] - me[field]).max() / scale < 1e-5, field
    # something actually moved
    assert any(np.ptp(cs[f]) > 1e-3 for f in cs.dtype.names[1:])


@pytest.mark.parametrize("name", NAMES)
def test_fmu_carries_sources_and_binary(fmu_paths, name):
    with zipfile.ZipFile(fmu_paths[name]) as archive:
        files = set(archive.namelist())
    for required in ("modelDescription.xml", f"binaries/linux64/{name}.so", "sources/fmi2_shell.c",
                     "sources/model.c", "sources/model_equations.c", "sources/ip3d_model.h",
                     "sources/buildDescription.xml"):
        assert required in files


def test_rig_interface_is_the_documented_one(fmu_paths):
    md = read_model_description(str(fmu_paths["Rig"]))
    by_causality = {}
    for v in md.modelVariables:
        by_causality.setdefault(v.causality, []).append(v.name)
    assert by_causality["input"] == ["Vx", "Vy"]
    assert by_causality["output"][:8] == ["psi", "psi_dot", "x", "x_dot", "theta", "theta_dot", "y", "y_dot"]
    for name in ["l", "g", "a_x", "b_x", "a_y", "b_y", "V_max", "psi_0", "theta_0", "x_0", "y_0"]:
        assert name in by_causality["parameter"]
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["Vx"] == "V" and units["psi"] == "rad" and units["x_dot"] == "m/s" and units["b_x"] == "m/(s2.V)"
    assert md.coSimulation is not None and md.modelExchange is not None
    assert float(md.defaultExperiment.stepSize) == 1e-3
    assert all(v.description for v in md.modelVariables)
