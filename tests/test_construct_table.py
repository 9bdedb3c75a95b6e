"""docs/fmus.md's table of supported constructs names what exists: each row's model is a
class of the Features suite (tests/modelica/Features), each named test a test function of
the file the row names (tests/test_modelica_features.py unless it names another), and every
model of the suite is in the table. A construct added to the docs without its model and
test, or a test renamed, fails here."""
from __future__ import annotations

import ast
import re

from tests.conftest import ROOT

FEATURES = ROOT / "tests" / "modelica" / "Features"


def table_rows():
    text = (ROOT / "docs" / "fmus.md").read_text(encoding="utf-8")
    start = text.index("**Supported constructs**")
    end = text.index("**Refused, each with its file and line**", start)
    rows = [line for line in text[start:end].splitlines() if line.startswith("| ") and "---" not in line]
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[1:]]  # the header left out


def functions_of(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {node.name for node in tree.body if isinstance(node, ast.FunctionDef) and node.name.startswith("test_")}


def test_every_row_names_a_model_and_tests_that_exist():
    rows = table_rows()
    assert len(rows) > 15, rows
    in_table = set()
    default = functions_of(ROOT / "tests" / "test_modelica_features.py")
    for construct, model, tests in rows:
        if model == "every model":
            continue
        assert re.fullmatch(r"Features\.\w+", model), (construct, model)
        name = model.removeprefix("Features.")
        assert (FEATURES / f"{name}.mo").is_file(), f"{construct}: no tests/modelica/Features/{name}.mo"
        in_table.add(name)
        files = [ROOT / f for f in re.findall(r"tests/\w+\.py", tests)]
        for path in files:
            assert path.is_file() and functions_of(path), f"{construct}: {path} holds no test"
        named = re.findall(r"`(test_\w+)`", tests)
        assert named or files, f"{construct}: no test named"
        known = default.union(*(functions_of(path) for path in files))
        for test in named:
            assert test in known, f"{construct}: {test} is not a test of {[p.name for p in files] or 'test_modelica_features.py'}"
    suite = {p.stem for p in FEATURES.glob("*.mo")} - {"package"}
    assert suite == in_table, f"Features models not in docs/fmus.md's table: {sorted(suite - in_table)}"
