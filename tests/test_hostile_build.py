"""Hostile Modelica input to the build (issue 9): errors with the file and line, no traceback."""
from __future__ import annotations

import pytest

from ip3d.fmus.build import build_class
from ip3d.fmus.frontend import ModelicaError


def package_with(tmp_path, name, text: bytes):
    package = tmp_path / "Hostile"
    package.mkdir()
    (package / "package.mo").write_text("package Hostile\nend Hostile;\n")
    (package / f"{name}.mo").write_bytes(text)
    return package


def nested(levels: int) -> str:
    expression = "x"
    for _ in range(levels):
        expression = f"(1 + 0.001*{expression})"
    return expression


def test_non_utf8_source_names_file_and_line(tmp_path):
    package = package_with(tmp_path, "M", b"within Hostile;\nmodel M \"caf\xe9\"\n  Real x(start = 1, fixed = true);\n"
                                          b"equation\n  der(x) = -x;\nend M;\n")
    with pytest.raises(ModelicaError) as caught:
        build_class("Hostile.M", package, tmp_path / "out")
    assert "must be UTF-8" in caught.value.message and "0xe9" in caught.value.message
    assert (caught.value.locations[0].file.name, caught.value.locations[0].line) == ("M.mo", 2)


def test_deep_expression_builds(tmp_path):
    body = f"within Hostile;\nmodel M\n  Real x(start = 1, fixed = true);\nequation\n  der(x) = -{nested(400)};\nend M;\n"
    package = package_with(tmp_path, "M", body.encode())
    assert build_class("Hostile.M", package, tmp_path / "out").path.is_file()


def test_front_end_crash_is_an_error(tmp_path):
    body = f"within Hostile;\nmodel M\n  Real x(start = 1, fixed = true);\nequation\n  der(x) = -{nested(3000)};\nend M;\n"
    package = package_with(tmp_path, "M", body.encode())
    with pytest.raises(ModelicaError) as caught:
        build_class("Hostile.M", package, tmp_path / "out")
    assert "nested too deeply" in caught.value.message
    assert caught.value.locations[0].file.name == "M.mo"


def test_large_model_has_a_sparse_jacobian_and_right_derivatives(tmp_path):
    """300 states: the C stays small (the Jacobian's structural nonzeros only, no dense
    300x300 matrix: it took cc -O2 over 5 minutes) and the directional derivatives are right."""
    import numpy as np

    from tests.conftest import initialized_model_exchange

    n = 150
    body = (f"within Hostile;\nmodel Chain\n  constant Integer n = {n};\n  parameter Real k = 1;\n"
            "  Real x[n](each start = 0, each fixed = true);\n  Real v[n](each start = 0, each fixed = true);\n"
            "  input Real F;\nequation\n  der(x) = v;\n  der(v[1]) = -k*(2*x[1] - x[2]) + F;\n"
            "  for i in 2:n-1 loop\n    der(v[i]) = -k*(2*x[i] - x[i-1] - x[i+1]);\n  end for;\n"
            "  der(v[n]) = -k*(x[n] - x[n-1]);\nend Chain;\n")
    package = package_with(tmp_path, "Chain", body.encode())
    fmu = build_class("Hostile.Chain", package, tmp_path / "out").path
    sources = tmp_path / "work" / "Chain" / "sources" / "model_equations.c"
    assert sources.stat().st_size < 500_000  # was 3.2 MB with the dense Jacobian
    instance, refs = initialized_model_exchange(fmu, "chain")
    # d der(v[2]) / d x[1..3] = k, -2k, k and nothing else; d der(v[1]) / d F = 1
    row = instance.getDirectionalDerivative([refs["der(v[2])"]], [refs["x[1]"], refs["x[2]"], refs["x[3]"], refs["x[9]"]],
                                            [1.0, 0.0, 0.0, 0.0])
    assert row == [1.0]
    assert instance.getDirectionalDerivative([refs["der(v[2])"]], [refs["x[2]"]], [1.0]) == [-2.0]
    assert instance.getDirectionalDerivative([refs["der(v[2])"]], [refs["x[9]"]], [1.0]) == [0.0]
    assert instance.getDirectionalDerivative([refs["der(v[1])"]], [refs["F"]], [1.0]) == [1.0]
    assert np.allclose(instance.getDirectionalDerivative([refs["der(x[7])"]], [refs["v[7]"]], [1.0]), [1.0])
    instance.terminate()
    instance.freeInstance()
