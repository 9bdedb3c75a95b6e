"""``pre(v) = p`` in initial equations, ``p`` a parameter with a literal default (MSL's
``Logical.Pre``: ``pre(u) = pre_u_start``).

The start of a discrete variable is a literal of the FMU (its slot's start value), so an
initial equation ``pre(v) = e`` needs ``e`` known when the FMU is built. When ``e`` is a
Boolean or Integer expression of parameters whose bindings are literals, it is replaced by
its value at those defaults, and an assert of the model keeps the parameters there: the
FMU starts ``v`` exactly as the equation says, and a run with ``p`` set to another value
stops at its initialization with a message naming ``p``, never silently from the default.
"""
from __future__ import annotations

import dataclasses

from ip3d.fmus.flat import Assertion, FlatModel

__all__ = ["literal_discrete_starts"]


def _value(flat: FlatModel, expr, used: set[str], depth=0):
    """The value of a Boolean/Integer expression of literals and parameters with literal
    bindings (their names into ``used``), else None."""
    if depth > 50 or not isinstance(expr, tuple) or not expr:
        return None
    kind = expr[0]
    if kind in ("bool", "num"):
        return expr[1]
    if kind == "ref" and not expr[2]:
        variable = flat.variables.get(expr[1])
        if variable is None or variable.variability != "parameter" or variable.is_real or variable.shape:
            return None
        if variable.attribute("fixed") is False:
            return None
        binding = variable.binding if variable.binding is not None else variable.modifiers.get("start")
        value = _value(flat, binding, used, depth + 1) if binding is not None else None
        if value is not None:
            used.add(expr[1])
        return value
    if kind == "not":
        inner = _value(flat, expr[1], used, depth + 1)
        return None if not isinstance(inner, bool) else not inner
    if kind == "neg":
        inner = _value(flat, expr[1], used, depth + 1)
        return None if isinstance(inner, bool) or inner is None else -inner
    return None


def literal_discrete_starts(flat: FlatModel) -> FlatModel:
    """``flat`` with each initial equation ``pre(v) = e`` of a discrete ``v`` and an ``e`` of
    parameters with literal defaults as ``pre(v) = value``, and the asserts that keep those
    parameters at their defaults (a new FlatModel when anything changed)."""
    rewritten, checks = [], []
    # a when clause's variable takes pre(v) = e as its value at the initialization already
    # (fmus/symbolic.py, e settable): only the others are rewritten
    when_targets = {s.args[0][1] for clause in flat.whens for _, body in clause.branches for s in body
                    if s.kind == "assign"}
    for equation in flat.initial_equations:
        sides = [(equation.lhs, equation.rhs), (equation.rhs, equation.lhs)]
        found = None
        for pre, value in sides:
            if pre[0] == "call" and pre[1] == "pre" and len(pre[2]) == 1 and pre[2][0][0] == "ref":
                variable = flat.variables.get(pre[2][0][1])
                if variable is not None and (variable.variability == "discrete" or not variable.is_real) \
                        and pre[2][0][1] not in when_targets:
                    used: set[str] = set()
                    number = _value(flat, value, used)
                    if number is not None and used:
                        found = (pre, value, number, used)
                        break
        if found is None:
            rewritten.append(equation)
            continue
        pre, value, number, used = found
        literal = ("bool", number) if isinstance(number, bool) else ("num", float(number))
        rewritten.append(dataclasses.replace(equation, lhs=pre, rhs=literal))
        holds = (value if number else ("not", value)) if isinstance(number, bool) else ("bin", "==", value, literal)
        names = ", ".join(sorted(used))
        checks.append(Assertion(holds, f"{names} must keep its default: it gives the start of "
                                       f"{pre[2][0][1]} (pre() in an initial equation), which the FMU fixes "
                                       f"when it is built", "error", equation.location, equation.text))
    if not checks:
        return flat
    return dataclasses.replace(flat, initial_equations=rewritten, assertions=flat.assertions + checks)
