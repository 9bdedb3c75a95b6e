"""for-equations over arrays, through the whole pipeline in CS and ME (issue 20).

rumoca 0.10.2 expands ``for i in 1:3 loop der(x[i]) = -i*x[i]; end for;`` with
``der(x[3]) = 0`` (every i >= 3), so x[3] stayed at its start value while the FMU built
and validated; fmus/rumoca_ir.py now expands the loops from rumoca's templates.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest
from fmpy import simulate_fmu

from ip3d.fmus.build import build_class
from tests.conftest import ROOT, one_model_package

# body, {variable: decay rate of exp(-rate*t) from 1}
CASES = {
    "Issue": ("""
  Real x[3](each start = 1, each fixed = true);
equation
  for i in 1:3 loop
    der(x[i]) = -i*x[i];
  end for;
""", {"x[1]": 1, "x[2]": 2, "x[3]": 3}),
    "SizeFromConstant": ("""
  constant Integer n = 4;
  Real x[n](each start = 1, each fixed = true);
equation
  for i in 1:n loop
    der(x[i]) = -x[i]*i;
  end for;
""", {"x[1]": 1, "x[3]": 3, "x[4]": 4}),
    "TwoEquationsPerIndex": ("""
  Real x[3](each start = 1, each fixed = true);
  Real y[3];
equation
  for i in 1:3 loop
    y[i] = 0.5*i*x[i];
    der(x[i]) = -y[i];
  end for;
""", {"x[1]": 0.5, "x[2]": 1, "x[3]": 1.5}),
    "Nested": ("""
  Real A[2, 3](each start = 1, each fixed = true);
equation
  for i in 1:2 loop
    for j in 1:3 loop
      der(A[i, j]) = -(i + 0.1*j)*A[i, j];
    end for;
  end for;
""", {"A[1,1]": 1.1, "A[1,3]": 1.3, "A[2,1]": 2.1, "A[2,3]": 2.3}),
    "Steps": ("""
  Real x[5](each start = 1, each fixed = true);
equation
  for i in 1:2:5 loop
    der(x[i]) = -i*x[i];
  end for;
  for i in 2:2:4 loop
    der(x[i]) = -0.5*x[i];
  end for;
""", {"x[1]": 1, "x[2]": 0.5, "x[3]": 3, "x[4]": 0.5, "x[5]": 5}),
}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("for_equations")

    @functools.cache  # each model built once per module
    def fmu(name):
        directory = root / name
        directory.mkdir()
        package = one_model_package(directory, "P", CASES[name][0], name)
        return build_class(f"P.{name}", package, directory / "out").path

    return fmu


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("name", sorted(CASES))
def test_for_equation_gives_every_element_its_equation(built, name, fmi_type):
    rates = CASES[name][1]
    result = simulate_fmu(str(built(name)), fmi_type=fmi_type, stop_time=1.0, output_interval=0.1,
                          relative_tolerance=1e-8, output=list(rates))
    for variable, rate in rates.items():
        assert abs(result[variable][-1] - np.exp(-rate)) < 1e-6, variable


def test_a_for_equation_without_its_template_is_refused_not_taken_unchecked():
    """rumoca 0.10.2's expanded for-equations can be wrong (``der(x[i]) = 0`` for i >= 3), so the
    reader takes them from their templates; a block that comes without one is refused with
    its line, not read unchecked (it was an internal TypeError), unless each of its expanded
    equations is ``v[i]... = literal`` with the literal's text in the source (MSL's
    StateGraph cardinality defaults: Features.DiscreteArrayEquations)."""
    import copy

    from ip3d.fmus import frontend, rumoca_ir
    from ip3d.fmus.flat import FlatModelError

    source = frontend.flatten(ROOT / "tests" / "modelica" / "Features", "Features.ForEquations")
    assert source.ir.get("structured_equations")
    broken = copy.deepcopy(source.ir)
    for block in broken["structured_equations"]:
        block["template"] = None
    with pytest.raises(FlatModelError, match="without its template"):
        rumoca_ir.read_flat_ir(frontend.FlatSource(source.model, broken, source.files, source.text, source.key))
