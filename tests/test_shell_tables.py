"""The shell's SETTABLE table (fmus/shell/fmi2_shell.c) for Integer parameters beside a
parameter the initialization solves for: only that parameter is refused."""
from __future__ import annotations

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi1 import FMICallException

from ip3d.fmus.build import build_class
from tests.conftest import one_model_package

# k (fixed = false) is the first Real parameter, value reference 0: before the table the
# check of an Integer parameter asked whether Real parameter 0 was solved, and refused n
MODEL = """  parameter Real k(fixed = false, start = 1) "gain, from the initial equation";
  parameter Integer n = 2 "a count the gain divides";
  Real x(start = 0.5, fixed = true);
  output Real y;
initial equation
  y = 2;
equation
  der(x) = -x;
  y = k*n*x;
"""


def test_an_integer_parameter_is_settable_beside_a_solved_real_one(tmp_path):
    package = one_model_package(tmp_path, "Solved", MODEL)
    fmu = build_class("Solved.M", package, tmp_path / "fmus", echo=lambda *_: None).path
    description = read_model_description(str(fmu))
    variables = {v.name: v for v in description.modelVariables}
    assert (variables["k"].type, variables["k"].valueReference, variables["n"].type) == ("Real", 0, "Integer")
    instance = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(fmu), str(tmp_path / "unzipped")),
                         modelIdentifier=description.coSimulation.modelIdentifier, instanceName="solved")
    instance.instantiate()
    try:
        instance.setInteger([variables["n"].valueReference], [4])  # Instantiated: a parameter is settable
        with pytest.raises(FMICallException):
            instance.setReal([variables["k"].valueReference], [3.0])  # the initialization determines k
        instance.setupExperiment(startTime=0.0)
        instance.enterInitializationMode()
        instance.exitInitializationMode()
        # y(0) = k n x(0) = 2 with n = 4 and x(0) = 0.5: k = 1 (k = 2 had n stayed 2)
        assert instance.getReal([variables["k"].valueReference]) == pytest.approx([1.0], rel=1e-12)
        with pytest.raises(FMICallException):
            instance.setInteger([variables["n"].valueReference], [3])  # Step Complete: no longer
    finally:
        instance.terminate()
        instance.freeInstance()
