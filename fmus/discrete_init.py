"""The discrete variables' pre() values at the initialization, from the initial equations.

MLS 8.6: in the initialization, ``pre(v)`` of a discrete ``v`` is an unknown; initial
equations such as ``pre(y) = pre_y_start`` (MSL's OnOffController) or StateGraph's chain

    initial equation  active = true;  pre(newActive) = pre(localActive);
    equation          active = localActive;  localActive = pre(newActive);

determine it (here ``pre(newActive)`` from ``active = true`` through the equations, then
``pre(localActive)`` from ``pre(newActive)``). The pre values no initial equation
determines keep the start values of their variables.

How: every discrete variable's value at the initialization is the event update's first
pass, a function of the pre values ``P`` (and of time, the states, inputs and parameters).
Each initial equation is then a residual in ``P``; it is matched (a maximum bipartite
matching) to one pre value it is affine in with a constant coefficient (``P_j - e`` with
``e`` free of ``P_j``), and the residuals are solved in dependency order. The event update's
first pass of the initialization takes those values for the pre values: a hidden slot of
d (0 at the start, 1 after any pass) tells the first pass from the others, so the shell's
initial event iteration is unchanged and goes on from there as the event iteration at the
start time does. A residual that no pre value solves so, a cycle between the solved ones, or
an equation that reads a discrete value computed in a cycle of the event update (whose
first pass is not yet its value) is refused with its source line.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ip3d.fmus.flat import FlatModelError

__all__ = ["solve_initial_pre_values", "first_pass_substitution"]


def _fail(equation, message):
    raise FlatModelError(message, equation.location, equation.text)


def _cyclic_slots(unresolved_new_values, d, components_in_order) -> set[int]:
    """The slots whose current value the event update computes in a cycle (a strongly
    connected component of more than one slot, or one that reads itself)."""
    n = d.numel()
    rows, cols = ca.jacobian_sparsity(unresolved_new_values, d).get_triplet()
    depends = [[] for _ in range(n)]
    for k, j in zip(rows, cols):
        depends[k].append(j)
    cyclic = set()
    for component in components_in_order(depends):
        if len(component) > 1 or component[0] in depends[component[0]]:
            cyclic.update(component)
    # and every slot whose value reads one of them (directly or not)
    changed = True
    while changed:
        changed = False
        for k in range(n):
            if k not in cyclic and any(j in cyclic for j in depends[k]):
                cyclic.add(k)
                changed = True
    return cyclic


def solve_initial_pre_values(equations, residuals, d, pre_d, unresolved_new_values, new_values, candidates,
                             components_in_order) -> dict[int, ca.SX]:
    """The pre values the initial equations determine.

    Parameters
    ----------
    equations : list of Equation
        One per residual (the equation each residual came from, for messages).
    residuals : list of SX
        The initial equations as residuals in the current values ``d`` and the pre values
        ``pre_d`` (the event update's form).
    unresolved_new_values, new_values : SX
        The event update's new values in terms of ``d`` (before the dependency order) and
        of ``pre_d`` alone (its first pass).
    candidates : list of int
        The slots whose pre value an initial equation may determine (those of discrete
        variables that no constant initial equation fixed).

    Returns
    -------
    dict
        Slot index -> its pre value at the initialization, in terms of the pre values of
        the other slots (their start values), time, x, u and p.
    """
    cyclic = _cyclic_slots(unresolved_new_values, d, components_in_order)
    in_pre = []
    for equation, residual in zip(equations, residuals):
        read = [k for k in range(d.numel()) if ca.depends_on(residual, d[k])]
        if any(k in cyclic for k in read):
            _fail(equation, "an initial equation of discrete variables that reads a value the event update "
                            "computes in a cycle (an algebraic loop of discrete variables) is not supported")
        in_pre.append(ca.substitute(residual, d, new_values))
    # which pre value each residual can be solved for: affine in it, with a constant coefficient
    solvable = []
    for equation, residual in zip(equations, in_pre):
        options = {}
        for j in candidates:
            if not ca.depends_on(residual, pre_d[j]):
                continue
            coefficient = ca.jacobian(residual, pre_d[j])
            if coefficient.is_constant() and float(ca.evalf(coefficient)) != 0.0:
                options[j] = float(ca.evalf(coefficient))
        if not options:
            _fail(equation, "an initial equation of discrete variables must determine the pre() value of one of "
                            "them (pre(v) = e, or v = e through v's equations); this one determines none")
        solvable.append(options)
    match = _matching(solvable, candidates)
    for i, j in enumerate(match):
        if j is None:
            _fail(equations[i], "the initial equations of discrete variables determine fewer pre() values than "
                                "they are (several equations for the same pre values)")
    solution_of = {}  # slot -> (residual index, value in the other pre values)
    for i, j in enumerate(match):
        residual = in_pre[i]
        rest = ca.substitute(residual, pre_d[j], ca.SX(0))
        solution_of[j] = (i, -rest / solvable[i][j])
    # dependency order of the solved pre values (each value after those it reads)
    order, state = [], {}

    def visit(j):
        if state.get(j) == "done":
            return
        if state.get(j) == "visiting":
            _fail(equations[solution_of[j][0]], "the initial equations of discrete variables determine their pre() "
                                                 "values in a cycle (not supported)")
        state[j] = "visiting"
        value = solution_of[j][1]
        for k in solution_of:
            if k != j and ca.depends_on(value, pre_d[k]):
                visit(k)
        state[j] = "done"
        order.append(j)

    for j in solution_of:
        visit(j)
    solved = {}
    for j in order:
        value = solution_of[j][1]
        if solved:
            keys = list(solved)
            value = ca.substitute(value, ca.vertcat(*[pre_d[k] for k in keys]), ca.vertcat(*[solved[k] for k in keys]))
        solved[j] = value
    return solved


def _matching(solvable, candidates):
    """A maximum bipartite matching of the residuals to the pre values they can be solved for."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    column = {j: c for c, j in enumerate(candidates)}
    rows, cols = [], []
    for i, options in enumerate(solvable):
        for j in sorted(options):
            rows.append(i)
            cols.append(column[j])
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(solvable), len(candidates)))
    match = maximum_bipartite_matching(graph, perm_type="column")
    return [candidates[int(c)] if c >= 0 else None for c in match]


def first_pass_substitution(expressions, solved, pre_d, first_pass):
    """``expressions`` with every solved pre value replaced, in the initialization's first
    pass (``first_pass`` true), by its value from the initial equations."""
    if not solved:
        return expressions
    keys = sorted(solved)
    old = ca.vertcat(*[pre_d[k] for k in keys])
    new = ca.vertcat(*[ca.if_else(first_pass, solved[k], pre_d[k]) for k in keys])
    return [ca.substitute(e, old, new) for e in expressions]
