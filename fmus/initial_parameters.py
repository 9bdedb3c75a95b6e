"""Parameters with ``fixed = false`` whose initial equation gives them explicitly from other
parameters become calculated parameters.

MSL's filters (``Blocks.Continuous.Filter``) compute their coefficients so:
``parameter Real cr[ncr](each fixed = false)`` with ``initial equation cr =
CriticalDamping(order, normalized)`` and ``(r, a, b, ku) = lowPass(cr, c0, c1, f_cut)``. Left
in the initialization's one Newton system with the states, their starts of 0 make its
Jacobian singular at the first iterate (the steady state ``der(x) = r (x - u) = 0`` has the
slope ``r = 0`` in ``x``). Such an equation has one solution whatever the others are: the
parameter is the right-hand side, a function of parameters only, so it is that parameter's
binding instead (a calculated parameter, which follows the parameters it is computed from),
and the equation and the unknown leave the initialization together. A tuple ``(p, q) = f(...)``
binds each to its output of ``f`` (``("fcall", f, args, k)``). The others stay as they are.
"""
from __future__ import annotations

import dataclasses

from ip3d.fmus.flat import FlatModel, referenced_names

__all__ = ["bind_explicit_free_parameters"]

_NOT_PARAMETER_CALLS = ("der", "pre", "initial", "sample", "edge", "change", "homotopy", "terminal", "noEvent",
                        "smooth", "delay", "reinit")


def _time_free(expr) -> bool:
    """No ``time`` and no operator that only means something in time (der, pre, ...)."""
    stack = [expr]
    while stack:
        node = stack.pop()
        if isinstance(node, tuple) and node:
            if node[0] == "time" or (node[0] == "call" and node[1] in _NOT_PARAMETER_CALLS):
                return False
            stack.extend(node)
        elif isinstance(node, list):
            stack.extend(node)
    return True


def bind_explicit_free_parameters(flat: FlatModel) -> FlatModel:
    """``flat`` with each ``fixed = false`` parameter that an initial equation ``p = expr`` or
    ``(p, q, ...) = f(...)`` gives from other parameters bound to it (a new FlatModel)."""
    # an array of size 0 (MSL's c0[0] of a filter with real poles only) has no unknowns
    free = {name for name, v in flat.variables.items()
            if v.variability == "parameter" and v.attribute("fixed") is False and v.binding is None
            and 0 not in v.shape}
    empty = {name for name, v in flat.variables.items()
             if v.variability == "parameter" and v.attribute("fixed") is False and 0 in v.shape}
    if not free:
        return flat
    variables = dict(flat.variables)
    equations = list(flat.initial_equations)
    progress = True
    while progress:
        progress = False
        for equation in list(equations):
            lhs, rhs = equation.lhs, equation.rhs
            items = list(lhs[1]) if isinstance(lhs, tuple) and lhs[:1] == ("tuple",) else [lhs]
            targets = []
            for item in items:
                if isinstance(item, tuple) and item[:1] == ("ref",) and not item[2] and item[1] in free | empty:
                    targets.append(item[1])
                else:
                    targets.append(None)
            if None in targets or len(set(targets)) != len(targets):
                continue
            if len(targets) > 1 and not (isinstance(rhs, tuple) and rhs[:1] == ("fcall",)):
                continue
            used = referenced_names(rhs)
            if used & free or not _time_free(rhs):
                continue
            if any(variables.get(n) is None or variables[n].variability not in ("parameter", "constant") for n in used):
                continue
            for k, name in enumerate(targets):
                if name in empty:
                    continue
                binding = rhs if len(targets) == 1 else ("fcall", rhs[1], rhs[2], k)
                modifiers = {key: value for key, value in variables[name].modifiers.items() if key != "fixed"}
                variables[name] = dataclasses.replace(variables[name], binding=binding, modifiers=modifiers)
                free.discard(name)
            equations.remove(equation)
            progress = True
    if len(equations) == len(flat.initial_equations):
        return flat
    return dataclasses.replace(flat, variables=variables, initial_equations=equations)
