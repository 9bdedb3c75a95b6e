"""Plant.RigWithDCDrives: the Rig with MSL DC machines, gears, racks and cart masses on its
axes, built with --library on MSL 4.0.0; its voltage-to-velocity response matches the
identified first-order cart of Rig within 1 % over the drive's range (marker msl)."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from ip3d.fmus import msl_check
from ip3d.fmus.build import PACKAGE_DIR, build_class
from ip3d.fmus.libraries import library_roots

pytestmark = [pytest.mark.msl,
              pytest.mark.skipif(not (msl_check.MSL_DIR / "Modelica" / "package.mo").is_file(),
                                 reason=f"MSL 4.0.0 not at {msl_check.MSL_DIR} (set IP3D_MSL)")]

@pytest.fixture(scope="module")
def patient_front_end():
    """The first class of a session parses MSL: minutes on a loaded machine."""
    from ip3d.fmus import frontend

    saved, frontend.FRONTEND_TIMEOUT = frontend.FRONTEND_TIMEOUT, 1800.0
    yield
    frontend.FRONTEND_TIMEOUT = saved


@pytest.fixture(scope="module")
def drives_fmu(patient_front_end, tmp_path_factory):
    return build_class("InvertedPendulum3D.Plant.RigWithDCDrives", PACKAGE_DIR, tmp_path_factory.mktemp("drives"),
                       libraries=library_roots([msl_check.MSL_DIR], environ={})).path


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
