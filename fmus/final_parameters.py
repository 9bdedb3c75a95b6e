"""Final and structural Boolean, Integer and enumeration parameters evaluated at build time.

A parameter that is ``final`` cannot be changed by any modification, and one that rumoca
evaluated into the structure (:attr:`ip3d.fmus.flat.Variable.structural`) must not be, so
their values are known when the model is compiled. MSL selects model structure with such parameters through
if-expressions (``v = if quasiStatic then 0 else L*der(i)`` in the DC machines'
inductors, with ``final quasiStatic = true`` in the quasi-static machines): kept as a
settable FMU parameter, the branch not taken still held ``der(i)``, so ``i`` became a state
whose derivative only a zero coefficient multiplied, and the linear system of the
derivatives was singular (NaN at the start). Here every such parameter whose binding is a
literal, or an expression of literals and other such parameters, becomes a constant, and
every if-expression whose conditions are then known is replaced by the branch it takes,
before the states are found (a ``der()`` only in a branch not taken makes no state). The
parameters leave the FMU's interface (they were not settable in Modelica either).
"""
from __future__ import annotations

import dataclasses

from ip3d.fmus.flat import Equation, FlatModel

__all__ = ["evaluate_final_parameters"]

_UNKNOWN = object()


def evaluate_final_parameters(flat: FlatModel) -> FlatModel:
    """``flat`` with its final non-Real parameters as constants and the if-expressions they
    decide replaced by their branches (a new FlatModel; ``flat`` is unchanged)."""
    candidates = {name: v for name, v in flat.variables.items()
                  if (v.final or v.structural) and v.variability == "parameter" and not v.is_real and not v.shape
                  and v.binding is not None and v.attribute("fixed") is not False}
    values: dict[str, object] = {}

    def value(expr, depth=0):
        """The value of a condition or non-Real expression, or _UNKNOWN."""
        if depth > 50 or not isinstance(expr, tuple) or not expr:
            return _UNKNOWN
        kind = expr[0]
        if kind in ("bool", "num"):
            return expr[1]
        if kind == "enum":
            return ("enum", expr[1], expr[2])
        if kind == "ref" and not expr[2]:
            name = expr[1]
            if name in values:
                return values[name]
            variable = flat.variables.get(name)
            if variable is None:
                return _UNKNOWN
            if name in candidates or (variable.variability == "constant" and not variable.is_real):
                binding = variable.binding if variable.binding is not None else variable.modifiers.get("start")
                result = value(binding, depth + 1) if binding is not None else _UNKNOWN
                if name in candidates and result is not _UNKNOWN:
                    values[name] = result
                return result
            return _UNKNOWN
        if kind == "not":
            inner = value(expr[1], depth + 1)
            return _UNKNOWN if inner is _UNKNOWN or not isinstance(inner, bool) else not inner
        if kind == "bin" and expr[1] in ("and", "or", "==", "<>"):
            a, b = value(expr[2], depth + 1), value(expr[3], depth + 1)
            if expr[1] == "and":
                if a is False or b is False:
                    return False
                return True if a is True and b is True else _UNKNOWN
            if expr[1] == "or":
                if a is True or b is True:
                    return True
                return False if a is False and b is False else _UNKNOWN
            if a is _UNKNOWN or b is _UNKNOWN or type(a) is not type(b):
                return _UNKNOWN
            return (a == b) if expr[1] == "==" else (a != b)
        return _UNKNOWN

    for name in candidates:
        value(("ref", name, ()))
    if not values:
        return flat

    def prune(expr):
        if isinstance(expr, list):
            return [prune(e) for e in expr]
        if not isinstance(expr, tuple) or not expr:
            return expr
        if expr[0] == "if":
            branches = []
            for condition, branch in expr[1]:
                known = value(condition)
                if known is False:
                    continue
                if known is True and not branches:
                    return prune(branch)
                if known is True:  # an earlier branch undecided: this one ends the chain
                    return ("if", branches, prune(branch))
                branches.append((prune(condition), prune(branch)))
            return ("if", branches, prune(expr[2])) if branches else prune(expr[2])
        return tuple(prune(e) for e in expr)

    def prune_equation(equation: Equation) -> Equation:
        return dataclasses.replace(equation, lhs=prune(equation.lhs), rhs=prune(equation.rhs))

    variables = {name: (dataclasses.replace(v, binding=prune(v.binding)) if v.binding is not None else v)
                 for name, v in flat.variables.items()}
    for name in values:
        variables[name] = dataclasses.replace(variables[name], variability="constant")
    return dataclasses.replace(flat, variables=variables,
                               equations=[prune_equation(e) for e in flat.equations],
                               initial_equations=[prune_equation(e) for e in flat.initial_equations])
