"""States whose derivative a structural constant removes: ``i = C*der(v)`` with a capacitance
``C = CapVal`` that the model evaluates to 0 (``parameter CapVal = 0 annotation(Evaluate =
true)``, MSL's HeatingNPN_NORGate: its capacitors and the transistors' junction capacitances
are all 0).

The structural parameters are numbers in the residuals (rumoca evaluated them), and CasADi
folds ``0*x`` to 0, so a coefficient that is a structural zero drops ``der(v)`` at once. A
coefficient that is an algebraic variable does not: a transistor's ``cbe*der(vbe)`` with
``cbe = Capcje`` and ``Capcje = Cje*powlin(vbe/Phie, Me)``, ``Cje = 0``. So the algebraic
variables that their equations make numbers (``Capcje = 0``, then ``cbe = 0``: an equation
with that variable alone, linear in it, and numbers) are put into the other equations as
those numbers (exact: each is that number at every instant; its own equation stays and gives
it its value). A state whose derivative then appears in no equation is no state: its ``der()``
leaves the unknowns and the state becomes an algebraic unknown, which the equations it is in
determine (a capacitor of capacitance 0 is an open circuit: ``i = 0``, its voltage that of
its nodes). Its ``fixed = true`` start, if any, is then an initial equation of a variable
that is not a state.
"""
from __future__ import annotations

import casadi as ca

from ip3d.fmus.index_reduction import solve_in_turn

__all__ = ["numeric_algebraics", "vanished_states"]


def numeric_algebraics(residuals: list, algebraics: list) -> dict[int, tuple[int, float]]:
    """{index of an algebraic symbol: (the equation that defines it, its value)} for the
    algebraic variables whose equations make them numbers, taken in turn."""
    if not residuals or not algebraics:
        return {}
    vector = ca.vertcat(*algebraics)
    incidence = [set(ca.jacobian(r, vector).sparsity().get_col()) for r in residuals]

    def solve(v, expr):
        x = algebraics[v]
        if any(not ca.is_equal(s, x) for s in ca.symvar(expr)):
            return None
        coefficient = ca.jacobian(expr, x)
        if ca.depends_on(coefficient, x) or not coefficient.is_constant():
            return None
        slope = float(ca.evalf(coefficient))
        if slope == 0.0:
            return None
        return -float(ca.evalf(ca.substitute(expr, x, ca.SX(0)))) / slope

    return solve_in_turn(residuals, algebraics, incidence, solve)


def vanished_states(residuals: list, derivatives: list, algebraics: list) -> tuple[list, list[int]]:
    """The residuals with the numeric algebraic variables put in (each but in its own
    equation), and the indices of the states whose derivative none of them holds any more.
    Returns the residuals unchanged when no state vanishes."""
    if not derivatives:
        return residuals, []
    dvec = ca.vertcat(*derivatives)
    present = set()
    for r in residuals:
        present.update(ca.jacobian(r, dvec).sparsity().get_col())
    known = numeric_algebraics(residuals, algebraics)
    if not known:
        return residuals, sorted(set(range(len(derivatives))) - present)
    defining = {e: v for v, (e, _) in known.items()}
    symbols = ca.vertcat(*[algebraics[v] for v in known])
    values = ca.vertcat(*[ca.SX(value) for _, value in known.values()])
    substituted = []
    for e, r in enumerate(residuals):
        if e in defining or not ca.depends_on(r, symbols):
            substituted.append(r)
        else:
            substituted.append(ca.substitute(r, symbols, values))
    present = set()
    for r in substituted:
        present.update(ca.jacobian(r, dvec).sparsity().get_col())
    gone = sorted(set(range(len(derivatives))) - present)
    return (substituted if gone else residuals), gone
