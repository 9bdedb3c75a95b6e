"""Arrays (vectors, matrices, matrix products, calculated matrix parameters) through the pipeline."""
from __future__ import annotations

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from ip3d.fmus.build import FmuSpec, build_fmu
from ip3d.fmus.model_description import Experiment

PACKAGE = '''within;
package ArrayDemo "Arrays through the pipeline"
  model Feedback "Vector state with a matrix gain"
    parameter Real A[3, 3] = [0, 1, 0; 0, 0, 1; -1, -2, -3] "State matrix";
    parameter Real K[2, 3] = {{1, 2, 3}, {4, 5, 6}} "Gain";
    parameter Real x0[3] = {1, 0, -1} "Initial state";
    parameter Real scale = 2 "Scale of the gain";
    parameter Real G[2, 3] = scale*K "Scaled gain";
    input Real r "Reference";
    output Real u[2] "Feedback";
    Real x[3](start = x0, each fixed = true) "State";
  equation
    der(x) = A*x + {r, 0, 0};
    u = -G*x;
  end Feedback;
end ArrayDemo;
'''


def test_matrix_model_builds_validates_and_integrates(tmp_path):
    package = tmp_path / "ArrayDemo"
    package.mkdir()
    (package / "package.mo").write_text(PACKAGE)
    result = build_fmu(FmuSpec("Feedback", "ArrayDemo.Feedback", Experiment(stop_time=1.0)),
                       package_dir=package, out_dir=tmp_path / "fmus")
    assert validate_fmu(str(result.path)) == []
    names = [v.name for v in read_model_description(str(result.path)).modelVariables]
    assert "K[2,3]" in names and "x[3]" in names and "der(x[1])" in names and "u[2]" in names

    A = np.array([[0, 1, 0], [0, 0, 1], [-1, -2, -3.0]])
    K = np.array([[1, 2, 3], [4, 5, 6.0]])
    for fmi_type in ("CoSimulation", "ModelExchange"):
        res = simulate_fmu(str(result.path), fmi_type=fmi_type, stop_time=1.0, output_interval=0.01,
                           start_values={"r": 1.0, "scale": 3.0, "x0[2]": 0.5}, relative_tolerance=1e-10)
        ref = solve_ivp(lambda t, x: A @ x + [1.0, 0, 0], (0, 1), [1, 0.5, -1], t_eval=res["time"],
                        rtol=1e-12, atol=1e-14).y
        u_ref = -3.0 * K @ ref
        np.testing.assert_allclose(res["u[1]"], u_ref[0], atol=1e-7)
        np.testing.assert_allclose(res["u[2]"], u_ref[1], atol=1e-7)
