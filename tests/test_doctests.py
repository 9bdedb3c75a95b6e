"""The examples in the product code's docstrings run and print what they show.

Every module of the product packages whose source holds a ``>>>`` example is found here
(a new example is picked up without listing it) and run with :func:`doctest.testmod`.
"""
from __future__ import annotations

import doctest
import importlib

import pytest

from ip3d.paths import SOURCE_ROOT

PACKAGES = ("ip3d", "fmus", "cosim", "hardware_io")


def _modules_with_examples() -> list[str]:
    modules = []
    for package in PACKAGES:
        for path in sorted((SOURCE_ROOT / package).rglob("*.py")):
            if ">>>" in path.read_text(encoding="utf-8"):
                parts = path.relative_to(SOURCE_ROOT).with_suffix("").parts
                parts = parts if package == "ip3d" else ("ip3d", *parts)  # installed as ip3d.*
                modules.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return modules


MODULES = _modules_with_examples()


def test_the_product_code_has_examples():
    assert "ip3d.fmus.units" in MODULES  # the search finds them (an empty list would test nothing)


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name, capsys):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    report = capsys.readouterr().out  # doctest prints each failing example with what it got
    assert result.attempted > 0, f"{name}: no example was collected"
    assert result.failed == 0, report
