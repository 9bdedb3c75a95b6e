"""States of aliased variables: der() of variables that connect() makes equal.

Component models differentiate their own variables (``w = der(flange.phi)`` in an EMF,
``v = der(s)`` in a mass); connect() then makes those variables equal to others that are
differentiated too (``emf.flange.phi = rotor.flange_a.phi = rotor.phi``). Taken literally
each der() is a state and the equations between them are constraints on states: a
high-index DAE. But where two variables are related by ``x = g * y + c`` with ``g`` and
``c`` parameters (constant in time), ``der(x) = g * der(y)`` holds exactly, so every der()
of a set of such variables can be written as der() of one of them, its representative.
The relation equations stay in the model: only the derivatives are rewritten, so the
result is the same model, with fewer states.

Variables differentiated the same way become related too: ``a.w = der(a.phi)`` and
``b.w = der(b.phi)`` with ``a.phi = b.phi`` (two rigidly coupled inertias) give
``a.w = b.w``; the rule is applied until nothing changes. This is the part of index
reduction that connect() needs for rigid couplings and ideal gears; a constraint that is
not of this form still makes the model structurally singular (refused, naming the
equations, by :mod:`ip3d.fmus.symbolic`).

A representative keeps the ``start`` of a member with ``fixed = true`` (mapped through the
relation); two members with ``fixed = true`` must agree, else the model is refused (its
initialization would be over-determined).
"""
from __future__ import annotations

from dataclasses import replace

from ip3d.fmus.flat import Equation, FlatModel, FlatModelError, Statement, WhenClause

__all__ = ["merge_aliased_states"]

_ONE = ("num", 1.0)
_ZERO = ("num", 0.0)


def _num(expr):
    return expr[1] if expr[0] == "num" else None


def _mul(a, b):
    if _num(a) == 1.0:
        return b
    if _num(b) == 1.0:
        return a
    if _num(a) == 0.0 or _num(b) == 0.0:
        return _ZERO
    if _num(a) is not None and _num(b) is not None:
        return ("num", a[1] * b[1])
    return ("bin", "*", a, b)


def _add(a, b):
    if _num(a) == 0.0:
        return b
    if _num(b) == 0.0:
        return a
    if _num(a) is not None and _num(b) is not None:
        return ("num", a[1] + b[1])
    return ("bin", "+", a, b)


def _neg(a):
    if _num(a) is not None:
        return ("num", -a[1])
    return ("neg", a)


def _div(a, b):
    if _num(b) == 1.0:
        return a
    if _num(a) is not None and _num(b) not in (None, 0.0):
        return ("num", a[1] / b[1])
    return ("bin", "/", a, b)


class _Linear:
    """The decomposition of an expression as sum(coefficient * term) + offset, where the terms
    are candidate variables ("v", name) or their derivatives ("d", name) and the
    coefficients and the offset are expressions of parameters only; None when it is not."""

    def __init__(self, flat: FlatModel, candidates: set[str]):
        self.flat = flat
        self.candidates = candidates
        self.constant = set()  # candidates that the equations hold constant in time

    def fixed_in_time(self, expr) -> bool:
        kind = expr[0]
        if kind in ("num", "bool", "enum"):
            return True
        if kind == "ref":
            if not expr[2] and expr[1] in self.constant:
                return True
            variable = self.flat.variables.get(expr[1])
            return variable is not None and variable.variability in ("parameter", "constant") and not expr[2]
        if kind == "neg":
            return self.fixed_in_time(expr[1])
        if kind == "bin" and expr[1] in ("+", "-", "*", "/", "^"):
            return self.fixed_in_time(expr[2]) and self.fixed_in_time(expr[3])
        return False

    def __call__(self, expr):
        kind = expr[0]
        if self.fixed_in_time(expr):
            return {}, expr
        if kind == "ref" and not expr[2] and expr[1] in self.candidates:
            return {("v", expr[1]): _ONE}, _ZERO
        if kind == "call" and expr[1] == "der" and len(expr[2]) == 1:
            arg = expr[2][0]
            if arg[0] == "ref" and not arg[2] and arg[1] in self.constant:
                return {}, _ZERO  # the derivative of a variable held constant
            if arg[0] == "ref" and not arg[2] and arg[1] in self.candidates:
                return {("d", arg[1]): _ONE}, _ZERO
            return None
        if kind == "neg":
            inner = self(expr[1])
            if inner is None:
                return None
            return {t: _neg(c) for t, c in inner[0].items()}, _neg(inner[1])
        if kind == "bin" and expr[1] in ("+", "-"):
            left, right = self(expr[2]), self(expr[3])
            if left is None or right is None:
                return None
            if expr[1] == "-":
                right = ({t: _neg(c) for t, c in right[0].items()}, _neg(right[1]))
            terms = dict(left[0])
            for t, c in right[0].items():
                terms[t] = _add(terms[t], c) if t in terms else c
            return terms, _add(left[1], right[1])
        if kind == "bin" and expr[1] in ("*", ".*"):
            for fixed, other in ((expr[2], expr[3]), (expr[3], expr[2])):
                if self.fixed_in_time(fixed):
                    inner = self(other)
                    if inner is None:
                        return None
                    return {t: _mul(fixed, c) for t, c in inner[0].items()}, _mul(fixed, inner[1])
            return None
        if kind == "bin" and expr[1] in ("/", "./") and self.fixed_in_time(expr[3]):
            inner = self(expr[2])
            if inner is None:
                return None
            return {t: _div(c, expr[3]) for t, c in inner[0].items()}, _div(inner[1], expr[3])
        return None


def _substitute(node, rewrite):
    """``node`` with every der(ref) that ``rewrite`` maps replaced (expression tuples)."""
    if isinstance(node, tuple):
        if len(node) == 3 and node[0] == "call" and node[1] == "der" and len(node[2]) == 1:
            arg = node[2][0]
            if arg[0] == "ref" and not arg[2] and arg[1] in rewrite:
                return rewrite[arg[1]]
        return tuple(_substitute(item, rewrite) for item in node)
    if isinstance(node, list):
        return [_substitute(item, rewrite) for item in node]
    return node


def _has_der(node) -> bool:
    if isinstance(node, (tuple, list)):
        if len(node) == 3 and node[0] == "call" and node[1] == "der":
            return True
        return any(_has_der(item) for item in node)
    return False


def _bindings_with_der_as_equations(flat: FlatModel) -> FlatModel:
    """Declaration equations with der() (MSL: ``SI.AngularVelocity w = der(phi)``) as
    equations of the model: the back end finds states among the equations."""
    moved = [v for v in flat.variables.values()
             if v.binding is not None and v.variability == "continuous" and _has_der(v.binding)]
    if not moved:
        return flat
    variables = dict(flat.variables)
    equations = list(flat.equations)
    for v in moved:
        equations.append(Equation(("ref", v.name, ()), v.binding, v.location, f"{v.name} = ..."))
        variables[v.name] = replace(v, binding=None)
    return replace(flat, variables=variables, equations=equations)


def _replace_refs(node, values):
    """``node`` with the unsubscripted refs that ``values`` maps replaced by their expressions."""
    if isinstance(node, tuple):
        if len(node) == 3 and node[0] == "ref" and not node[2] and node[1] in values:
            return values[node[1]]
        return tuple(_replace_refs(item, values) for item in node)
    if isinstance(node, list):
        return [_replace_refs(item, values) for item in node]
    return node


def _der_names(flat: FlatModel) -> set[str]:
    found = set()

    def visit(node):
        if isinstance(node, (tuple, list)):
            if len(node) == 3 and node[0] == "call" and node[1] == "der":
                found.update(arg[1] for arg in node[2] if arg and arg[0] == "ref" and not arg[2])
            for item in node:
                visit(item)

    for equation in flat.equations + flat.initial_equations:
        visit(equation.lhs)
        visit(equation.rhs)
    return found


def merge_aliased_states(flat: FlatModel, evaluate=None) -> FlatModel:
    """The flat model with der() of related variables written as der() of their representative.

    Parameters
    ----------
    flat : FlatModel
        As read from rumoca's IR.
    evaluate : callable, optional
        ``evaluate(expr) -> float or None``: the value of a parameter expression, used to
        check that two fixed start values of related variables agree.

    Raises
    ------
    FlatModelError
        When two related variables both have ``fixed = true`` with start values that do not
        agree (or cannot be shown to).
    """
    flat = _bindings_with_der_as_equations(flat)
    assigned = {s.args[0][1] for clause in flat.whens for _, statements in clause.branches
                for s in statements if s.kind == "assign" and s.args[0][0] == "ref"}
    # a sub-component's input (MSL's Continuous.Der: y = der(u)) is a variable like any other;
    # only the model's own (undotted) inputs are known from outside
    candidates = {v.name for v in flat.variables.values()
                  if v.is_real and v.variability == "continuous" and not v.shape
                  and not (v.causality == "input" and "." not in v.name) and v.name not in assigned}
    linear = _Linear(flat, candidates)
    # parent[x] = (y, g, c): x = g * y + c
    parent: dict[str, tuple[str, tuple, tuple]] = {}

    def find(x):
        gain, offset = _ONE, _ZERO
        while x in parent:
            y, g, c = parent[x]
            gain, offset = _mul(gain, g), _add(_mul(gain, c), offset)
            x = y
        return x, gain, offset

    def union(x, y, g, c):
        """Record x = g * y + c."""
        rx, gx, cx = find(x)
        ry, gy, cy = find(y)
        if rx == ry:
            return False
        # rx = (x - cx) / gx = (g * (gy * ry + cy) + c - cx) / gx
        parent[rx] = (ry, _div(_mul(g, gy), gx), _div(_add(_add(_mul(g, cy), c), _neg(cx)), gx))
        return True

    # declaration equations of variables (Real f = -k*x) are equations like the others
    equations = list(flat.equations) + [
        Equation(("ref", v.name, ()), v.binding, v.location, f"{v.name} = ...")
        for v in flat.variables.values() if v.binding is not None and v.name in candidates]
    # a x + offset = 0 (offset of parameters and such variables): x is constant in time, and
    # so is y where a x + b y + offset = 0 with x constant
    constants = {}  # name -> (its value, the equation)
    found = True
    while found:
        found = False
        for equation in equations:
            decomposed = linear(("bin", "-", equation.lhs, equation.rhs))
            if decomposed is None or len(decomposed[0]) != 1:
                continue
            ((term, a),) = decomposed[0].items()
            if term[0] == "v" and term[1] not in constants:
                value = _replace_refs(_neg(_div(decomposed[1], a)), {k: v for k, (v, _) in constants.items()})
                constants[term[1]] = (value, equation)
                linear.constant.add(term[1])
                found = True
    forms = []
    for equation in equations:
        decomposed = linear(("bin", "-", equation.lhs, equation.rhs))
        if decomposed is not None and len(decomposed[0]) == 2:
            forms.append(decomposed)
    for (terms, offset) in forms:
        (t1, a1), (t2, a2) = terms.items()
        if t1[0] == "v" and t2[0] == "v":  # a1 x + a2 y + offset = 0
            union(t1[1], t2[1], _neg(_div(a2, a1)), _neg(_div(offset, a1)))
    # x = g der(y) + c: variables that are the same derivative are related
    changed = True
    while changed:
        changed = False
        by_derivative = {}
        for (terms, offset) in forms:
            (t1, a1), (t2, a2) = terms.items()
            if {t1[0], t2[0]} != {"v", "d"}:
                continue
            (tv, av), (td, ad) = ((t1, a1), (t2, a2)) if t1[0] == "v" else ((t2, a2), (t1, a1))
            root, g, _ = find(td[1])
            # av x + ad der(y) + offset = 0, der(y) = g der(root): x = -(ad g / av) der(root) - offset / av
            gain = _neg(_div(_mul(ad, g), av))
            value = (tv[1], gain, _neg(_div(offset, av)))
            if root in by_derivative:
                other, gain_o, offset_o = by_derivative[root]
                # x = gain d + off, o = gain_o d + off_o -> x = (gain / gain_o) (o - off_o) + off
                ratio = _div(gain, gain_o)
                changed |= union(value[0], other, ratio, _add(value[2], _neg(_mul(ratio, offset_o))))
            else:
                by_derivative[root] = value
    if not parent and not constants:
        return flat
    differentiated = _der_names(flat)
    members: dict[str, list[str]] = {}
    for name in candidates:
        members.setdefault(find(name)[0], []).append(name)
    rewrite = {}
    variables = dict(flat.variables)
    constant_roots = {}
    for name, (value, equation) in constants.items():
        root, g, c = find(name)
        constant_roots.setdefault(root, (name, value, equation))
    for root, names in members.items():
        if root in constant_roots:
            known, value, equation = constant_roots[root]
            kg, kc = find(known)[1:]
            for n in names:
                if n not in differentiated:
                    continue
                rewrite[n] = _ZERO
                if variables[n].attribute("fixed") is True:
                    ng, nc = find(n)[1:]
                    # n = (ng / kg) (known - kc) + nc
                    implied = _add(_mul(_div(ng, kg), _add(value, _neg(kc))), nc)
                    start, wanted = (evaluate(variables[n].modifiers.get("start", _ZERO)) if evaluate else None,
                                     evaluate(implied) if evaluate else None)
                    if start is None or wanted is None or abs(start - wanted) > 1e-9 * (1 + abs(wanted)):
                        raise FlatModelError(
                            f"{n} has fixed = true (start {start}) but the equations hold it at {wanted} "
                            f"(through {equation.text or 'an equation'} at {equation.location}): the initialization "
                            f"is over-determined; drop fixed = true", variables[n].location, n)
            continue
        if len(names) < 2 or not any(n in differentiated for n in names):
            continue
        fixed = [n for n in names if variables[n].attribute("fixed") is True and n in differentiated]

        def rank(n):
            return (n not in differentiated, n not in fixed, n.count("."), n)
        representative = min(names, key=rank)
        rg, rc = find(representative)[1:]
        for n in names:
            if n == representative or n not in differentiated:
                continue
            ng, nc = find(n)[1:]
            # n = ng root + nc, rep = rg root + rc -> n = (ng / rg) (rep - rc) + nc
            rewrite[n] = _mul(_div(ng, rg), ("call", "der", (("ref", representative, ()),)))
        chosen = [n for n in fixed]
        if chosen and representative not in chosen:
            source = chosen[0]
            sg, sc = find(source)[1:]
            start = variables[source].modifiers.get("start", _ZERO)
            # rep = (rg / sg) (source - sc) + rc
            value = _add(_mul(_div(rg, sg), _add(start, _neg(sc))), rc)
            modifiers = dict(variables[representative].modifiers)
            modifiers["start"], modifiers["fixed"] = value, ("bool", True)
            variables[representative] = replace(variables[representative], modifiers=modifiers)
        reference = representative if representative in chosen else (chosen[0] if chosen else None)
        # fixed = true on a member whose der() does not appear (MSL's wMechanical(fixed = true,
        # start = wNominal), equal to an inertia's w) stays an initial equation of that member
        # (symbolic.py: fixed = true on a variable that is not a state), which the state's
        # initialization then meets
        for other in chosen:
            if other == reference:
                continue
            if not _agree(variables, find, reference, other, evaluate):
                variable = variables[other]
                raise FlatModelError(
                    f"{other} and {reference} are related by the equations (so one of them is not a state) "
                    f"and both have fixed = true with start values that do not agree: the initialization is "
                    f"over-determined; drop fixed = true from one", variable.location, other)
            # its start is the representative's now (they agree): not an initial equation again
            modifiers = dict(variables[other].modifiers)
            modifiers.pop("fixed", None)
            variables[other] = replace(variables[other], modifiers=modifiers)
    if not rewrite:
        return flat
    equations = [Equation(_substitute(e.lhs, rewrite), _substitute(e.rhs, rewrite), e.location, e.text)
                 for e in flat.equations]
    initial = [Equation(_substitute(e.lhs, rewrite), _substitute(e.rhs, rewrite), e.location, e.text)
               for e in flat.initial_equations]
    whens = []
    for clause in flat.whens:
        branches = []
        for condition, statements in clause.branches:
            rewritten = []
            for statement in statements:
                if statement.kind == "reinit" and statement.args[0][0] == "ref" and statement.args[0][1] in rewrite:
                    raise FlatModelError(f"reinit of {statement.args[0][1]}, which the equations relate to another "
                                         f"state (its der() is rewritten), is not supported",
                                         statement.location, statement.text)
                rewritten.append(Statement(statement.kind, _substitute(statement.args, rewrite),
                                           statement.location, statement.text))
            branches.append((_substitute(condition, rewrite), rewritten))
        whens.append(WhenClause(branches, clause.location, clause.text))
    return replace(flat, variables=variables, equations=equations, initial_equations=initial, whens=whens)


def _agree(variables, find, a, b, evaluate) -> bool:
    """Whether the fixed start values of the related a and b satisfy their relation."""
    if evaluate is None:
        return False
    ag, ac = find(a)[1:]
    bg, bc = find(b)[1:]
    try:
        values = [evaluate(x) for x in (variables[a].modifiers.get("start", _ZERO),
                                        variables[b].modifiers.get("start", _ZERO), ag, ac, bg, bc)]
    except Exception:  # an expression the evaluator cannot take: not shown to agree
        return False
    if any(v is None for v in values):
        return False
    sa, sb, ag, ac, bg, bc = values
    if ag == 0 or bg == 0:
        return False
    root_a, root_b = (sa - ac) / ag, (sb - bc) / bg
    return abs(root_a - root_b) <= 1e-9 * (1 + abs(root_a) + abs(root_b))


def parameter_value(flat: FlatModel):
    """``evaluate(expr)``: the value of an expression of literals and parameters with literal
    (or recursively evaluable) bindings, None when it has none."""
    import math

    def evaluate(expr, depth=0):
        if depth > 50:
            return None
        kind = expr[0]
        if kind == "num":
            return expr[1]
        if kind == "ref" and not expr[2]:
            variable = flat.variables.get(expr[1])
            if variable is None or variable.variability not in ("parameter", "constant"):
                return None
            value = variable.binding if variable.binding is not None else variable.modifiers.get("start")
            return None if value is None else evaluate(value, depth + 1)
        if kind == "neg":
            inner = evaluate(expr[1], depth + 1)
            return None if inner is None else -inner
        if kind == "bin" and expr[1] in ("+", "-", "*", "/", ".*", "./"):
            a, b = evaluate(expr[2], depth + 1), evaluate(expr[3], depth + 1)
            if a is None or b is None:
                return None
            op = expr[1].lstrip(".")
            if op == "/":
                return a / b if b != 0 else math.nan
            return a + b if op == "+" else a - b if op == "-" else a * b
        return None

    return evaluate
