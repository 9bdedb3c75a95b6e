"""Relations at events: their event indicators, their value on a threshold, time events.

A relation ``a op b`` on continuous-time quantities is held in a slot of the discrete
state ``d`` and changes only at events. Its event indicator is ``a - b`` for ``>`` and
``<=``, ``b - a`` for ``<`` and ``>=``, so that ``(z > 0)`` is the relation (``>``,
``<``) or its negation (``>=``, ``<=``).

**On the threshold.** An importer may stop exactly where ``z = 0`` (FMPy's CVODE locates
``T > 22`` at T = 22.0). The strict relation would keep its old value there, the indicator
would start the next stretch at 0, and CVODE reports no root for an indicator that only
leaves 0: the relation would never change again. So at an event (not at the
initialization), a relation whose indicator is zero (within THRESHOLD_TOLERANCE of its
operands' size) takes the value of the side its indicator moves to, the sign of dz/dt
(the rule :mod:`ip3d.fmus.symbolic` uses for ``floor`` and ``ceil``). The rate is taken with
the relation held true and held false: where the two disagree (the relation's own value
decides the direction: sliding, as Coulomb friction at v = 0) or the rate is zero, the
relation keeps its strict value.

**Time events.** A relation that is affine in ``time`` with a slope and an offset of
parameters and discrete values only (``time > 0.5``, ``time >= t1 + 0.25`` with a discrete
``t1``) is no event indicator: it changes at its threshold ``t* = -offset/slope``, which
the event update gives as the next event time (``nextEventTime`` in Model Exchange), so
that the importer lands on it exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["Continuous", "Relation", "THRESHOLD_TOLERANCE", "indicator", "next_time_event", "relation_updates",
           "relation_value_at_event", "split_indicators", "strict_value", "time_threshold"]

# An indicator counts as zero (on the threshold) within this fraction of max(1, |a|, |b|).
THRESHOLD_TOLERANCE = 1e-12
# The shell's TIME_EVENT_TOLERANCE (fmus/shell/fmi2_shell.c): a time event within this
# fraction of max(1, |t|) after t is due at t (tests/test_events_at_thresholds.py checks
# that the two agree).
TIME_EVENT_WINDOW = 1e-12

_COMPARE = {"<": ca.lt, "<=": ca.le, ">": ca.gt, ">=": ca.ge}


@dataclass
class Relation:
    """A relation that is held between events: ``left op right``, its slot of d."""

    op: str
    left: ca.SX
    right: ca.SX
    slot: ca.SX


@dataclass
class Continuous:
    """The continuous part as the event stage needs it: the unknowns (derivatives first,
    then the algebraic variables) and their solution in (t, x, u, p, d), in the implicit
    form of ``loops`` (fmus/loops.py: the nonlinear loops' unknowns as symbols)."""

    time: ca.SX
    states: ca.SX
    inputs: ca.SX
    unknowns: ca.SX
    solution: ca.SX
    loops: object = None  # fmus.loops.Loops (None: no nonlinear loops)

    def rate(self, expr):
        """d expr/dt along the trajectory (d/dx der(x) + d/dt) of an implicit-form expression,
        resolved."""
        if self.loops is None:
            return ca.mtimes(ca.jacobian(expr, self.states), self.derivatives) + ca.jacobian(expr, self.time)
        return self.loops.rate(expr, self.states, self.derivatives, self.time)

    def resolve(self, expr):
        return expr if self.loops is None else self.loops.resolve(expr)

    def through_loops(self, expr) -> bool:
        return self.loops is not None and self.loops.depends(expr)

    @property
    def states_and_inputs(self):
        return ca.vertcat(self.states, self.inputs)

    @property
    def derivatives(self):
        n = self.states.numel()  # (CasADi's [:0] of a column is 1x0)
        return self.resolve(self.solution[:n]) if n else ca.SX(0, 1)


def relation_updates(relations, continuous: Continuous, d_slots, pre_slots, initial_flag) -> dict:
    """The new value of every relation's slot in an event pass: slot index -> expression.

    The direction on a threshold is taken at the values the pass starts from (pre(d)):
    with the values it computes, a direction that depends on the relation itself would
    go round in a circle (a relay's ``T < high`` at the switch-off).
    """
    d_now, pre_now = ca.vertcat(*d_slots), ca.vertcat(*pre_slots)
    updates = {}
    for relation in relations:
        z = indicator(relation.op, relation.left, relation.right)
        z_now = ca.substitute(z, continuous.unknowns, continuous.solution)
        rate = continuous.rate(z_now)
        rate = ca.substitute(rate, d_now, pre_now)
        k = next(i for i, slot in enumerate(d_slots) if ca.is_equal(slot, relation.slot))
        # a relation of a loop's unknowns is a state event (they may depend on the states)
        threshold = None if continuous.through_loops(z_now) else \
            time_threshold(z_now, continuous.time, continuous.states_and_inputs)
        on = None if threshold is None else time_on_threshold(*threshold, continuous.time)
        updates[k] = relation_value_at_event(relation, z, rate, pre_slots[k], initial_flag, on)
    return updates


def split_indicators(relations, continuous_form, time, states_and_inputs, through_loops=lambda z: False):
    """The state-event indicators (relations not purely of time), and ``(slope, offset)``
    of every relation that is a time event (:func:`time_threshold`). A relation for which
    ``through_loops`` holds (it depends on a nonlinear loop's unknowns) is a state event."""
    indicators, time_relations = [], []
    for relation in relations:
        raw = indicator(relation.op, relation.left, relation.right)
        z = continuous_form(raw)
        threshold = None if through_loops(raw) else time_threshold(z, time, states_and_inputs)
        if threshold is None:
            indicators.append(z)
        else:
            time_relations.append(threshold)
    return indicators, time_relations


def indicator(op: str, left, right):
    """The event indicator z of ``left op right``: (z > 0) flips exactly where the relation does."""
    return left - right if op in (">", "<=") else right - left


def strict_value(op: str, left, right):
    """The relation evaluated as written (1 or 0)."""
    return _COMPARE[op](left, right)


def _relation_of_side(op: str, positive):
    """The relation's value where (z > 0) is ``positive``."""
    return positive if op in (">", "<") else ca.logic_not(positive)


def relation_value_at_event(relation: Relation, z, rate, held, initial_flag, on_threshold=None):
    """The relation's new value in an event update.

    Parameters
    ----------
    relation : Relation
        The relation (its operands in the model's current values).
    z : SX
        Its indicator, in the same values.
    rate : SX
        dz/dt (1/s times the unit of z) at the values the event pass starts from
        (pre(d)); it may depend on the relation's own held value ``held``.
    held : SX
        The symbol of the relation's value at the start of the pass.
    initial_flag : SX
        The symbol of ``initial()``: during the initialization the strict value holds.
    on_threshold : SX, optional
        Whether the relation is on its threshold (default: ``|z|`` within
        THRESHOLD_TOLERANCE of its operands' size; a time event: its time within the
        shell's time-event window, :func:`time_on_threshold`).
    """
    strict = strict_value(relation.op, relation.left, relation.right)
    rate_true = ca.substitute(rate, held, ca.SX(1))
    rate_false = ca.substitute(rate, held, ca.SX(0))
    up = ca.logic_and(rate_true > 0, rate_false > 0)
    down = ca.logic_and(rate_true < 0, rate_false < 0)
    if on_threshold is None:
        scale = ca.fmax(1, ca.fmax(ca.fabs(relation.left), ca.fabs(relation.right)))
        on_threshold = ca.fabs(z) <= THRESHOLD_TOLERANCE * scale
    on_threshold = ca.logic_and(on_threshold, ca.logic_not(initial_flag))
    side = ca.if_else(up, _relation_of_side(relation.op, ca.SX(1)),
                      ca.if_else(down, _relation_of_side(relation.op, ca.SX(0)), strict))
    return ca.if_else(on_threshold, side, strict)


def time_threshold(z, time, others):
    """``(slope, offset)`` when ``z = slope*time + offset`` with both free of time and of
    ``others`` (the states and inputs), else None.

    ``z`` must already be in terms of time, states, inputs, parameters and discrete values
    (the algebraic variables substituted by their solution).
    """
    if not ca.depends_on(z, time) or (others.numel() and ca.depends_on(z, others)):
        return None
    slope = ca.jacobian(z, time)
    if ca.depends_on(slope, time):
        return None
    return slope, ca.substitute(z, time, ca.SX(0))


def _crossing(slope, offset):
    return -offset / ca.if_else(ca.eq(slope, 0), ca.SX(1), slope)


def _window(time):
    return TIME_EVENT_WINDOW * ca.fmax(1, ca.fabs(time))


def time_on_threshold(slope, offset, time):
    """Whether the relation of :func:`time_threshold` changes within the shell's
    time-event window of ``time`` (then it takes its value after the change now)."""
    return ca.logic_and(ca.ne(slope, 0), ca.fabs(_crossing(slope, offset) - time) <= _window(time))


def next_time_event(slope, offset, time):
    """The time the relation of :func:`time_threshold` changes next after ``time`` (beyond
    the shell's time-event window, within which it has changed already), or +inf."""
    crossing = _crossing(slope, offset)
    return ca.if_else(ca.logic_and(ca.ne(slope, 0), crossing > time + _window(time)), crossing, ca.SX(ca.inf))
