"""Index reduction: Pantelides' algorithm and dummy derivatives, on the CasADi residuals.

A high-index DAE is what connect() makes of a constraint between states that
:mod:`ip3d.fmus.aliases` does not handle (``x = g*y + c``): two capacitors in parallel
(``c1.v = c2.v`` through the circuit), a capacitor across an ideal source, inductor currents
that sum to zero in a floating star, three masses joined by an ideal pulley. Such an
equation names no unknown (only states), so the residuals are structurally singular in the
unknowns (the state derivatives and the algebraic variables).

Pantelides' algorithm (structural) finds the equations to differentiate: it matches every
equation to one highest derivative of a variable, and where an augmenting path fails it
differentiates the equations of the path in time and takes the next derivative of the
variables of the path. The derivative is exact and symbolic (CasADi): the chain rule through
the variables (a state's derivative is its ``der()`` symbol, the derivative of an algebraic
variable or of ``der(x)`` a new symbol), ``time`` through its partial derivative, parameters,
discrete values and ``pre()`` constant (they change only at events). An equation with an
input is not differentiated (the FMU does not know the input's derivative): refused.

Dummy derivatives (Mattsson and Soederlind) then make the system index 1: for each level of
differentiated equations, as many of the highest derivatives as there are equations are
chosen (columns of the equations' Jacobian, nonsingular) and become algebraic unknowns (the
"dummy derivatives"); a state whose derivative is a dummy is no longer a state, its value
comes from the original constraint, which stays an equation. The choice prefers the
derivatives that are new (not in the model: so no ``der(x)`` becomes a state), then the
states with ``stateSelect`` never/avoid over default over prefer/always, then states without
``fixed = true``. The choice is static: the chosen columns' Jacobian must be constant in
time (parameters and numbers only) and nonsingular at the parameters' defaults, which holds
for the linear constraints connect() produces with constant coefficients (an algebraic
variable that the equations make a function of the parameters alone, a resistor's
``R_actual``, is such a constant: its derivative is 0, see :func:`_parameter_valued`); a constraint whose
Jacobian varies (the Cartesian pendulum's ``x^2 + y^2 = L^2``: the state to keep depends on
where the pendulum is, dynamic state selection) is refused, naming its equations.

The result is the system of every original equation and every derivative, square in the new
unknowns, which :func:`ip3d.fmus.symbolic._solve` sorts and solves as before.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

__all__ = ["IndexReductionError", "NotHighIndex", "Reduced", "reduce_index"]

MAX_DIFFERENTIATIONS = 4  # of one equation; more means a structurally singular system

_STATE_SELECT_RANK = {"never": 0, "avoid": 1, "default": 2, "prefer": 3, "always": 4}


class IndexReductionError(Exception):
    """Index reduction cannot make the system index 1 (a message naming the equations)."""


class NotHighIndex(Exception):
    """The system is structurally singular whatever is differentiated (not a high index)."""


@dataclass
class Reduced:
    """The index-1 system: residuals of every equation and derivative, their origins
    (the model's equation each comes from) and the new unknowns."""

    residuals: list
    origins: list
    demoted: list[int]  # indices of the states that are algebraic now
    extra_unknowns: list  # symbols: der() of demoted states, second derivatives, ...
    extra_names: list[str]
    differentiated: list[str] = field(default_factory=list)  # "file:line: text (k times)"
    dummies: list[str] = field(default_factory=list)  # the dummy derivatives' names


def _where(origin):
    return f"{origin.location}: {origin.text}" if getattr(origin, "location", None) else getattr(origin, "text", "?")


def solve_in_turn(residuals, symbols, incidence, solve) -> dict:
    """Variables determined one at a time: an equation whose only variable not known yet is
    ``v`` (``incidence[e]``: the indices of ``symbols`` it holds), with the known ones put in,
    is given to ``solve(v, expr)``, which returns v's value or None (not solvable so). Returns
    {v: (its equation, its value)} in the order they were found."""
    by_var: dict[int, list[int]] = {}
    for e, inc in enumerate(incidence):
        for v in inc:
            by_var.setdefault(v, []).append(e)
    known: dict[int, tuple[int, object]] = {}
    pending = [e for e in range(len(residuals)) if incidence[e]]
    done: set[int] = set()
    while pending:
        e = pending.pop()
        if e in done:
            continue
        left = [v for v in incidence[e] if v not in known]
        if len(left) != 1:
            continue
        v = left[0]
        expr = residuals[e]
        others = [k for k in incidence[e] if k in known]
        if others:
            expr = ca.substitute(expr, ca.vertcat(*[symbols[k] for k in others]),
                                 ca.vertcat(*[ca.SX(known[k][1]) for k in others]))
        value = solve(v, expr)
        if value is None:
            continue
        known[v] = (e, value)
        done.add(e)
        pending.extend(other for other in by_var.get(v, []) if other not in done)
    return known


def _parameter_valued(eqs, incidence, sym, base, constant):
    """The algebraic variables whose equations make them functions of the parameters alone
    (``T_heatPort = T``, ``G_actual = G/(1 + alpha*(T_heatPort - T_ref))`` of a conductor),
    taken in turn: an equation whose only variable not known yet is such a variable, linear in
    it, with nothing else but parameters. Returns {variable: its equation}, their symbols and
    their values (expressions in the parameters). Their derivatives are 0: a differentiated
    ``i = G_actual*v`` is ``der(i) = G_actual*der(v)``, and a Jacobian holding them is constant
    in time."""

    def solve(v, expr):
        if base[v][0] != "y":
            return None
        x = sym[v]
        if any(not ca.is_equal(s, x) and not (constant.numel() and ca.depends_on(constant, s))
               for s in ca.symvar(expr)):
            return None
        coefficient = ca.jacobian(expr, x)
        if ca.depends_on(coefficient, x) or coefficient.is_zero():
            return None
        return ca.simplify(-ca.substitute(expr, x, ca.SX(0)) / coefficient)

    known = solve_in_turn(eqs, sym, incidence, solve)
    return {v: e for v, (e, _) in known.items()}, [sym[v] for v in known], [value for _, value in known.values()]


def reduce_index(residuals, origins, states, derivatives, state_names, algebraics, algebraic_names,
                 time, inputs, parameters, parameter_values, state_info) -> Reduced:
    """Pantelides and dummy derivatives (see the module docstring).

    ``state_info[k]``: (stateSelect in lower case, fixed) of state k. ``parameters`` and
    ``parameter_values``: the symbols that are constant in time (with their default values,
    where the choice of dummies is checked to be nonsingular).

    Raises NotHighIndex when no differentiation makes the system structurally regular, and
    IndexReductionError when the index-1 system needs what this does not do.
    """
    # variables: sym, base (("x", k) state k, ("y", j) algebraic j), order, der (index or None)
    sym, base, order, der, pred, name = [], [], [], [], [], []

    def new_var(symbol, b, k, label, predecessor=None):
        sym.append(symbol)
        base.append(b)
        order.append(k)
        der.append(None)
        pred.append(predecessor)
        name.append(label)
        return len(sym) - 1

    for k in range(states.numel()):
        x = new_var(states[k], ("x", k), 0, state_names[k])
        dx = new_var(derivatives[k], ("x", k), 1, f"der({state_names[k]})", x)
        der[x] = dx
    for j in range(algebraics.numel()):
        new_var(algebraics[j], ("y", j), 0, algebraic_names[j])
    original_vars = len(sym)

    eqs = list(residuals)
    eq_origin = list(origins)
    eq_order = [0] * len(eqs)
    eq_der: list[int | None] = [None] * len(eqs)
    eq_pred: list[int | None] = [None] * len(eqs)
    n_original = len(eqs)
    jac = ca.jacobian(ca.vertcat(*eqs), ca.vertcat(*sym)).sparsity()
    rows, cols = jac.get_triplet()
    incidence = [set() for _ in eqs]
    for r, c in zip(rows, cols):
        incidence[r].add(c)
    constant = ca.vertcat(parameters) if parameters.numel() else ca.SX(0, 1)
    # the algebraic variables that are functions of the parameters: constants of the structure
    fixed_defining, fixed_syms, fixed_values = _parameter_valued(eqs, incidence, sym, base, constant)
    fixed_eqs = set(fixed_defining.values())
    for inc in incidence:
        inc.difference_update(fixed_defining)

    def var_incidence(expr):
        return set(ca.jacobian(expr, ca.vertcat(*sym)).sparsity().get_col()) - set(fixed_defining)

    def highest(v):
        return der[v] is None

    def ensure_der(v):
        if der[v] is None:
            b = base[v]
            symbol = ca.SX.sym(f"der({name[v]})")
            d = new_var(symbol, b, order[v] + 1, f"der({name[v]})", v)
            der[v] = d
        return der[v]

    def differentiate(e):
        expr = eqs[e]
        if inputs.numel() and ca.depends_on(expr, inputs):
            used = [inputs[k].name() for k in range(inputs.numel()) if ca.depends_on(expr, inputs[k])]
            raise IndexReductionError(
                f"index reduction has to differentiate {_where(eq_origin[e])}, which holds the input "
                f"{', '.join(used)}, whose derivative the FMU does not know (not supported)")
        vs = sorted(incidence[e])
        total = ca.jacobian(expr, time)
        if vs:
            ds = [ensure_der(v) for v in vs]
            total = total + ca.mtimes(ca.jacobian(expr, ca.vertcat(*[sym[v] for v in vs])),
                                      ca.vertcat(*[sym[d] for d in ds]))
        total = ca.simplify(total) if total.nnz() else ca.SX(0)
        eqs.append(total)
        eq_origin.append(eq_origin[e])
        eq_order.append(eq_order[e] + 1)
        eq_der.append(None)
        eq_pred.append(e)
        new = len(eqs) - 1
        eq_der[e] = new
        incidence.append(var_incidence(total))
        if eq_order[new] > MAX_DIFFERENTIATIONS:
            raise NotHighIndex()
        return new

    assign: dict[int, int] = {}  # var -> equation

    def augment(root, colored_e, colored_v):
        stack, chosen, iters = [root], [], {}
        colored_e.add(root)
        while stack:
            e = stack[-1]
            free = next((v for v in sorted(incidence[e]) if highest(v) and v not in assign), None)
            if free is not None:
                assign[free] = e
                for j, v in enumerate(chosen):
                    assign[v] = stack[j]
                return True
            if e not in iters:
                iters[e] = iter([v for v in sorted(incidence[e]) if highest(v)])
            for v in iters[e]:
                if v not in colored_v:
                    colored_v.add(v)
                    chosen.append(v)
                    nxt = assign[v]
                    colored_e.add(nxt)
                    stack.append(nxt)
                    break
            else:
                stack.pop()
                if chosen:
                    chosen.pop()
        return False

    assign.update(fixed_defining)
    for k in range(n_original):
        if k in fixed_eqs:
            continue
        i = k
        while True:
            colored_e, colored_v = set(), set()
            if augment(i, colored_e, colored_v):
                break
            if not incidence[i] and not ca.depends_on(eqs[i], time):
                raise NotHighIndex()  # an equation of parameters alone: differentiating gives 0 = 0
            for v in sorted(colored_v):
                ensure_der(v)
            for e in sorted(colored_e):
                differentiate(e)
            for v in sorted(colored_v):
                assign[der[v]] = eq_der[assign[v]]
            i = eq_der[i]

    # -- dummy derivatives ----------------------------------------------------------------------
    original_order = {}
    for v in range(original_vars):
        original_order[base[v]] = max(original_order.get(base[v], 0), order[v])
    dummies: set[int] = set()
    level_eqs = [e for e in range(len(eqs)) if eq_der[e] is None and eq_order[e] >= 1]
    candidates = [v for v in range(len(sym)) if highest(v) and order[v] >= 1]

    def rank_key(v):
        b = base[v]
        new = order[v] > original_order[b]
        select, fixed = state_info[b[1]] if b[0] == "x" else ("default", False)
        return (0 if new else 1, _STATE_SELECT_RANK.get(select, 2), 1 if fixed else 0, name[v])

    while level_eqs:
        exprs = ca.vertcat(*[eqs[e] for e in level_eqs])
        cand = sorted({v for v in candidates if any(v in incidence[e] for e in level_eqs)}, key=rank_key)
        J = ca.jacobian(exprs, ca.vertcat(*[sym[v] for v in cand])) if cand else ca.SX(len(level_eqs), 0)
        if fixed_syms:  # algebraic variables that are functions of the parameters alone
            J = ca.substitute(J, ca.vertcat(*fixed_syms), ca.vertcat(*fixed_values))
        varying = [s for s in ca.symvar(J) if not (constant.numel() and ca.depends_on(constant, s))]
        usable = [c for c in range(len(cand))
                  if not varying or not ca.depends_on(J[:, c], ca.vertcat(*varying))]
        values = np.zeros((len(level_eqs), len(cand)))
        if usable:
            f = ca.Function("dummy_jacobian", [constant], [J[:, usable]])
            values[:, usable] = np.array(f(ca.DM(parameter_values)))
            # a column not finite at the defaults (a coefficient 1/(1 + alpha*dT) at its pole) is not a choice
            usable = [c for c in usable if np.isfinite(values[:, c]).all()]
            values[~np.isfinite(values)] = 0.0
        chosen, basis = [], np.zeros((len(level_eqs), 0))
        for c in usable:
            trial = np.column_stack([basis, values[:, c]])
            if np.linalg.matrix_rank(trial, tol=1e-9 * max(1.0, np.abs(values).max())) > basis.shape[1]:
                basis, chosen = trial, chosen + [cand[c]]
            if len(chosen) == len(level_eqs):
                break
        if len(chosen) < len(level_eqs):
            where = "; ".join(sorted({_where(eq_origin[e]) for e in level_eqs if eq_order[e] == max(eq_order[x] for x in level_eqs)}))
            raise IndexReductionError(
                f"index reduction: the constraint(s) {where} cannot be solved for a fixed choice of states "
                f"(their Jacobian in the candidates {', '.join(name[v] for v in cand)} varies in time or is singular "
                f"at the parameters' defaults: dynamic state selection is not supported)")
        for v in chosen:
            b = base[v]
            if b[0] == "x" and state_info[b[1]][0] == "always":
                raise IndexReductionError(
                    f"index reduction has to make {state_names[b[1]]} (stateSelect = always) an algebraic "
                    f"variable, through {_where(eq_origin[level_eqs[0]])}")
        dummies.update(chosen)
        level_eqs = [eq_pred[e] for e in level_eqs if eq_order[eq_pred[e]] >= 1]
        candidates = [pred[v] for v in chosen if pred[v] is not None and order[pred[v]] >= 1]

    # -- the new unknowns -------------------------------------------------------------------------
    chains: dict[tuple, list[int]] = {}
    for v in range(len(sym)):
        chains.setdefault(base[v], []).append(v)
    demoted, extra, extra_names = [], [], []
    for b, chain in chains.items():
        chain.sort(key=lambda v: order[v])
        m = len(chain) - 1
        r = sum(1 for v in chain if v in dummies)
        assert all(v in dummies for v in chain[m - r + 1:]), "dummy derivatives are the top of their chain"
        kept_states = m - r  # chain[0 .. kept_states - 1] stay states
        if b[0] == "x":
            if kept_states > 1:
                raise IndexReductionError(
                    f"index reduction would make {name[chain[1]]} a state (the constraints need a second derivative of "
                    f"{state_names[b[1]]} that no dummy derivative takes): not supported")
            if kept_states == 0:
                demoted.append(b[1])
                extra.extend(sym[v] for v in chain[1:])
                extra_names.extend(name[v] for v in chain[1:])
            else:
                extra.extend(sym[v] for v in chain[2:])
                extra_names.extend(name[v] for v in chain[2:])
        else:
            if kept_states > 0:
                raise IndexReductionError(
                    f"index reduction would make the algebraic variable {name[chain[0]]} a state: not supported")
            extra.extend(sym[v] for v in chain[1:])
            extra_names.extend(name[v] for v in chain[1:])
    counts = {}
    for e in range(n_original, len(eqs)):
        where = _where(eq_origin[e])
        counts[where] = max(counts.get(where, 0), eq_order[e])
    differentiated = [f"{w} ({k} time{'s' if k > 1 else ''})" for w, k in counts.items()]
    return Reduced(eqs, eq_origin, sorted(demoted), extra, extra_names, differentiated,
                   sorted(name[v] for v in dummies))
