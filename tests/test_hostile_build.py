"""Hostile Modelica input to the build (issue 9): errors with the file and line, no traceback."""
from __future__ import annotations

import pytest

from fmus.build import build_class
from fmus.frontend import ModelicaError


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
