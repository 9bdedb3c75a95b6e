"""The event update stays about as large as the model (the MSL's ideal diodes).

An ideal diode's ``off = s < 0`` is a cycle of discrete slots: ``off`` is the relation's
slot, and the relation reads ``s``, the algebraic loop's solution with ``off`` in it. The
event update once substituted the vector of new slot values into itself ``len(d) + 1``
times, composing it 2^(len(d) + 1) times: CharacteristicIdealDiodes (3 diodes, 9 slots)
got an ``event_update`` of 833 593 instructions, 17 MB of C that gcc compiled for more
than ten minutes. The slots are now resolved once each, in dependency order; a cycle
converges in the shell's event iteration.

The models here: three rectifiers (a sine source, an ideal diode and a resistor in a
loop, each diode a cycle of its own) and one with two diodes in series (one cycle of four
slots). Their currents and charges have exact answers: with the diode on, the loop's
current is V/(Ron + R); off, Goff*V/(1 + R*Goff) (two in series: V/(1/Goff1 + 1/Goff2 + R)).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from ip3d.fmus import aliases, codegen, frontend, rumoca_ir, symbolic
from ip3d.fmus.build import build_class

PACKAGE = """\
package CodeSize
  model IdealDiode "an ideal diode in the MSL's form: off = s < 0, s the curve parameter"
    parameter Real Ron = 0.01;
    parameter Real Goff = 0.001;
    Real v "voltage across";
    Real i "current through";
    Real s(start = 0) "curve parameter";
    Boolean off(start = true);
  equation
    off = s < 0;
    v = s * (if off then 1 else Ron);
    i = s * (if off then Goff else 1);
  end IdealDiode;

  model Rectifier "a sine source, an ideal diode and a resistor in a loop; q the charge through"
    parameter Real A = 1;
    parameter Real w = 1;
    parameter Real R = 1;
    IdealDiode diode;
    Real V = A * sin(w * time);
    Real q(start = 0, fixed = true);
  equation
    V = diode.v + R * diode.i;
    der(q) = diode.i;
  end Rectifier;

  model Series "two ideal diodes in series with a resistor: one cycle of both diodes' slots"
    parameter Real A = 1;
    parameter Real w = 1;
    parameter Real R = 1;
    IdealDiode d1(Ron = 0.05, Goff = 0.002);
    IdealDiode d2(Ron = 0.1, Goff = 0.004);
    Real V = A * sin(w * time);
    Real i;
    Real q(start = 0, fixed = true);
  equation
    d1.i = i;
    d2.i = i;
    V = d1.v + d2.v + R * i;
    der(q) = i;
  end Series;

  model Rectifiers "each diode's switching an algebraic loop of its own, and two in series"
    Rectifier r1(A = 1, w = 2, R = 1);
    Rectifier r2(A = 2, w = 3, R = 2, diode(Ron = 0.1, Goff = 0.01));
    Rectifier r3(A = 3, w = 5, R = 0.5, diode(Ron = 0.2, Goff = 0.02));
    Series s4(A = 1.5, w = 4, R = 0.8);
    annotation(experiment(StopTime = 4));
  end Rectifiers;
end CodeSize;
"""

STOP = 4.0
# name of the current, name of the charge, A, w, conductance on, conductance off (i = g*V)
LOOPS = [
    ("r1.diode.i", "r1.q", 1.0, 2.0, 1 / (0.01 + 1.0), 0.001 / (1 + 1.0 * 0.001)),
    ("r2.diode.i", "r2.q", 2.0, 3.0, 1 / (0.1 + 2.0), 0.01 / (1 + 2.0 * 0.01)),
    ("r3.diode.i", "r3.q", 3.0, 5.0, 1 / (0.2 + 0.5), 0.02 / (1 + 0.5 * 0.02)),
    ("s4.i", "s4.q", 1.5, 4.0, 1 / (0.05 + 0.1 + 0.8), 1 / (1 / 0.002 + 1 / 0.004 + 0.8)),
]


def exact_current(t, A, w, g_on, g_off):
    v = A * np.sin(w * t)
    return np.where(v > 0, g_on * v, g_off * v)


def exact_charge(t, A, w, g_on, g_off):
    """The integral of the current from 0: whole half periods of sin(w t) (2/w each, the
    even ones positive) and the part of the last."""
    theta = w * np.asarray(t, dtype=float)
    n = np.floor(theta / math.pi)
    rest = (1 - np.cos(theta - n * math.pi)) / w
    positive = (n + 1) // 2 * 2 / w + np.where(n % 2 == 0, rest, 0.0)
    negative = -(n // 2) * 2 / w - np.where(n % 2 == 1, rest, 0.0)
    return A * (g_on * positive + g_off * negative)


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    root = tmp_path_factory.mktemp("codesize") / "CodeSize"
    root.mkdir()
    (root / "package.mo").write_text(PACKAGE)
    return root


@pytest.fixture(scope="module")
def functions(package):
    model_class = "CodeSize.Rectifiers"
    source = frontend.flatten(package, model_class)
    flat = rumoca_ir.read_flat_ir(source, frontend.class_location(package.resolve(), model_class))
    model = symbolic.build_symbolic(aliases.merge_aliased_states(flat, aliases.parameter_value(flat)))
    assert model.discrete.numel() == 10  # off and its relation per diode (five)
    return codegen.casadi_functions(model)


@pytest.fixture(scope="module")
def fmu(package, tmp_path_factory):
    return build_class("CodeSize.Rectifiers", package, tmp_path_factory.mktemp("fmu")).path


def test_event_update_is_a_small_multiple_of_the_ode(functions):
    ode = functions["ode"].n_instructions()
    update = functions["event_update"].n_instructions()
    # it holds every loop's solution once (the ode too) and the relations: 1184 instructions
    # against the ode's 304; composed 2^11 times before, 709 235 (gcc took over ten minutes)
    assert update <= 6 * ode, (update, ode)


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"], ids=["CS", "ME"])
def test_currents_and_charges_are_exact(fmu, fmi_type):
    options = {"relative_tolerance": 1e-10} if fmi_type == "ModelExchange" else {}
    outputs = [name for loop in LOOPS for name in loop[:2]]
    result = simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=STOP, output_interval=0.01,
                          output=outputs, **options)
    t = result["time"]
    assert t[-1] == pytest.approx(STOP)
    for current, charge, A, w, g_on, g_off in LOOPS:
        np.testing.assert_allclose(result[current], exact_current(t, A, w, g_on, g_off), rtol=0, atol=1e-9,
                                   err_msg=f"{fmi_type}: {current}")
        np.testing.assert_allclose(result[charge], exact_charge(t, A, w, g_on, g_off), rtol=0, atol=1e-6,
                                   err_msg=f"{fmi_type}: {charge}")
