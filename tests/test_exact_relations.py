"""Relations are told apart by their exact operands, never by printed numbers (issue 20).

The compiler once merged relations by ``(op, str(a), str(b))``, and CasADi prints 6
significant digits: ``x >= 100000`` and ``x >= 100000.4`` shared one event indicator and
switched together (0.4 s late), and so did ``0.505`` and ``0.5050001``.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import pytest
from fmpy import read_model_description, simulate_fmu

from ip3d.fmus.build import build_class
from ip3d.fmus.symbolic import _same_expression

FEATURES = Path(__file__).parent / "modelica" / "Features"


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return build_class("Features.Thresholds", FEATURES, tmp_path_factory.mktemp("exact")).path


def test_same_expression_compares_exact_values_and_symbol_identity():
    x = ca.SX.sym("x")
    assert str(ca.SX(100000.0)) == str(ca.SX(100000.4))  # what the old key saw
    assert not _same_expression(x - 100000.0, x - 100000.4)
    assert not _same_expression(x - 0.505, x - 0.5050001)
    assert _same_expression(x - 0.505, x - 0.505)
    assert not _same_expression(x, ca.SX.sym("x"))  # another symbol of the same name


def test_one_indicator_per_distinct_relation(fmu):
    # the fifth when repeats the third relation exactly: they share one indicator
    assert read_model_description(str(fmu)).numberOfEventIndicators == 4


@pytest.mark.parametrize("fmi_type, options", [
    ("CoSimulation", {}), ("ModelExchange", {}), ("ModelExchange", {"relative_tolerance": 1e-10})],
    ids=["CS", "ME-CVODE-default", "ME-CVODE-1e-10"])
def test_thresholds_past_the_sixth_digit_switch_at_their_own_times(fmu, fmi_type, options):
    result = simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=3.0, output_interval=0.01,
                          output=["ta", "tb", "tc", "td", "te"], **options)
    last = {name: result[name][-1] for name in ("ta", "tb", "tc", "td", "te")}
    assert abs(last["ta"] - 2.0) < 1e-6
    assert abs(last["tb"] - 2.4) < 1e-6
    assert abs(last["tc"] - 0.505) < 1e-6
    assert abs((last["td"] - last["tc"]) - 1e-7) < 1e-9
    assert last["te"] == last["tc"]
