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
import math

from ip3d.fmus.flat import Equation, FlatModel

__all__ = ["evaluate_final_parameters"]

_UNKNOWN = object()


def evaluate_final_parameters(flat: FlatModel) -> FlatModel:
    """``flat`` with its final, structural and calculated non-Real parameters as constants and
    the if-expressions they decide replaced by their branches (a new FlatModel; ``flat`` is
    unchanged).

    A calculated non-Real parameter (MSL's ``with_I = controllerType == PI or ...``, whose
    value rumoca used to choose the conditional components) is evaluated here too, and the
    parameters its value was computed from are fixed with it: a non-Real parameter of a
    literal becomes a constant, a Real one a calculated parameter of its value
    (``Variable.structural``), so that no parameter of the FMU can be set to a value that
    the model's structure does not follow."""
    def literal(expr) -> bool:
        return isinstance(expr, tuple) and bool(expr) and expr[0] in ("bool", "num", "enum")

    def settable(v) -> bool:
        return v.variability == "parameter" and not v.shape and v.binding is not None \
            and v.attribute("fixed") is not False

    candidates = {name: v for name, v in flat.variables.items()
                  if settable(v) and not v.is_real and (v.final or v.structural or not literal(v.binding))}
    values: dict[str, object] = {}  # every evaluated parameter (candidates and what they were computed from)
    fixed_by: set[str] = set()  # parameters outside the candidates that an evaluated one was computed from

    def value(expr, depth=0, uses=None):
        """The value of a condition or non-Real expression, or _UNKNOWN. ``uses`` (a set, while
        a candidate is evaluated): parameters outside the candidates may be read, and are
        added to it; without it only the evaluated parameters and constants are known."""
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
                if uses is not None and name in fixed_by:
                    uses.add(name)
                return values[name]
            variable = flat.variables.get(name)
            if variable is None:
                return _UNKNOWN
            constant = variable.variability == "constant" and not variable.is_real
            if name in candidates and uses is None:
                return _UNKNOWN  # folding: every candidate was tried (its value, if any, in values)
            if name in candidates or constant:
                binding = variable.binding if variable.binding is not None else variable.modifiers.get("start")
                result = value(binding, depth + 1, uses) if binding is not None else _UNKNOWN
                return result
            if uses is not None and settable(variable):
                result = value(variable.binding, depth + 1, uses)
                if result is not _UNKNOWN:
                    uses.add(name)
                return result
            return _UNKNOWN
        if kind == "neg":
            inner = value(expr[1], depth + 1, uses)
            return -inner if _number(inner) else _UNKNOWN
        if kind == "not":
            inner = value(expr[1], depth + 1, uses)
            return _UNKNOWN if inner is _UNKNOWN or not isinstance(inner, bool) else not inner
        if kind == "if":
            for condition, branch in expr[1]:
                known = value(condition, depth + 1, uses)
                if not isinstance(known, bool):
                    return _UNKNOWN
                if known:
                    return value(branch, depth + 1, uses)
            return value(expr[2], depth + 1, uses)
        if kind == "call" and expr[1] == "size" and len(expr[2]) == 2 and expr[2][0][0] == "ref" \
                and not expr[2][0][2] and expr[2][0][1] in flat.variables:
            shape, axis = flat.variables[expr[2][0][1]].shape, value(expr[2][1], depth + 1, uses)
            if _number(axis) and float(axis).is_integer() and 1 <= axis <= len(shape):
                return float(shape[int(axis) - 1])  # the sizes are fixed in the flat model
            return _UNKNOWN
        if kind == "call" and expr[1] in ("max", "min") and len(expr[2]) == 1:
            items = _items(expr[2][0], lambda e: value(e, depth + 1, uses))
            if not items or not all(_number(i) for i in items):
                return _UNKNOWN
            return max(items) if expr[1] == "max" else min(items)
        if kind == "call" and expr[1] in _CALLS:
            arguments = [value(a, depth + 1, uses) for a in expr[2]]
            if len(arguments) != _CALLS[expr[1]][0] or not all(_number(a) for a in arguments):
                return _UNKNOWN
            return _CALLS[expr[1]][1](*arguments)
        if kind == "bin" and expr[1] in ("and", "or", "==", "<>"):
            a, b = value(expr[2], depth + 1, uses), value(expr[3], depth + 1, uses)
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
        if kind == "bin" and expr[1] in _ARITHMETIC:
            a, b = value(expr[2], depth + 1, uses), value(expr[3], depth + 1, uses)
            if not (_number(a) and _number(b)) or (expr[1] in ("/", "./") and b == 0):
                return _UNKNOWN
            return _ARITHMETIC[expr[1]](a, b)
        return _UNKNOWN

    for name in candidates:
        if name in values:
            continue
        uses: set[str] = set()
        result = value(candidates[name].binding, 0, uses)
        if result is _UNKNOWN:
            continue
        if not _fits(candidates[name], result):
            continue
        values[name] = result
        for used in uses:
            if used not in candidates:
                fixed_by.add(used)
                values[used] = value(flat.variables[used].binding, 0, set())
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
    for name, result in values.items():
        variable = variables[name]
        if variable.is_real:  # a Real parameter an evaluated one was computed from: fixed at its value
            variables[name] = dataclasses.replace(variable, structural=True)
        elif name in candidates and not literal(variable.binding):
            variables[name] = dataclasses.replace(variable, variability="constant", binding=_as_literal(variable, result))
        else:
            variables[name] = dataclasses.replace(variable, variability="constant")
    return dataclasses.replace(flat, variables=variables,
                               equations=[prune_equation(e) for e in flat.equations],
                               initial_equations=[prune_equation(e) for e in flat.initial_equations])


def _items(expr, value) -> list | None:
    """The values of an array written out (``{a, b}``, ``[a; b]``), flattened, else None."""
    if isinstance(expr, tuple) and expr and expr[0] in ("array", "hcat", "vcat"):
        items = []
        for item in expr[1]:
            inner = _items(item, value)
            if inner is None:
                inner = [value(item)]
            items.extend(inner)
        return items
    return None


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _fits(variable, result) -> bool:
    """Whether ``result`` is a value of the variable's type (an Integer a whole number)."""
    if variable.type == "Boolean":
        return isinstance(result, bool)
    if variable.type == "Integer":
        return _number(result) and float(result).is_integer()
    return isinstance(result, tuple) and variable.type.startswith("enum:")


def _as_literal(variable, result):
    if isinstance(result, bool):
        return ("bool", result)
    if isinstance(result, tuple):
        return result
    return ("num", float(result))


_ARITHMETIC = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b,
               "/": lambda a, b: a / b, ".+": lambda a, b: a + b, ".-": lambda a, b: a - b,
               ".*": lambda a, b: a * b, "./": lambda a, b: a / b,
               "<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b,
               ">=": lambda a, b: a >= b}
_CALLS = {"integer": (1, lambda a: float(math.floor(a))), "abs": (1, abs),
          "max": (2, max), "min": (2, min),
          "mod": (2, lambda a, b: a - math.floor(a / b) * b if b != 0 else _UNKNOWN),
          "div": (2, lambda a, b: float(math.trunc(a / b)) if b != 0 else _UNKNOWN)}
