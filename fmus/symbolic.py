"""Back end: a :class:`~ip3d.fmus.flat.FlatModel` becomes CasADi expressions.

Continuous part. The equations that do not define a discrete variable are residuals
``lhs - rhs = 0`` in the unknowns (state derivatives and Real algebraic variables). They are
sorted into blocks (block lower triangular form, from CasADi's Dulmage-Mendelsohn
decomposition of the incidence) and every block is solved symbolically: a block linear in
its unknowns is solved exactly; a block nonlinear in its unknowns is an algebraic loop,
reported as :class:`ModelStructureError` naming its equations.

Discrete part. Every variable that changes only at events (Integer, Boolean,
enumeration, ``discrete`` and Reals assigned in a ``when`` clause) is a slot of the
discrete state ``d``, next to internal slots: the held value of every relation that can
generate a state event, the value of every when-condition, a tick counter per
``sample()``. Between events the model sees ``d`` as constants; at an event the shell
calls ``event_update`` until ``d`` stops changing (the event iteration), which also gives
the reinitialised states and the next time event.

The result, :class:`SymbolicModel`::

    der(x) = f(t, x, u, p, d)   z = h(t, x, u, p, d)   indicators = g(t, x, u, p, d)
    (d+, x+, t_next) = e(t, x, u, p, pre(d), initial)       x(t0) = x0(p, x_start)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ip3d.fmus import discrete_init, events
from ip3d.fmus.flat import Equation, FlatModel, FlatModelError, Statement, Variable, referenced_names
from ip3d.fmus.loops import LOOP_TOLERANCE, Loops

__all__ = ["ModelStructureError", "ScalarVariable", "SymbolicModel", "build_symbolic"]


class ModelStructureError(Exception):
    """The model cannot be turned into an FMU by this back end (names what and where)."""


# Categories of Real scalars, in the order of their value references.
CATEGORIES = ("parameter", "calculated_parameter", "state", "derivative", "input", "algebraic", "discrete_real")

# Sample ticks: an event at t counts as the tick start + k*interval when t is within this
# fraction of the interval before it (the integrators land on the tick itself).
SAMPLE_TICK_TOLERANCE = 1e-9

# the "constraints differentiated" of a fixed start on a variable that is no state at all
NOT_A_STATE = "none (it is not a state)"

# A redundant initial condition (a demoted state's fixed start that the others determine)
# holds when |value - start| <= this x (1 + |value|): above the initialization's Newton
# tolerance (1e-10 of its first residual), far below any start a user sets apart.
INIT_CHECK_TOLERANCE = 1e-8


@dataclass
class ScalarVariable:
    """One scalar of the model as the FMU exposes it."""

    name: str
    category: str
    unit: str = ""
    quantity: str = ""
    description: str = ""
    start: float | None = None  # literal start value (None: calculated at initialization)
    is_output: bool = False  # a top-level output of the model
    state_of: str | None = None  # for a derivative: the name of its state
    minimum: float | None = None
    maximum: float | None = None
    type: str = "Real"  # "Real", "Integer", "Boolean" or "enum:<type>"
    start_is_guess: bool = False  # a state solved by the initialization system
    nominal: float | None = None  # a state's nominal attribute at the parameters' defaults
    structural: bool = False  # a non-Real parameter rumoca evaluated into the structure: a constant
    area: str = ""  # for non-Real variables: "parameter", "input" or "discrete"
    index: int = 0  # for non-Real variables: the index in p, u or d

    @property
    def fmi_type(self) -> str:
        if self.type.startswith("enum:"):
            return "Enumeration"
        return self.type


@dataclass
class SymbolicModel:
    """The model in CasADi SX, and the description of every scalar."""

    name: str
    description: str
    time: ca.SX
    states: ca.SX
    inputs: ca.SX  # Real inputs first, then the others
    parameters: ca.SX  # independent parameters: Real first, then the others
    state_start: ca.SX  # symbols standing for the settable start values of the states
    derivatives: ca.SX  # f(t, x, u, p, d)
    algebraics: ca.SX  # h(t, x, u, p, d), Real
    calculated_parameters: ca.SX  # of p
    initial_states: ca.SX  # of p and state_start
    discrete: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    pre_discrete: ca.SX = field(default_factory=lambda: ca.SX(0, 1))  # event_update's d argument
    initial_flag: ca.SX = field(default_factory=lambda: ca.SX.sym("initial_flag"))
    indicators: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    discrete_update: ca.SX = field(default_factory=lambda: ca.SX(0, 1))  # of t, x, u, p, pre(d), initial
    reinit_states: ca.SX | None = None  # of the same
    next_event_time: ca.SX = field(default_factory=lambda: ca.SX(ca.inf))
    discrete_start: list[float] = field(default_factory=list)
    # the initialization system: residuals in the states without fixed = true (Newton in the shell)
    init_residual: ca.SX = field(default_factory=lambda: ca.SX(0, 1))  # of t, x, u, p, d
    init_jacobian: ca.SX = field(default_factory=lambda: ca.SX(0, 0))  # d init_residual / d x[free]
    # d (derivatives, algebraics) / d (states, Real inputs), sparse; None: codegen differentiates
    jacobian: ca.SX | None = None
    init_unknown_states: list[int] = field(default_factory=list)  # state index of each unknown
    init_unknown_parameters: list[int] = field(default_factory=list)  # p index of each fixed = false parameter
    # assert(): conditions of t, x, u, p, d (1 holds) with their messages and levels
    assert_conditions: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    assert_messages: list[str] = field(default_factory=list)
    assert_warning: list[bool] = field(default_factory=list)
    # redundant initial conditions (a demoted state's fixed start the others determine):
    # conditions of t, x, u, p, d (1 holds) checked once at the initialization, with messages
    init_check_conditions: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    init_check_messages: list[str] = field(default_factory=list)
    variables: dict[str, list[ScalarVariable]] = field(default_factory=dict)
    non_real: list[ScalarVariable] = field(default_factory=list)  # Integer/Boolean/enumeration
    enumerations: dict[str, list[tuple[str, str]]] = field(default_factory=dict)
    n_real_inputs: int = 0
    # the nonlinear loops' guess (an input of every function but ``initial``: the shell's warm
    # start, fmus/loops.py), its values before the first solve, and the loops' solutions
    # (of t, x, u, p, d and the guess) that the shell keeps as the next guess
    loop_guess: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    loop_start: list[float] = field(default_factory=list)
    loop_values: ca.SX = field(default_factory=lambda: ca.SX(0, 1))

    def of(self, category: str) -> list[ScalarVariable]:
        return self.variables[category]

    @property
    def scalars(self) -> list[ScalarVariable]:
        """All Real scalars in value-reference order."""
        return [v for c in CATEGORIES for v in self.variables[c]]

    reals = scalars

    @property
    def real_inputs(self) -> ca.SX:
        return self.inputs[:self.n_real_inputs]

    @property
    def non_real_parameters(self) -> list[ScalarVariable]:
        return [v for v in self.non_real if v.area == "parameter"]

    @property
    def non_real_inputs(self) -> list[ScalarVariable]:
        return [v for v in self.non_real if v.area == "input"]

    @property
    def fmi_integers(self) -> list[ScalarVariable]:
        return [v for v in self.non_real if v.fmi_type in ("Integer", "Enumeration")]

    @property
    def fmi_booleans(self) -> list[ScalarVariable]:
        return [v for v in self.non_real if v.fmi_type == "Boolean"]

    def counts(self) -> dict[str, int]:
        counts = {c: len(self.variables[c]) for c in CATEGORIES}
        counts["parameter_all"] = self.parameters.numel()
        counts["input_all"] = self.inputs.numel()
        counts["algebraic_all"] = counts["algebraic"]
        counts["discrete"] = self.discrete.numel()
        counts["event_indicator"] = self.indicators.numel()
        return counts


_UNARY = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "asin": ca.asin, "acos": ca.acos,
    "atan": ca.atan, "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh, "exp": ca.exp,
    "log": ca.log, "log10": lambda a: ca.log(a) / math.log(10), "sqrt": ca.sqrt,
    "abs": ca.fabs, "sign": ca.sign, "transpose": lambda a: a.T, "sum": lambda a: ca.sum1(ca.sum2(a)),
    "product": lambda a: _product(a), "diagonal": lambda a: ca.diag(a), "skew": lambda a: ca.skew(a),
    "scalar": lambda a: a[0, 0], "vector": lambda a: ca.vec(a), "symmetric": lambda a: ca.triu(a) + ca.triu(a, False).T,
}

# Functions that are discontinuous: with a continuous-time argument they would need events
# (Modelica 3.4, 3.7.1), which the back end generates only for relations.
_EVENT_FUNCTIONS = ("floor", "ceil", "integer", "div", "mod", "rem")
# Refused outright, with the reason.
_REFUSED = {
    "delay": "delay() needs a history buffer, which the FMU shell does not keep",
    "terminal": "terminal() is not supported",
    "semiLinear": "semiLinear() is not supported",
    "ndims": "ndims() is not supported",
    "matrix": "matrix() is not supported",
}


# How deep two expressions are compared node by node before they count as different (a
# deeper pair gets two slots: redundant, never wrong).
SAME_EXPRESSION_DEPTH = 200


def _same_expression(a, b) -> bool:
    """Whether two SX expressions are the same graph: symbols by identity, numbers by their
    exact value (never by their printed text, which CasADi rounds to 6 digits)."""
    return a.shape == b.shape and bool(ca.is_equal(a, b, SAME_EXPRESSION_DEPTH))


def _one_based(indices, size):
    """The first of the 0-based ``indices`` outside 0..size-1 (else the first), 1-based."""
    outside = [i for i in indices if not 0 <= i < size]
    return (outside or indices)[0] + 1


def _product(a):
    result = ca.SX(1)
    for k in range(a.numel()):
        result = result * a[k]
    return result


def _elements(shape):
    """1-based subscripts of an array in row-major order (``[()]`` for a scalar)."""
    if not shape:
        return [()]
    return [tuple(int(i) + 1 for i in index) for index in np.ndindex(*shape)]


def _scalar_name(name, index):
    return name + ("[" + ",".join(map(str, index)) + "]" if index else "")


@dataclass
class _Sample:
    start: ca.SX
    interval: ca.SX
    counter: ca.SX  # slot of d: ticks done
    value: ca.SX  # symbol standing for sample() during an event update


class _Evaluator:
    """Evaluates expression tuples to CasADi SX with a symbol table of variables."""

    def __init__(self, model: FlatModel, time):
        self.model = model
        self.symbols = {}  # name -> SX of the variable's shape (vectors as columns)
        self.pre_symbols = {}  # discrete name -> SX of pre(name)
        self.derivative_symbols = {}  # state name -> SX of der(state)
        self.time = time
        self.continuous_time = ca.SX(0, 1)  # symbols whose change between events needs events
        self.relations: list[events.Relation] = []
        self.samples: list[_Sample] = []
        self.held_integers: list[tuple] = []  # (d slot, its new value) of floor() & co.
        self.new_slot = None  # callback: name -> fresh d-slot symbol
        self.no_event = 0
        self.initial_symbol = ca.SX.sym("initial()")
        self.location = None
        self.text = ""
        self.call_depth = 0
        self.homotopies: list[tuple] = []  # (location, text) of homotopy() with a simplified model of its own
        # assert() statements of the functions called: (condition, message, level, location, text),
        # the condition already true where its branch of the algorithm was not taken
        self.function_asserts: list[tuple] = []

    def fail(self, message):
        raise FlatModelError(message, self.location, self.text)

    def __call__(self, expr):
        kind = expr[0]
        if kind == "num":
            return ca.SX(expr[1])
        if kind == "bool":
            return ca.SX(1.0 if expr[1] else 0.0)
        if kind == "enum":
            return ca.SX(float(expr[2]))
        if kind == "str":
            self.fail("a string is used where a number is expected")
        if kind == "time":
            return self.time
        if kind == "ref":
            return self.reference(expr[1], expr[2])
        if kind == "neg":
            return -self(expr[1])
        if kind == "not":
            return ca.logic_not(self(expr[1]))
        if kind == "bin":
            return self.binary(expr[1], expr[2], expr[3])
        if kind == "if":
            result = self(expr[2])
            for condition, value in reversed(expr[1]):
                then = self(value)
                if then.shape != result.shape and not (then.is_scalar() or result.is_scalar()):
                    self.fail(f"the branches of an if-expression have shapes {then.shape} and {result.shape}")
                result = ca.if_else(self(condition), then, result)
            return result
        if kind == "array":
            items = [self(item) for item in expr[1]]
            if not items:
                self.fail("empty arrays are not supported")
            if all(i.is_scalar() for i in items):
                return ca.vertcat(*items)
            if all(i.is_column() for i in items) and len({i.shape for i in items}) == 1:
                return ca.horzcat(*items).T
            self.fail("arrays of more than two dimensions are not supported")
        if kind == "hcat":
            return ca.horzcat(*[self(item) for item in expr[1]])
        if kind == "vcat":
            parts = [self(item) for item in expr[1]]
            return ca.vertcat(*parts)
        if kind == "range":
            start, step, stop = (self.constant(e, "a range bound") for e in expr[1:])
            if step == 0:
                self.fail("a range with step 0")
            values = np.arange(start, stop + step * 0.5, step) if (stop - start) * step >= 0 else []
            return ca.SX(ca.DM(list(values)))
        if kind == "call":
            return self.call(expr[1], expr[2])
        if kind == "fcall":  # ("fcall", f, args, k): its output k (fmus/initial_parameters.py)
            outputs = self.function_call(expr[1], expr[2])
            return outputs[expr[3] if len(expr) > 3 else 0]
        if kind == "fcall_output":  # the k-th result of a call (k from 0)
            outputs = self.function_call(expr[2], expr[3])
            if expr[1] >= len(outputs):
                self.fail(f"{expr[2]}() has {len(outputs)} outputs")
            return outputs[expr[1]]
        if kind == "element":  # the k-th of n elements (an array equation split by _split_discrete_arrays)
            value = ca.vec(self(expr[1]))
            if value.numel() != expr[3]:
                self.fail(f"the two sides have {expr[3]} and {value.numel()} elements")
            return value[expr[2]]
        if kind == "tuple":
            self.fail("a tuple is used where one value is expected")
        self.fail(f"unsupported expression {kind!r}")

    def constant(self, expr, what):
        value = self(expr)
        if ca.symvar(value) or not value.is_scalar():
            self.fail(f"{what} must be a constant scalar")
        return float(ca.evalf(value))

    def reference(self, name, subscripts):
        if name not in self.symbols:
            self.fail(f"unknown variable {name!r}")
        value = self.symbols[name]
        return self.subscripted(value, name, subscripts)

    def subscripted(self, value, name, subscripts):
        """``name[subscripts]``: each subscript a constant Integer, a constant range or
        ``:``; a scalar subscript drops its dimension (``A[2, 2:3]`` is a vector)."""
        if not subscripts:
            return value
        if len(subscripts) > 2:
            self.fail(f"{len(subscripts)} subscripts of {name}: arrays of more than two dimensions are not supported")
        rows, cols = value.shape
        sizes = (rows,) if len(subscripts) == 1 else (rows, cols)
        picks = [self.subscript_indices(sub, name, size) for sub, size in zip(subscripts, sizes)]
        if any(isinstance(indices, tuple) for indices, _ in picks):
            return self.computed_element(value, name, picks)
        if len(picks) == 1:
            (indices, scalar), = picks
            if any(not 0 <= i < rows for i in indices):
                self.fail(f"subscript {_one_based(indices, rows)} of {name} is outside 1..{rows}")
            if value.is_column():
                return value[indices[0]] if scalar else value[indices]
            return value[indices[0], :].T if scalar else value[indices, :]
        (row_indices, row_scalar), (col_indices, col_scalar) = picks
        if any(not 0 <= i < rows for i in row_indices) or any(not 0 <= j < cols for j in col_indices):
            self.fail(f"subscript [{_one_based(row_indices, rows)},{_one_based(col_indices, cols)}] of {name} "
                      f"is outside its shape {rows}x{cols}")
        selected = value[row_indices, col_indices]
        if row_scalar and not col_scalar:
            return selected.T  # a row of a matrix is a vector (a column here)
        return selected

    def computed_element(self, value, name, picks):
        """``name[i]`` or ``name[i, j]`` with an index a function computes: the element it
        selects (an if over the indices), NaN outside the array (a result that is not finite
        stops the FMU)."""
        if not all(scalar for _, scalar in picks):
            self.fail(f"a slice of {name} with an index computed in a function is not supported")
        rows, cols = value.shape
        if len(picks) == 1 and not value.is_column():
            self.fail(f"a row of {name} with an index computed in a function is not supported")
        axes = [list(range(rows))] if len(picks) == 1 else [list(range(rows)), list(range(cols))]
        choices = []
        for (indices, _), axis in zip(picks, axes):
            if isinstance(indices, tuple):
                choices.append([(ca.eq(indices[1], k + 1), k) for k in axis])
            else:
                if not 0 <= indices[0] < len(axis):
                    self.fail(f"subscript {indices[0] + 1} of {name} is outside 1..{len(axis)}")
                choices.append([(None, indices[0])])
        result = ca.SX(float("nan"))
        for row_test, i in reversed(choices[0]):
            if len(choices) == 1:
                element = value[i]
            else:
                element = ca.SX(float("nan"))
                for col_test, j in reversed(choices[1]):
                    element = value[i, j] if col_test is None else ca.if_else(col_test, value[i, j], element)
            result = element if row_test is None else ca.if_else(row_test, element, result)
        return result

    def subscript_indices(self, sub, name, size):
        """0-based indices of one subscript and whether it is a scalar (drops its dimension)."""
        if sub[0] == "colon":
            return list(range(size)), False
        number = self(sub)
        if self.call_depth > 0 and ca.symvar(number) and number.is_scalar():
            return ("computed", number), True  # in a function: an index computed there
        if ca.symvar(number) or not (number.is_scalar() or number.is_column()):
            self.fail(f"subscript of {name} must be a constant, a range of constants or ':' (or a for-loop index)")
        values = np.array(ca.evalf(number)).ravel()
        if len(values) == 0:
            self.fail(f"an empty range subscript of {name}")
        return [int(round(float(v))) - 1 for v in values], number.is_scalar()

    def binary(self, op, left_expr, right_expr):
        if op in ("<", "<=", ">", ">="):
            return self.relation(op, self(left_expr), self(right_expr))
        a, b = self(left_expr), self(right_expr)
        if op in ("+", "-", ".+", ".-"):
            if a.shape != b.shape and not (a.is_scalar() or b.is_scalar()) and op in ("+", "-"):
                self.fail(f"'{op}' of arrays of shapes {a.shape} and {b.shape}")
            return a + b if op in ("+", ".+") else a - b
        if op == "*":
            if a.is_scalar() or b.is_scalar():
                return a * b
            if a.is_column() and b.is_column():
                if a.shape != b.shape:
                    self.fail(f"scalar product of vectors of sizes {a.numel()} and {b.numel()}")
                return ca.dot(a, b)  # vector * vector is the scalar product in Modelica
            if a.is_column():  # vector * matrix: the vector is a row here
                if a.numel() != b.shape[0]:
                    self.fail(f"vector of size {a.numel()} times a {b.shape[0]}x{b.shape[1]} matrix")
                return ca.mtimes(a.T, b).T
            if a.shape[1] != b.shape[0]:
                self.fail(f"product of a {a.shape[0]}x{a.shape[1]} and a {b.shape[0]}x{b.shape[1]} array")
            return ca.mtimes(a, b)
        if op == ".*":
            return self.elementwise(op, a, b, lambda x, y: x * y)
        if op in ("/", "./"):
            if op == "/" and not b.is_scalar():
                self.fail("division by an array (use ./ for elementwise division)")
            return self.elementwise(op, a, b, lambda x, y: x / y)
        if op == ".^":
            return self.elementwise(op, a, b, lambda x, y: x ** y)
        if op == "^":
            if a.is_scalar() and b.is_scalar():
                return a ** b
            if not b.is_scalar():
                self.fail("the exponent of '^' must be a scalar")
            if a.shape[0] != a.shape[1]:
                self.fail(f"'^' of a non-square {a.shape[0]}x{a.shape[1]} array (use .^ for elementwise powers)")
            power = self.constant(right_expr, "the exponent of a matrix power")
            if power != int(power) or power < 0:
                self.fail("the exponent of a matrix power must be a non-negative Integer")
            result = ca.SX.eye(a.shape[0])
            for _ in range(int(power)):
                result = ca.mtimes(result, a)
            return result
        if op in ("==", "<>"):
            if not (a.is_scalar() and b.is_scalar()):
                self.fail(f"'{op}' of arrays")
            if ca.depends_on(ca.vertcat(a, b), self.continuous_time) and not self.no_event:
                self.fail(f"'{op}' of continuous-time Real expressions is not allowed (Modelica 3.5)")
            return ca.eq(a, b) if op == "==" else ca.ne(a, b)
        if op in ("and", "or"):
            return (ca.logic_and if op == "and" else ca.logic_or)(a, b)
        self.fail(f"unsupported operator {op}")

    def elementwise(self, op, a, b, f):
        if a.shape != b.shape and not (a.is_scalar() or b.is_scalar()):
            self.fail(f"'{op}' of arrays of shapes {a.shape} and {b.shape}")
        return f(a, b)

    def relation(self, op, a, b):
        compare = {"<": ca.lt, "<=": ca.le, ">": ca.gt, ">=": ca.ge}[op]
        if not (a.is_scalar() and b.is_scalar()):
            self.fail(f"relation '{op}' of arrays")
        if self.no_event or self.new_slot is None or not ca.depends_on(ca.vertcat(a, b), self.continuous_time):
            return compare(a, b)
        for existing in self.relations:
            if existing.op == op and _same_expression(existing.left, a) and _same_expression(existing.right, b):
                return existing.slot
        slot = self.new_slot(f"relation({self.text or op})")
        self.relations.append(events.Relation(op, a, b, slot))
        return slot

    def call(self, function, args):
        if function == "der":
            if len(args) != 1 or args[0][0] != "ref" or args[0][1] not in self.derivative_symbols:
                self.fail("der() is supported only of a state variable (write der(x) for a variable x)")
            name, subscripts = args[0][1], args[0][2]
            return self.subscripted(self.derivative_symbols[name], name, subscripts)
        if function == "pre":
            if len(args) != 1 or args[0][0] != "ref":
                self.fail("pre() is supported only of a variable")
            name, subscripts = args[0][1], args[0][2]
            if name in self.pre_symbols:
                return self.subscripted(self.pre_symbols[name], name, subscripts)
            return self.reference(name, subscripts)  # pre of a continuous variable: its value now
        if function == "edge":
            value = self(args[0])
            return ca.logic_and(value, ca.logic_not(self.call("pre", args)))
        if function == "change":
            value = self(args[0])
            return ca.ne(value, self.call("pre", args))
        if function == "initial":
            return self.initial_symbol
        if function == "noEvent":
            self.no_event += 1
            try:
                return self(args[0])
            finally:
                self.no_event -= 1
        if function == "smooth":
            return self(args[1])
        if function == "homotopy":
            if len(args) > 1 and args[1] != args[0]:
                self.homotopies.append((self.location, self.text))
            return self(args[0])
        if function == "sample":
            return self.sample(args)
        if function in _REFUSED:
            self.fail(_REFUSED[function])
        if function == "reinit":
            self.fail("reinit() is allowed only inside a when clause")
        values = [self(a) for a in args]
        if function in _EVENT_FUNCTIONS:
            if not self.no_event and ca.depends_on(ca.vertcat(*values), self.continuous_time):
                if self.new_slot is None:
                    self.fail(f"{function}() of a continuous-time expression here (an initial equation or an assert) "
                              f"would need events; use noEvent({function}(...))")
                return self.discontinuous(function, values, self.held_integer)
            return self.discontinuous(function, values)
        if function in _UNARY and len(values) == 1:
            return _UNARY[function](values[0])
        if function == "atan2" and len(values) == 2:
            return ca.atan2(values[0], values[1])
        if function in ("min", "max") and len(values) == 2:
            return (ca.fmin if function == "min" else ca.fmax)(values[0], values[1])
        if function in ("min", "max") and len(values) == 1:
            return (ca.mmin if function == "min" else ca.mmax)(values[0])
        if function in ("zeros", "ones", "fill"):
            fill_value = values[0] if function == "fill" else ca.SX(0 if function == "zeros" else 1)
            dims = [int(self.constant(a, f"a size of {function}()")) for a in (args[1:] if function == "fill" else args)]
            if not 1 <= len(dims) <= 2:
                self.fail(f"{function}() with {len(dims)} sizes")
            rows, cols = (dims + [1])[:2]
            return ca.repmat(fill_value, rows, cols)
        if function == "linspace":
            if len(values) != 3:
                self.fail("linspace(x1, x2, n) takes three arguments")
            count = self.constant(args[2], "the n of linspace(x1, x2, n)")
            if count != int(count) or count < 2:
                self.fail("the n of linspace(x1, x2, n) must be an Integer >= 2")
            start, stop = values[0], values[1]
            if not (start.is_scalar() and stop.is_scalar()):
                self.fail("the x1 and x2 of linspace(x1, x2, n) must be scalars")
            n = int(count)
            return ca.vertcat(*[start + (stop - start) * k / (n - 1) for k in range(n)])
        if function == "cat":
            if len(values) < 2:
                self.fail("cat(k, a, b, ...) needs the dimension k and at least one array")
            dimension = self.constant(args[0], "the dimension k of cat(k, ...)")
            parts = values[1:]
            if dimension == 1:
                if len({p.shape[1] for p in parts}) != 1:
                    self.fail(f"cat(1, ...) of arrays with different numbers of columns: {[p.shape for p in parts]}")
                return ca.vertcat(*parts)
            if dimension == 2:
                if len({p.shape[0] for p in parts}) != 1:
                    self.fail(f"cat(2, ...) of arrays with different numbers of rows: {[p.shape for p in parts]}")
                return ca.horzcat(*parts)
            self.fail(f"cat({dimension:g}, ...): only dimensions 1 and 2 are supported")
        if function == "identity" and len(values) == 1:
            return ca.SX.eye(int(self.constant(args[0], "the size of identity()")))
        if function == "cross" and len(values) == 2:
            if values[0].numel() != 3 or values[1].numel() != 3:
                self.fail("cross() of vectors that are not of size 3")
            return ca.cross(values[0], values[1])
        if function == "outerProduct" and len(values) == 2:
            return ca.mtimes(values[0], values[1].T)
        if function == "size":
            shape = values[0].shape
            if len(values) == 2:
                return ca.SX(shape[int(self.constant(args[1], "the dimension of size()")) - 1])
            return ca.SX(ca.DM(list(shape)))
        self.fail(f"unsupported function {function}() with {len(values)} argument(s)")

    def discontinuous(self, function, values, integer_part=None):
        """floor, ceil, integer, div, mod, rem; with ``integer_part`` the integer is held
        between events (a continuous-time argument: Modelica 3.7.1)."""
        if integer_part is None:
            integer_part = lambda kind, a: {"floor": ca.floor, "ceil": ca.ceil,
                                            "trunc": lambda v: ca.sign(v) * ca.floor(ca.fabs(v))}[kind](a)
        if function in ("floor", "integer"):
            return integer_part("floor", values[0])
        if function == "ceil":
            return integer_part("ceil", values[0])
        a, b = values
        if function == "mod":
            return a - integer_part("floor", a / b) * b
        truncated = integer_part("trunc", a / b)
        if function == "div":
            return truncated
        if function == "rem":
            return a - truncated * b
        return a - truncated * b  # rem

    def held_integer(self, kind, a):
        """floor/ceil/trunc of a continuous-time ``a``, held in a d slot: relations with the
        integers next to it give the state events at which it changes."""
        slot = self.new_slot(f"{kind}({self.text})")
        self.held_integers.append((slot, kind, a))
        if kind == "floor":  # k <= a < k + 1
            self.relation(">=", a, slot)
            self.relation("<", a, slot + 1)
        elif kind == "ceil":  # k - 1 < a <= k
            self.relation(">", a, slot - 1)
            self.relation("<=", a, slot)
        else:  # trunc: [k, k + 1) above zero, (k - 1, k] below, (-1, 1) at zero
            self.relation(">", a, ca.if_else(slot > 0, slot, slot - 1) )
            self.relation("<", a, ca.if_else(slot < 0, slot, slot + 1) )
        return slot

    def sample(self, args):
        if len(args) != 2:
            self.fail("sample() needs two arguments (start, interval); clocked sample(u, clock) is not supported")
        start, interval = self(args[0]), self(args[1])
        if ca.depends_on(ca.vertcat(start, interval), self.continuous_time):
            self.fail("the start and interval of sample() must be parameters")
        if self.new_slot is None:
            self.fail("sample() is allowed only in when conditions")
        for existing in self.samples:
            if _same_expression(existing.start, start) and _same_expression(existing.interval, interval):
                return existing.value
        counter = self.new_slot(f"sample({self.text})")
        value = ca.SX.sym(f"sample#{len(self.samples)}")
        self.samples.append(_Sample(start, interval, counter, value))
        return value

    # -- user functions: the algorithm runs symbolically ---------------------------------------
    def function_call(self, name, args):
        function = self.model.functions.get(name)
        if function is None:
            self.fail(f"unknown function {name}()")
        if self.call_depth > 20:
            self.fail(f"function {name}() calls itself (recursion is not supported)")
        if len(args) > len(function.inputs):
            self.fail(f"{name}() takes {len(function.inputs)} arguments, got {len(args)}")
        values = [self(a) for a in args]
        env = {}
        for k, (arg_name, shape, default) in enumerate(function.inputs):
            if k < len(values):
                env[arg_name] = values[k]
            elif default is not None:
                env[arg_name] = self.in_function(env, default)
            else:
                self.fail(f"{name}(): argument {arg_name} is missing")
        for out_name, shape, default in function.outputs + function.locals:
            if default is not None:
                env[out_name] = self.in_function(env, default)
            elif shape:
                # an array assigned element by element: NaN where no element is assigned
                # (a result that is not finite stops the FMU, never a silent zero)
                dims = [int(d) if isinstance(d, int) else self._function_size(env, d, name, out_name) for d in shape]
                if len(dims) > 2:
                    self.fail(f"{name}(): {out_name} has more than two dimensions")
                env[out_name] = ca.SX(ca.DM.nan(dims[0], dims[1] if len(dims) > 1 else 1))
            else:
                env[out_name] = None
        self.call_depth += 1
        # relations in a function's algorithm are evaluated literally, without events (as
        # Modelica tools evaluate function bodies): a missed crossing cannot hold a stale value
        self.no_event += 1
        try:
            env = self.run(function.body, env, name)
        finally:
            self.call_depth -= 1
            self.no_event -= 1
        results = []
        for out_name, _, _ in function.outputs:
            if env.get(out_name) is None:
                self.fail(f"{name}(): output {out_name} is not assigned")
            results.append(env[out_name])
        return results

    def _function_size(self, env, expr, name, variable) -> int:
        value = self.in_function(env, expr)
        if ca.symvar(value) or not value.is_scalar():
            self.fail(f"{name}(): the size of {variable} must be known when it is called")
        number = float(ca.evalf(value))
        if not number.is_integer() or number < 0:
            self.fail(f"{name}(): the size of {variable} is {number}")
        return int(number)

    def _function_index(self, env, subscripts, name, variable, shape) -> tuple[int, int]:
        """The (row, column) of an element assignment ``v[i] := ...`` or ``v[i, j] := ...``."""
        indices = []
        for subscript in subscripts:
            value = self.in_function(env, subscript)
            if ca.symvar(value) or not value.is_scalar() or not float(ca.evalf(value)).is_integer():
                self.fail(f"{name}(): the index of {variable}[...] := must be a constant (a for loop's index)")
            indices.append(int(float(ca.evalf(value))))
        rows, cols = shape
        if len(indices) == 1 and cols == 1:
            indices.append(1)
        if len(indices) != 2 or not (1 <= indices[0] <= rows and 1 <= indices[1] <= cols):
            self.fail(f"{name}(): {variable}{list(indices)} is outside {variable}'s size {rows}x{cols}")
        return indices[0] - 1, indices[1] - 1

    def in_function(self, env, expr):
        saved = self.symbols
        self.symbols = {**saved, **{k: v for k, v in env.items() if v is not None}}
        try:
            return self(expr)
        finally:
            self.symbols = saved

    def _assign(self, env, target, value, name):
        """``v := value`` or ``v[i] := value`` (``i`` constant) into ``env``."""
        variable, subscripts = target[1], target[2]
        if not subscripts:
            env[variable] = value
            return
        current = env.get(variable)
        if current is None:
            self.fail(f"{name}(): {variable}[...] := needs the size of {variable} (declared with constant sizes "
                      f"or sizes of the inputs)")
        if not value.is_scalar():
            self.fail(f"{name}(): an element assignment {variable}[...] := takes a scalar")
        row, col = self._function_index(env, subscripts, name, variable, current.shape)
        updated = ca.SX(current)
        updated[row, col] = value
        env[variable] = updated

    def run(self, statements, env, name, guard=None):
        """Run a function's statements on ``env``; ``guard``: the condition under which
        they run (None: always), which an assert inside holds only where it is true."""
        env = dict(env)
        for statement in statements:
            kind = statement[0]
            if kind == "assert":
                condition = self.in_function(env, statement[1])
                if not condition.is_scalar():
                    self.fail(f"{name}(): the condition of an assert must be a scalar Boolean")
                holds = condition if guard is None else ca.logic_or(ca.logic_not(guard), condition)
                self.function_asserts.append((holds, statement[2], statement[3], statement[4], statement[5]))
            elif kind == "assign":
                self._assign(env, statement[1], self.in_function(env, statement[2]), name)
            elif kind == "for":
                _, index, range_expr, body = statement
                values = self.in_function(env, range_expr)
                if ca.symvar(values):
                    self.fail(f"{name}(): the range of a for loop must be known when it is called")
                saved = env.get(index)
                for value in np.array(ca.evalf(values)).ravel():
                    env[index] = ca.SX(float(value))
                    env = self.run(body, env, name, guard)
                env.pop(index, None)
                if saved is not None:
                    env[index] = saved
            elif kind == "while":
                # unrolled: as many rounds as the arrays it can walk have elements (and one
                # more), each an if of the loop's condition; a loop still running after them
                # is an error of the FMU (an assert), never a result cut short
                _, condition, body, location, text = statement
                rounds = 1 + sum(int(v.numel()) for v in env.values() if v is not None and not v.is_scalar())
                if rounds > 256:
                    self.fail(f"{name}(): a while loop over arrays of {rounds - 1} elements is not supported "
                              f"(it is unrolled)")
                for _ in range(rounds):
                    env = self.run([("if", [(condition, body)], [])], env, name, guard)
                env = self.run([("assert", ("not", condition), f"{name}(): a while loop did not end within "
                                f"{rounds} rounds", "error", location, text)], env, name, guard)
            elif kind == "call":
                _, called, args, targets = statement
                saved_symbols = self.symbols
                self.symbols = {**saved_symbols, **{k: v for k, v in env.items() if v is not None}}
                try:
                    results = self.function_call(called, args)
                finally:
                    self.symbols = saved_symbols
                if len(targets) > len(results):
                    self.fail(f"{name}(): {called}() has {len(results)} outputs, {len(targets)} are assigned")
                for target, value in zip(targets, results):
                    self._assign(env, target, value, name)
            elif kind == "if":
                # a branch whose condition is a constant false never runs (MSL's Bessel
                # coefficients: one branch per filter order, each sized for its order), and a
                # constant true one ends the chain (the branches after it never run)
                branches, otherwise, chosen_all = [], statement[2], []
                for condition, body in statement[1]:
                    chosen = self.in_function(env, condition)
                    if chosen.is_scalar() and not ca.symvar(chosen):
                        if float(ca.evalf(chosen)) == 0:
                            continue
                        otherwise = body
                        break
                    branches.append((condition, body))
                    chosen_all.append(chosen)

                def within(k):  # branch k runs when its condition holds and no earlier one does
                    parts = ([] if guard is None else [guard]) + [ca.logic_not(c) for c in chosen_all[:k]]
                    if k < len(chosen_all):
                        parts.append(chosen_all[k])
                    result = None
                    for part in parts:
                        result = part if result is None else ca.logic_and(result, part)
                    return result

                result = self.run(otherwise, env, name, within(len(branches)))
                for k in reversed(range(len(branches))):
                    chosen, body = chosen_all[k], branches[k][1]
                    taken = self.run(body, env, name, within(k))
                    merged = {}
                    for key in set(taken) | set(result):
                        a, b = taken.get(key), result.get(key)
                        if a is None and b is None:
                            merged[key] = None
                        elif a is None or b is None:
                            # assigned in one branch only (MSL's Bessel: alpha2 if not normalized):
                            # NaN where it is not, so that a read of it there stops the FMU
                            value = a if b is None else b
                            undefined = ca.SX(ca.DM.nan(*value.shape))
                            merged[key] = ca.if_else(chosen, a if a is not None else undefined,
                                                     b if b is not None else undefined)
                        elif a is b or _same_expression(a, b):
                            merged[key] = a  # unchanged by the if (an input's size stays a constant)
                        else:
                            merged[key] = ca.if_else(chosen, a, b)
                    result = merged
                env = result
            else:
                self.fail(f"{name}(): statement {kind} is not supported")
        return env


def _symbol_matrix(name, shape, prefix=""):
    """An SX of ``shape`` whose elements are fresh symbols named like FMI scalars."""
    if len(shape) > 2:
        raise ModelStructureError(f"{name}: arrays of more than two dimensions are not supported")
    rows, cols = (tuple(shape) + (1, 1))[:2]
    matrix = ca.SX(rows, cols)
    for index in _elements(shape):
        i = index[0] - 1 if index else 0
        j = index[1] - 1 if len(index) > 1 else 0
        matrix[i, j] = ca.SX.sym(prefix + _scalar_name(name, index))
    return matrix


def _flat_elements(matrix, shape):
    """The elements of an SX in the row-major order of :func:`_elements`."""
    out = []
    for index in _elements(shape):
        i = index[0] - 1 if index else 0
        j = index[1] - 1 if len(index) > 1 else 0
        out.append(matrix[i, j])
    return out


def _broadcast(value, variable: Variable, count: int, evaluator) -> list:
    """The scalar expressions of ``value`` for each element of ``variable`` (row-major)."""
    if value.is_scalar():
        return [value] * count
    if value.numel() != count:
        evaluator.fail(f"{variable.name} of shape {variable.shape} gets a value of shape {value.shape}")
    rows, cols = (tuple(variable.shape) + (1,))[:2]
    if len(variable.shape) == 2 and value.shape == (cols, rows) and rows != cols:
        evaluator.fail(f"{variable.name} of shape {variable.shape} gets a value of shape {value.shape}")
    return _flat_elements(ca.reshape(value, rows, cols) if value.shape != (rows, cols) else value, variable.shape)


def _is_interface(variable: Variable) -> bool:
    # inputs/outputs of sub-components are not the model's interface (dotted names)
    return "." not in variable.name


def _literals(evaluator, expr, variable: Variable, count: int):
    """The numbers of an expression free of variables, or None."""
    if expr is None:
        return [0.0] * count
    value = evaluator(expr)
    if ca.symvar(value):
        return None
    return [float(v) for v in _broadcast(ca.evalf(value), variable, count, evaluator)]


def _states_of(flat: FlatModel) -> list[str]:
    found = set()

    def visit(node):
        if isinstance(node, (tuple, list)):
            if len(node) == 3 and node[0] == "call" and node[1] == "der":
                found.update(arg[1] for arg in node[2] if arg and arg[0] == "ref")
            for item in node:
                visit(item)

    for equation in flat.equations:
        visit(equation.lhs)
        visit(equation.rhs)
    return [name for name in flat.variables if name in found]


def _when_targets(flat: FlatModel) -> dict[str, object]:
    """Variables assigned in when clauses -> the location of the first assignment."""
    targets = {}
    for clause in flat.whens:
        for _, statements in clause.branches:
            for statement in statements:
                if statement.kind == "assign":
                    targets.setdefault(statement.args[0][1], statement)
    return targets


def _derivative_unit(unit: str) -> str:
    if not unit:
        return ""
    if unit == "1":
        return "1/s"
    if unit.endswith("/s"):
        return unit + "2"
    if unit.endswith("/s2"):
        return unit[:-1] + "3"
    return unit + "/s"


def _resolve_bindings(symbols, bindings, parameters):
    """Express calculated parameters in the independent parameters (dependency order)."""
    if not symbols:
        return ca.SX(0, 1)
    names = [s.name() for s in symbols]
    exprs = [bindings[n] for n in names]
    vec = ca.vertcat(*symbols)
    values = ca.vertcat(*exprs)
    for _ in range(len(names) + 1):
        if not ca.depends_on(values, vec):
            return values
        values = ca.substitute(values, vec, values)
    cyclic = [n for n, e in zip(names, exprs) if ca.depends_on(e, vec)]
    raise ModelStructureError(f"cyclic parameter bindings: {', '.join(cyclic)}")


def _structural_values(flat, evaluator, kinds) -> dict[str, list[float]]:
    """The values of the structural parameters (rumoca evaluated them), those computed from
    others too (``n = integer(width) + 1``, MSL's ``Tpm = TpmOperational``, in any order of
    declaration): name -> the values of its elements. One that cannot be evaluated so is left
    out (refused where it is needed)."""
    pending = {name: v for name, v in flat.variables.items() if v.structural and kinds[name] == "parameter"}
    symbols, values, known = [], [], {}
    progress = True
    while pending and progress:
        progress = False
        for name, variable in list(pending.items()):
            expr = variable.binding if variable.binding is not None else variable.modifiers.get("start")
            evaluator.location, evaluator.text = variable.location, variable.name
            value = evaluator(expr) if expr is not None else ca.SX(0.0)
            if symbols:
                value = ca.substitute(value, ca.vertcat(*symbols), ca.vertcat(*values))
            if ca.symvar(value):
                continue
            count = len(_elements(variable.shape))
            numbers = [float(v) for v in _broadcast(ca.evalf(value), variable, count, evaluator)]
            known[name] = numbers
            symbols.extend(_flat_elements(evaluator.symbols[name], variable.shape))
            values.extend(numbers)
            del pending[name]
            progress = True
    return known


def _evaluate_nominals(nominals, vec, calculated, parameters) -> None:
    """Each state's nominal attribute as a number: at the parameters' defaults.

    FMI 2.0's nominal is fixed in modelDescription.xml, and importers scale their absolute
    tolerances by it (FMPy's CVODE: atol = rtol * nominal), as the shell's Dormand-Prince
    does; a parameter changed before a run does not rescale it. Its sign is dropped (MSL
    writes nominal = -TLoad for a torque that is negative); zero or a value that is not a
    finite parameter expression is refused.
    """
    defaults = ca.vertcat(*[v.start if v.start is not None else 0.0 for v in parameters]) \
        if parameters else ca.SX(0, 1)
    for scalar, expression, variable in nominals:
        value = ca.substitute(expression, vec["calculated_parameter"], calculated)
        value = ca.substitute(value, vec["parameter"], defaults)
        if ca.symvar(value):
            _fail_at(variable, f"the nominal of {scalar.name} must be a parameter expression")
        number = abs(float(ca.evalf(value)))
        if not (math.isfinite(number) and number > 0):
            _fail_at(variable, f"the nominal of {scalar.name} is {number} at the parameters' defaults "
                               f"(it must be finite and nonzero)")
        scalar.nominal = number


def _evaluate_guesses(guesses, vec, calculated, parameters) -> None:
    """The start of each fixed = false parameter given by an expression of parameters (MSL's
    SaturatingInductor: ``Ipar(start = Inom/10, fixed = false)``) as a number: its value at
    the parameters' defaults, Newton's first guess in the initialization (a guess: a parameter
    changed before a run does not move it). A guess from another such guess is evaluated after
    it; a start that is no parameter expression is refused."""
    pending = list(guesses)
    while pending:
        left = []
        defaults = ca.vertcat(*[v.start if v.start is not None else ca.SX.sym("unknown") for v in parameters]) \
            if parameters else ca.SX(0, 1)
        for scalar, expression, variable in pending:
            value = ca.substitute(expression, vec["calculated_parameter"], calculated)
            value = ca.substitute(value, vec["parameter"], defaults)
            if ca.symvar(value):
                left.append((scalar, expression, variable))
                continue
            number = float(ca.evalf(value))
            if not math.isfinite(number):
                _fail_at(variable, f"the start of {scalar.name} (fixed = false: Newton's first guess) is "
                                   f"{number} at the parameters' defaults")
            scalar.start = number
        if len(left) == len(pending):
            _fail_at(left[0][2], f"the start of {left[0][0].name} (fixed = false: Newton's first guess) must be "
                                 f"a constant or an expression of parameters")
        pending = left


def _fail_at(thing, message):
    raise FlatModelError(message, getattr(thing, "location", None), getattr(thing, "text", ""))


def build_symbolic(flat: FlatModel) -> SymbolicModel:
    """Turn a flat model into the SX functions of an FMU.

    Raises
    ------
    FlatModelError
        For a construct outside what the back end supports, with its ``.mo`` location.
    ModelStructureError
        When the model is structurally singular or contains a nonlinear algebraic loop.
    """
    time = ca.SX.sym("time")
    evaluator = _Evaluator(flat, time)
    state_names = _states_of(flat)
    when_targets = _when_targets(flat)

    # -- classify every variable ------------------------------------------------------------
    kinds = {}
    for variable in flat.variables.values():
        if variable.variability == "constant":
            kinds[variable.name] = "constant"
        elif variable.variability == "parameter":
            if variable.attribute("fixed") is False and not variable.is_real:
                _fail_at(variable, f"{variable.type} parameters with fixed = false ({variable.name}) are not supported")
            if variable.attribute("fixed") is False and not flat.initial_equations:
                _fail_at(variable, f"the parameter {variable.name} has fixed = false but the model has no initial "
                                   f"equations to determine it")
            kinds[variable.name] = "parameter"
        elif variable.name in state_names:
            if not variable.is_real or variable.variability == "discrete":
                _fail_at(variable, f"der() of the discrete-time variable {variable.name}")
            kinds[variable.name] = "state"
        elif _is_interface(variable) and variable.causality == "input":
            kinds[variable.name] = "input"
        elif not variable.is_real or variable.variability == "discrete" or variable.name in when_targets:
            kinds[variable.name] = "discrete"
        else:
            kinds[variable.name] = "algebraic"
        if variable.binding is not None and kinds[variable.name] == "input":
            _fail_at(variable, f"the input {variable.name} has a declaration equation")
    for name, statement in when_targets.items():
        if name not in flat.variables:
            _fail_at(statement, f"when clause assigns unknown variable {name}")
        if kinds[name] in ("parameter", "constant", "input", "state"):
            _fail_at(statement, f"a when clause assigns the {kinds[name]} {name}")

    pre_of_slot = {}  # d slot name -> the symbol of its pre() (event_update's d argument)

    def _pre_of(slot):
        key = slot.name()
        if key not in pre_of_slot:
            pre_of_slot[key] = ca.SX.sym(f"pre[{key}]")
        return pre_of_slot[key]

    # -- symbols ---------------------------------------------------------------------------
    d_slots, d_names, d_start = [], [], []  # symbols, names, start values of the discrete state

    def new_slot(label, start=0.0):
        symbol = ca.SX.sym(f"d#{len(d_slots)}:{label}"[:80])
        d_slots.append(symbol)
        d_names.append(label)
        d_start.append(start)
        return symbol

    for variable in flat.variables.values():
        kind = kinds[variable.name]
        if kind == "constant":
            continue
        evaluator.symbols[variable.name] = _symbol_matrix(variable.name, variable.shape)
    for name in state_names:
        evaluator.derivative_symbols[name] = _symbol_matrix(name, flat.variables[name].shape, "der:")
    # constants: their values, in dependency order
    pending = [v for v in flat.variables.values() if kinds[v.name] == "constant"]
    for _ in range(len(pending) + 1):
        left = []
        for variable in pending:
            evaluator.location, evaluator.text = variable.location, variable.name
            expr = variable.binding if variable.binding is not None else variable.modifiers.get("start")
            try:
                value = evaluator(expr) if expr is not None else None
            except FlatModelError:
                left.append(variable)
                continue
            if value is None or ca.symvar(value):
                _fail_at(variable, f"constant {variable.name} must have a constant value")
            evaluator.symbols[variable.name] = ca.SX(ca.evalf(value))
        if not left:
            break
        if len(left) == len(pending):
            _fail_at(left[0], f"the value of constant {left[0].name} cannot be evaluated")
        pending = left

    groups = {c: [] for c in CATEGORIES}
    group_symbols = {c: [] for c in CATEGORIES}
    non_real, non_real_parameter_symbols, non_real_input_symbols = [], [], []
    bindings = {}
    start_values = {}
    nominals = []  # (state scalar, its nominal expression, the variable) where one is given
    structural_values = _structural_values(flat, evaluator, kinds)
    computed_guesses = []  # (scalar, expression, variable): a fixed = false parameter's start from parameters

    def describe(variable, element, category, start=None, **extra):
        return ScalarVariable(
            name=_scalar_name(variable.name, element), category=category, unit=variable.unit,
            quantity=variable.quantity, description=variable.description, start=start,
            minimum=_literal_attribute(evaluator, variable, "min"),
            maximum=_literal_attribute(evaluator, variable, "max"), type=variable.type, **extra)

    def add_known(variable, category, elements, scalars, literals, non_real_symbols):
        """Parameters and inputs with literal values: Real ones in their category, the others
        (Integer, Boolean, enumeration) after them in p or u."""
        for index, symbol, value in zip(elements, scalars, literals):
            if variable.is_real:
                groups[category].append(describe(variable, index, category, value))
                group_symbols[category].append(symbol)
            else:
                non_real.append(describe(variable, index, category, value, area=category))
                non_real_symbols.append(symbol)

    discrete_vars = [v for v in flat.variables.values() if kinds[v.name] == "discrete"]
    # discrete Reals first (they have Real value references), then the others
    discrete_vars.sort(key=lambda v: 0 if v.is_real else 1)
    for variable in flat.variables.values():
        kind = kinds[variable.name]
        evaluator.location, evaluator.text = variable.location, variable.name
        elements = _elements(variable.shape)
        if kind in ("constant", "discrete"):
            continue
        scalars = _flat_elements(evaluator.symbols[variable.name], variable.shape)
        if kind == "parameter":
            expr = variable.binding if variable.binding is not None else variable.modifiers.get("start")
            literals = _literals(evaluator, expr, variable, len(elements))
            if literals is None and variable.structural:
                literals = structural_values.get(variable.name)
                if literals is None:
                    _fail_at(variable, f"the parameter {variable.name} shapes the model (rumoca evaluated it) but "
                                       f"this back end cannot evaluate its value from the other parameters")
            if variable.attribute("fixed") is False:
                # determined by the initial equations: its start (or binding) is the first guess
                guess = variable.modifiers.get("start") or variable.binding
                literals = _literals(evaluator, guess, variable, len(elements))
                computed = None
                if literals is None:  # a start computed from parameters: at their defaults
                    computed = _broadcast(evaluator(guess), variable, len(elements), evaluator)
                for k, (index, symbol) in enumerate(zip(elements, scalars)):
                    scalar = describe(variable, index, "parameter", None if literals is None else literals[k])
                    scalar.start_is_guess = True
                    groups["parameter"].append(scalar)
                    group_symbols["parameter"].append(symbol)
                    if computed is not None:
                        computed_guesses.append((scalar, computed[k], variable))
            elif literals is not None and variable.structural and variable.is_real:
                # its value shaped the model (sizes, ranges, branches): fixed, not settable
                for index, symbol, value in zip(elements, scalars, literals):
                    groups["calculated_parameter"].append(describe(variable, index, "calculated_parameter"))
                    group_symbols["calculated_parameter"].append(symbol)
                    bindings[symbol.name()] = ca.SX(value)
            elif literals is not None:
                add_known(variable, "parameter", elements, scalars, literals, non_real_parameter_symbols)
                if variable.structural:
                    for scalar in non_real[len(non_real) - len(elements):]:
                        scalar.structural = True
            else:
                if not variable.is_real:
                    _fail_at(variable, f"the {variable.type} parameter {variable.name} must have a literal value "
                                       f"(calculated non-Real parameters are not supported)")
                values = _broadcast(evaluator(expr), variable, len(elements), evaluator)
                for index, symbol, expression in zip(elements, scalars, values):
                    groups["calculated_parameter"].append(describe(variable, index, "calculated_parameter"))
                    group_symbols["calculated_parameter"].append(symbol)
                    bindings[symbol.name()] = expression
        elif kind == "state":
            start_expr = variable.modifiers.get("start")
            literals = _literals(evaluator, start_expr, variable, len(elements))
            expressions = None if literals is not None else _broadcast(evaluator(start_expr), variable, len(elements), evaluator)
            nominal_expr = variable.modifiers.get("nominal")
            nominal = None if nominal_expr is None else _broadcast(evaluator(nominal_expr), variable, len(elements), evaluator)
            for k, (index, symbol) in enumerate(zip(elements, scalars)):
                literal = literals[k] if literals is not None else None
                groups["state"].append(describe(variable, index, "state", literal,
                                                is_output=_is_interface(variable) and variable.causality == "output"))
                if nominal is not None:
                    nominals.append((groups["state"][-1], nominal[k], variable))
                group_symbols["state"].append(symbol)
                start_values[symbol.name()] = (literal, None if literal is not None else expressions[k])
            for index, symbol in zip(elements, _flat_elements(evaluator.derivative_symbols[variable.name], variable.shape)):
                groups["derivative"].append(ScalarVariable(
                    name=f"der({_scalar_name(variable.name, index)})", category="derivative",
                    unit=_derivative_unit(variable.unit), description=f"der({variable.description or variable.name})",
                    state_of=_scalar_name(variable.name, index)))
                group_symbols["derivative"].append(symbol)
        elif kind == "input":
            literals = _literals(evaluator, variable.modifiers.get("start"), variable, len(elements))
            if literals is None:
                _fail_at(variable, f"the start value of input {variable.name} must be a constant")
            add_known(variable, "input", elements, scalars, literals, non_real_input_symbols)
        else:
            for index, symbol in zip(elements, scalars):
                groups["algebraic"].append(describe(variable, index, "algebraic",
                                                    is_output=_is_interface(variable) and variable.causality == "output"))
                group_symbols["algebraic"].append(symbol)

    # discrete variables: their symbols are slots of d (replace the plain symbols)
    for variable in discrete_vars:
        evaluator.location, evaluator.text = variable.location, variable.name
        elements = _elements(variable.shape)
        literals = _literals(evaluator, variable.modifiers.get("start"), variable, len(elements))
        if literals is None:
            _fail_at(variable, f"the start value of the discrete variable {variable.name} must be a constant")
        matrix = ca.SX(*((tuple(variable.shape) + (1, 1))[:2]))
        pre = ca.SX(*matrix.shape)
        for k, index in enumerate(elements):
            i = index[0] - 1 if index else 0
            j = index[1] - 1 if len(index) > 1 else 0
            slot = new_slot(_scalar_name(variable.name, index), literals[k])
            matrix[i, j] = slot
            pre[i, j] = ca.SX.sym(f"pre({_scalar_name(variable.name, index)})")
            is_output = _is_interface(variable) and variable.causality == "output"
            if variable.is_real:
                groups["discrete_real"].append(describe(variable, index, "discrete_real", literals[k], is_output=is_output))
            else:
                non_real.append(describe(variable, index, "discrete", literals[k], area="discrete",
                                         index=len(d_slots) - 1, is_output=is_output))
        evaluator.symbols[variable.name] = matrix
        evaluator.pre_symbols[variable.name] = pre

    # initial equations pre(v) = c of discrete variables: the value of pre(v) at the
    # initialization, that is v's start in d (the others form the initialization system)
    n_variable_slots = len(d_slots)
    initial_equations, initial_assignments, discrete_initial, fixed_slots = _initial_discrete_values(
        flat, evaluator, d_slots, d_start, when_targets, kinds)
    for k, scalar in enumerate(groups["discrete_real"]):  # the first slots of d
        scalar.start = d_start[k]
    for scalar in non_real:
        if scalar.area == "discrete":
            scalar.start = d_start[scalar.index]
    for k, v in enumerate([v for v in non_real if v.area == "parameter"]):
        v.index = len(group_symbols["parameter"]) + k
    for k, v in enumerate([v for v in non_real if v.area == "input"]):
        v.index = len(group_symbols["input"]) + k

    vec = {c: ca.vertcat(*group_symbols[c]) if group_symbols[c] else ca.SX(0, 1)
           for c in CATEGORIES if c != "discrete_real"}
    parameters = ca.vertcat(vec["parameter"], *non_real_parameter_symbols)
    inputs = ca.vertcat(vec["input"], *non_real_input_symbols)
    evaluator.continuous_time = ca.vertcat(time, vec["state"], vec["derivative"], vec["algebraic"], inputs)
    evaluator.new_slot = new_slot
    calculated = _resolve_bindings(group_symbols["calculated_parameter"], bindings, vec["parameter"])
    _evaluate_guesses(computed_guesses, vec, calculated, groups["parameter"])
    _evaluate_nominals(nominals, vec, calculated, groups["parameter"])

    # -- split the equations: discrete definitions and continuous residuals ---------------------
    discrete_names = {v.name for v in discrete_vars}
    algebraic_names = {name for name, kind in kinds.items() if kind == "algebraic"}
    definitions = []  # (variable name, subscripts, value expr, equation)
    continuous = []
    # a declaration equation of a variable (Real f = -k*x) is an equation like any other
    declared = [Equation(("ref", v.name, ()), v.binding, v.location, f"{v.name} = ...")
                for v in flat.variables.values()
                if v.binding is not None and kinds[v.name] not in ("constant", "parameter")]
    for equation in _split_discrete_arrays(flat.equations + declared, discrete_names):
        target = _discrete_target(equation, discrete_names, when_targets, algebraic_names)
        if target is None:
            continuous.append(equation)
        else:
            definitions.append((target[0], target[1], target[2], equation))
    definitions = _orient_discrete_aliases(definitions, discrete_names, when_targets)
    defined = {}
    for name, subs, _, equation in definitions:
        if name in when_targets:
            _fail_at(equation, f"{name} is assigned in a when clause and defined by an equation too")
        defined.setdefault(name, equation)

    residuals, origins = [], []
    for equation in continuous:
        evaluator.location, evaluator.text = equation.location, equation.text
        for residual in _equation_residuals(evaluator, equation):
            residuals.append(residual)
            origins.append(equation)
    residual_vec = ca.vertcat(*residuals) if residuals else ca.SX(0, 1)
    unknowns = ca.vertcat(vec["derivative"], vec["algebraic"])
    if residual_vec.numel() != unknowns.numel():
        raise ModelStructureError(
            f"{flat.name}: {residual_vec.numel()} scalar equations for {unknowns.numel()} unknowns "
            f"(state derivatives and continuous algebraic variables)")
    residual_vec = ca.substitute(residual_vec, vec["calculated_parameter"], calculated)
    residual_vec, unknowns = _drop_vanished_states(residual_vec, groups, group_symbols, vec, start_values)
    evaluator.continuous_time = ca.vertcat(time, vec["state"], unknowns, inputs)
    names = [v.name for v in groups["derivative"] + groups["algebraic"]]
    # None: no start value (0.0 as a guess)
    guesses = [v.start for v in groups["derivative"]] + \
              [_literal_attribute(evaluator, flat.variables[_base_name(v.name)], "start") for v in groups["algebraic"]]
    demoted_fixed = []  # (symbol, start, name) of the states index reduction made algebraic, fixed = true
    if unknowns.numel() and ca.sprank(ca.jacobian(residual_vec, unknowns).sparsity()) < unknowns.numel():
        residual_vec, unknowns, origins, names, guesses, demoted_fixed = _reduce_index(
            flat, residual_vec, origins, unknowns, names, guesses, groups, group_symbols, vec, start_values,
            non_real, parameters, inputs, time)
        evaluator.continuous_time = ca.vertcat(time, vec["state"], unknowns, inputs)
    # fixed = true on a continuous variable that is not a state is the initial equation
    # v = start (MLS 8.6), as on a demoted state: never dropped (MSL's s1.s_rel(start = 0.5,
    # fixed = true) of a spring between masses)
    demoted_names = {name for _, _, name, _ in demoted_fixed}
    for scalar, symbol in zip(groups["algebraic"], group_symbols["algebraic"]):
        variable = flat.variables[_base_name(scalar.name)]
        if scalar.name in demoted_names or variable.attribute("fixed") is not True:
            continue
        start = _literal_attribute(evaluator, variable, "start")
        if start is None and not variable.shape and variable.modifiers.get("start") is not None:
            # a start computed from parameters (MSL's DC machines: wMechanical(start = wNominal))
            evaluator.location, evaluator.text = variable.location, variable.name
            start = evaluator(variable.modifiers["start"])
            if not start.is_scalar() or ca.depends_on(start, evaluator.continuous_time):
                start = None
        if start is None or variable.shape:
            _fail_at(variable, f"{variable.name} has fixed = true with a start that is neither a scalar literal nor a "
                               f"parameter expression (an initial equation of a variable that is not a state)")
        demoted_fixed.append((symbol, start, scalar.name, NOT_A_STATE))
    loops = Loops()
    # the implicit form (fmus/loops.py): the loops' unknowns stay symbols; every derivative is
    # taken in it (Loops.jacobian), then the loops' solutions are put in (Loops.resolve)
    implicit = _solve(residual_vec, unknowns, origins, names, guesses, loops, evaluator.homotopies, parameters)
    solution = loops.resolve(implicit)
    n_der = vec["derivative"].numel()
    n_alg = vec["algebraic"].numel()

    # -- the discrete part ---------------------------------------------------------------------
    slot_values = {}  # slot index -> new-value expression (current values as slot symbols)
    for name, subs, value_expr, equation in definitions:
        evaluator.location, evaluator.text = equation.location, equation.text
        variable = flat.variables[name]
        value = evaluator(value_expr)
        for slot, expression in _assigned_slots(evaluator, variable, subs, value):
            index = _slot_index(d_slots, slot)
            if index in slot_values:
                _fail_at(equation, f"{variable.name} has more than one defining equation")
            slot_values[index] = expression
    for name in discrete_names - set(defined) - set(when_targets):
        _fail_at(flat.variables[name], f"the discrete variable {name} has no equation")

    reinit = _when_clauses(flat, evaluator, new_slot, _pre_of, d_slots, state_names, group_symbols["state"],
                           initial_assignments,
                           slot_values)
    # relations: their new value is the relation evaluated now, on its threshold the value of
    # the side its indicator moves to (fmus/events.py)
    slot_values.update(events.relation_updates(
        evaluator.relations, events.Continuous(time, vec["state"], inputs, unknowns, implicit, loops),
        d_slots, [_pre_of(s) for s in d_slots], evaluator.initial_symbol))
    # sample counters
    tick_values = []
    for sample in evaluator.samples:
        counter = _pre_of(sample.counter)
        tick = sample.start + counter * sample.interval
        at_tick = ca.logic_and(ca.logic_not(evaluator.initial_symbol),
                               time >= tick - SAMPLE_TICK_TOLERANCE * sample.interval)
        slot_values[_slot_index(d_slots, sample.counter)] = counter + at_tick
        tick_values.append((sample.value, at_tick))

    # initial equations that determine pre values (fmus/discrete_init.py): their residuals,
    # and the hidden slot that tells the initialization's first pass (0 at the start, then 1)
    discrete_residuals, discrete_origins, first_pass_slot = [], [], None
    if discrete_initial:
        saved_slot, evaluator.new_slot = evaluator.new_slot, None  # relations here need no events
        try:
            for equation in discrete_initial:
                evaluator.location, evaluator.text = equation.location, equation.text
                for residual in _equation_residuals(evaluator, equation):
                    discrete_residuals.append(residual)
                    discrete_origins.append(equation)
        finally:
            evaluator.new_slot = saved_slot
        first_pass_slot = new_slot("the initialization's first pass", 0.0)
        slot_values[len(d_slots) - 1] = ca.SX(1)
    d = ca.vertcat(*d_slots) if d_slots else ca.SX(0, 1)
    pre_d = ca.vertcat(*[_pre_of(s) for s in d_slots]) if d_slots else ca.SX(0, 1)
    x = vec["state"]
    # continuous functions: the held values; pre() of a discrete variable is its value
    pre_symbols = [s for name in evaluator.pre_symbols for s in _flat_elements(evaluator.pre_symbols[name], flat.variables[name].shape)]
    pre_vec = ca.vertcat(*pre_symbols) if pre_symbols else ca.SX(0, 1)
    held_vec = ca.vertcat(*[evaluator.symbols[name][i, j] for name in evaluator.pre_symbols
                            for i, j in _positions(flat.variables[name].shape)]) if pre_symbols else ca.SX(0, 1)

    def implicit_form(expr):
        """The unknowns by their solution, the loops' unknowns as symbols (fmus/loops.py)."""
        expr = ca.substitute(expr, unknowns, implicit)
        return ca.substitute(expr, vec["calculated_parameter"], calculated)

    def continuous_values(expr):
        """An expression of the implicit form in the continuous functions' values."""
        expr = loops.resolve(expr)
        expr = ca.substitute(expr, pre_vec, held_vec)
        return ca.substitute(expr, evaluator.initial_symbol, ca.SX(0))

    def continuous_form(expr):
        return continuous_values(implicit_form(expr))

    derivatives = continuous_form(solution[:n_der])
    # floor() & co. of continuous-time arguments: their new value is the function now; on an
    # integer itself (an event located exactly there) the value on the side the argument
    # moves to, so that it agrees with the relation that changed
    integer_part = {"floor": ca.floor, "ceil": ca.ceil, "trunc": lambda v: ca.sign(v) * ca.floor(ca.fabs(v))}
    for slot, kind, a in evaluator.held_integers:
        a_now = ca.substitute(a, unknowns, implicit)
        rate = loops.rate(a_now, x, solution[:n_der], time)
        scale = ca.fmax(1, ca.fabs(a))
        on_integer = ca.fabs(a - ca.floor(a + 0.5)) <= 1e-12 * scale
        nudged = a + ca.if_else(on_integer, ca.sign(rate) * 1e-9 * scale, 0)
        slot_values[_slot_index(d_slots, slot)] = integer_part[kind](nudged)
    algebraics = continuous_form(solution[n_der:n_der + n_alg])
    unknown_sample = [s.value for s in evaluator.samples]
    for expr in [derivatives, algebraics] + [loop.residual for loop in loops]:
        if unknown_sample and ca.depends_on(expr, ca.vertcat(*unknown_sample)):
            raise ModelStructureError("sample() is used outside a when condition")
    # (z > 0) flips exactly where the relation does: a - b for > (z > 0 is the relation) and
    # <= (its negation), b - a for < and >=; at equality the class is that of the relation's
    # far side, so the event lands where the relation has changed
    # a relation of time against parameters and discrete values is a time event instead
    state_indicators, time_relations = events.split_indicators(
        evaluator.relations, continuous_form, time, ca.vertcat(x, inputs),
        lambda z: loops.depends(implicit_form(z)))
    indicators = ca.vertcat(*state_indicators) if state_indicators else ca.SX(0, 1)

    # event update: new slot values in terms of the current ones, resolved in dependency order
    new_values = ca.vertcat(*[slot_values.get(k, d_slots[k]) for k in range(len(d_slots))]) if d_slots else ca.SX(0, 1)
    reinit_values = ca.vertcat(*[ca.if_else(reinit[k][0], reinit[k][1], x[k]) if k in reinit else x[k]
                                 for k in range(x.numel())]) if x.numel() else ca.SX(0, 1)

    def event_form(expr):
        for value, at_tick in tick_values:
            expr = ca.substitute(expr, value, at_tick)
        expr = loops.resolve(implicit_form(expr))
        expr = ca.substitute(expr, pre_vec, _pre_of_vector(held_vec, d_slots, pre_d))
        return expr

    new_values = event_form(new_values)
    reinit_values = event_form(reinit_values)
    # current values: each slot's new value with those of the slots it depends on, once each in
    # dependency order (substituting the whole vector into itself composed it 2^n times, the
    # C code growing exponentially with a cycle); a slot of a cycle read before its own new
    # value is computed takes its pre value, and the cycle converges in the event iteration
    unresolved_new_values = new_values
    if d_slots:
        new_values = _resolve_current_values(new_values, d, pre_d)
        reinit_values = ca.substitute(reinit_values, d, new_values)
    next_times = []
    for sample in evaluator.samples:
        counter_new = new_values[_slot_index(d_slots, sample.counter)]
        next_times.append(ca.substitute(sample.start + counter_new * sample.interval, vec["calculated_parameter"], calculated))
    for slope, offset in time_relations:
        crossing = events.next_time_event(slope, offset, time)
        crossing = ca.substitute(event_form(crossing), d, new_values) if d_slots else crossing
        next_times.append(crossing)
    next_event_time = ca.SX(ca.inf)
    for t_next in next_times:
        next_event_time = ca.fmin(next_event_time, t_next)
    if discrete_residuals:
        residuals = [event_form(r) for r in discrete_residuals]
        candidates = [k for k in range(n_variable_slots) if k not in fixed_slots]
        solved = discrete_init.solve_initial_pre_values(
            discrete_origins, residuals, d, pre_d, unresolved_new_values, new_values, candidates,
            _components_in_dependency_order)
        first_pass = ca.logic_and(evaluator.initial_symbol, ca.logic_not(_pre_of(first_pass_slot)))
        new_values, reinit_values, next_event_time = discrete_init.first_pass_substitution(
            [new_values, reinit_values, next_event_time], solved, pre_d, first_pass)

    state_start = ca.vertcat(*[ca.SX.sym(f"start({v.name})") for v in groups["state"]]) if groups["state"] else ca.SX(0, 1)
    initial = []
    for k, scalar in enumerate(group_symbols["state"]):
        literal, expression = start_values[scalar.name()]
        initial.append(state_start[k] if literal is not None else expression)
    initial_states = ca.vertcat(*initial) if initial else ca.SX(0, 1)
    initial_states = ca.substitute(initial_states, vec["calculated_parameter"], calculated)
    allowed = {s.name() for s in ca.symvar(ca.vertcat(parameters, state_start))}
    free = sorted(s.name() for s in ca.symvar(initial_states) if s.name() not in allowed)
    if free:
        raise ModelStructureError(f"start values of states depend on non-parameters: {', '.join(free)}")

    # -- assert(): checked by the shell at every accepted point (no events of their own) -------
    conditions, assert_messages, assert_warning = [], [], []
    saved_slot, evaluator.new_slot = evaluator.new_slot, None
    try:
        for assertion in flat.assertions:
            evaluator.location, evaluator.text = assertion.location, assertion.text
            if assertion.condition[0] == "checks":  # a function called for its asserts alone
                _, (_, name, args) = assertion.condition
                if evaluator.function_call(name, args):
                    _fail_at(assertion, f"{name}() is called for its asserts but has results")
                continue
            condition = evaluator(assertion.condition)
            if not condition.is_scalar():
                _fail_at(assertion, "the condition of an assert must be a scalar Boolean")
            conditions.append(continuous_form(condition))
            where = f" ({assertion.location})" if assertion.location else ""
            assert_messages.append(assertion.message + where)
            assert_warning.append(assertion.level == "warning")
        # the asserts of the functions called (once each: an equation can be evaluated twice)
        assert_arguments = ca.vertcat(time, x, inputs, parameters, d)
        seen = {}
        for condition, message, level, location, text in evaluator.function_asserts:
            evaluator.location, evaluator.text = location, text
            holds = continuous_form(condition)
            free = [s.name() for s in ca.symvar(holds) if not ca.depends_on(assert_arguments, s)]
            if free:
                _fail_at(evaluator, f"an assert in a function called where {', '.join(sorted(free)[:3])} is known "
                                    f"only there (a when clause, the initial equations) is not supported")
            same_place = seen.setdefault((str(location), message), [])
            if any(ca.is_equal(holds, other, 64) for other in same_place):
                continue
            same_place.append(holds)
            conditions.append(holds)
            where = f" ({location})" if location else ""
            assert_messages.append(message + where)
            assert_warning.append(level == "warning")
    finally:
        evaluator.new_slot = saved_slot
    for loop in loops:
        scale = 1 + ca.mmax(ca.fabs(loop.unknowns))
        conditions.append(continuous_values(ca.mmax(ca.fabs(loop.residual)) <= LOOP_TOLERANCE * scale))
        assert_messages.append(f"the nonlinear algebraic loop in {', '.join(loop.names)} did not converge "
                               f"(Newton's method from their last accepted solution, then from their start values; "
                               f"equations {loop.equations})")
        assert_warning.append(False)
    assert_conditions = ca.vertcat(*conditions) if conditions else ca.SX(0, 1)

    # -- the initialization system: initial equations in the states without fixed = true ------
    init_residual, init_jacobian, init_states, init_parameters, (init_checks, init_check_messages) = _initialization(
        flat, initial_equations, evaluator, groups, group_symbols, implicit_form, continuous_values, loops,
        demoted_fixed)
    # the Jacobian of the derivatives and algebraic variables in the states and Real inputs
    # (of the model's own unknowns: index reduction's dummy derivatives are not the FMU's)
    jacobian = continuous_values(loops.jacobian(implicit[:n_der + n_alg],
                                                ca.vertcat(x, inputs[:len(group_symbols["input"])]), resolve=False))

    # the update function takes pre(d) as its d argument
    discrete_update = new_values
    model = SymbolicModel(
        name=flat.name, description=flat.description, time=time, states=x,
        inputs=inputs, parameters=parameters, state_start=state_start,
        derivatives=derivatives, algebraics=algebraics, calculated_parameters=calculated,
        initial_states=initial_states, discrete=d, initial_flag=evaluator.initial_symbol,
        indicators=indicators, discrete_update=discrete_update, reinit_states=reinit_values,
        next_event_time=next_event_time, discrete_start=d_start, variables=groups,
        non_real=non_real, enumerations=flat.enumerations, n_real_inputs=len(group_symbols["input"]),
        init_residual=init_residual, init_jacobian=init_jacobian, init_unknown_states=init_states,
        init_unknown_parameters=init_parameters, jacobian=jacobian,
        assert_conditions=assert_conditions, assert_messages=assert_messages, assert_warning=assert_warning,
        init_check_conditions=init_checks, init_check_messages=init_check_messages,
        loop_guess=loops.guess, loop_start=loops.start, loop_values=continuous_values(loops.symbols))
    model.pre_discrete = pre_d
    model.variables["discrete_real"] = groups["discrete_real"]
    for k, v in enumerate(groups["discrete_real"]):
        v.index = k
    return model


def _when_clauses(flat, evaluator, new_slot, pre_of, d_slots, state_names, state_symbols, initial_assignments,
                  slot_values) -> dict:
    """The when clauses as event updates: a slot per element of every condition (its new
    value the condition, into ``slot_values``), the assignments as the new values of their
    slots (the first branch that fires wins; else pre), and the reinit()s.

    Returns
    -------
    dict
        State index -> (fire, value) of every reinit()'d state.
    """
    reinit = {}  # state scalar index -> (fire, value)
    assigned = {}  # slot index -> list of (fire, value) in priority order
    at_initial = set()  # slots a when clause with initial() in its condition assigns
    for clause in flat.whens:
        fired_before = ca.SX(0)
        for condition_expr, statements in clause.branches:
            evaluator.location, evaluator.text = clause.location, clause.text
            condition = evaluator(condition_expr)
            uses_initial = ca.depends_on(condition, evaluator.initial_symbol)
            edges = []
            for k in range(condition.numel()):
                slot = new_slot(f"when({clause.text})[{k + 1}]")
                # the condition's value is itself a slot; its new value is the condition
                slot_values[len(d_slots) - 1] = condition[k]
                edges.append(ca.logic_and(slot, ca.logic_not(pre_of(slot))))
            fire = edges[0]
            for edge in edges[1:]:
                fire = ca.logic_or(fire, edge)
            if not uses_initial:
                fire = ca.logic_and(fire, ca.logic_not(evaluator.initial_symbol))
            fire = ca.logic_and(fire, ca.logic_not(fired_before))
            fired_before = ca.logic_or(fired_before, fire)
            for statement in statements:
                evaluator.location, evaluator.text = statement.location, statement.text
                if statement.kind == "assign":
                    target, value_expr = statement.args
                    variable = flat.variables[target[1]]
                    value = evaluator(value_expr)
                    for slot, expression in _assigned_slots(evaluator, variable, target[2], value):
                        assigned.setdefault(_slot_index(d_slots, slot), []).append((fire, expression))
                        if uses_initial:
                            at_initial.add(_slot_index(d_slots, slot))
                elif statement.kind == "reinit":
                    target, value_expr = statement.args
                    if target[1] not in state_names:
                        _fail_at(statement, f"reinit() of {target[1]}, which is not a state")
                    variable = flat.variables[target[1]]
                    value = evaluator(value_expr)
                    symbols = _flat_elements(evaluator.symbols[target[1]], variable.shape)
                    if target[2]:
                        chosen = evaluator.reference(target[1], target[2])
                        pairs = [(chosen, value)]
                    else:
                        pairs = list(zip(symbols, _broadcast(value, variable, len(symbols), evaluator)))
                    for state_symbol, expression in pairs:
                        found = [i for i, s in enumerate(state_symbols) if ca.is_equal(s, state_symbol)]
                        if not found:
                            _fail_at(statement, f"reinit() of {target[1]}, which index reduction made an algebraic "
                                                f"variable (a constraint determines it), is not supported")
                        k = found[0]
                        previous = reinit.get(k)
                        reinit[k] = (fire, expression) if previous is None else \
                            (ca.logic_or(previous[0], fire), ca.if_else(fire, expression, previous[1]))
                else:
                    _fail_at(statement, f"{statement.kind}() in a when clause is not supported yet")
    # initial algorithms: a discrete variable's value at the initialization (when no when
    # clause fires unless it asks for initial()); evaluated there, so without events
    for section in flat.initial_algorithms + [initial_assignments]:
        for statement in section:
            evaluator.location, evaluator.text = statement.location, statement.text
            target, value_expr = statement.args
            variable = flat.variables.get(target[1])
            if variable is None or target[1] not in evaluator.pre_symbols:
                _fail_at(statement, f"the initial algorithm assigns {target[1]}, which is not a discrete variable "
                                    f"(write it as an initial equation)")
            evaluator.no_event += 1
            try:
                value = evaluator(value_expr)
            finally:
                evaluator.no_event -= 1
            for slot, expression in _assigned_slots(evaluator, variable, target[2], value):
                index = _slot_index(d_slots, slot)
                if index in at_initial:
                    _fail_at(statement, f"{target[1]} is assigned by the initial algorithm and by a when clause "
                                        f"with initial(): one of them must go")
                assigned.setdefault(index, []).insert(0, (evaluator.initial_symbol, expression))
    for index, branches in assigned.items():
        if index in slot_values:
            _fail_at(evaluator, f"{d_slots[index].name()} is set at the initialization (an initial algorithm or "
                                f"equation) and defined by an equation too: one of them must go")
        value = pre_of(d_slots[index])
        for fire, expression in reversed(branches):
            value = ca.if_else(fire, expression, value)
        slot_values[index] = value
    return reinit


def _initial_discrete_values(flat, evaluator, d_slots, d_start, when_targets, kinds) -> tuple[list, list, list, set]:
    """Take the initial equations ``pre(v) = c`` (or ``c = pre(v)``) of discrete variables
    into the start values ``d_start`` of their slots; ``v = e`` (or ``e = v``) of a
    discrete ``v`` into an assignment of the initialization (as an initial algorithm's,
    MSL's ``pulseStart = startTime``); the other initial equations.

    ``c`` a constant expression (a literal value of the FMU's discrete start); ``e`` any
    expression without ``v`` that the initialization knows. The other initial equations of
    discrete variables (``pre(v) = e``, ``v = e`` of a ``v`` no when clause assigns, with
    ``e`` of parameters, time and discrete values) determine pre values through the model's
    equations (fmus/discrete_init.py): they are returned third, the slots the constants fixed
    fourth."""
    rest, assignments, discrete, fixed = [], [], [], set()
    known_kinds = ("parameter", "constant", "discrete")
    for equation in flat.initial_equations:
        sides = [(equation.lhs, equation.rhs), (equation.rhs, equation.lhs)]
        assigned = next(((target, value) for target, value in sides
                         if target[0] == "ref" and target[1] in evaluator.pre_symbols and target[1] in when_targets
                         and target[1] not in referenced_names(value)), None)
        if assigned is not None:
            assignments.append(Statement("assign", assigned, equation.location, equation.text))
            continue
        names = referenced_names(equation.lhs) | referenced_names(equation.rhs)
        if any(target[0] == "ref" and target[1] in evaluator.pre_symbols and target[1] not in when_targets
               for target, _ in sides) and all(kinds.get(n) in known_kinds for n in names):
            discrete.append(equation)
            continue
        target = next(((pre, value) for pre, value in sides
                       if pre[0] == "call" and pre[1] == "pre" and len(pre[2]) == 1 and pre[2][0][0] == "ref"
                       and pre[2][0][1] in evaluator.pre_symbols), None)
        if target is None:
            rest.append(equation)
            continue
        evaluator.location, evaluator.text = equation.location, equation.text
        (_, name, subscripts), value_expr = target[0][2][0], target[1]
        value = evaluator(value_expr)
        if ca.symvar(value) and name in when_targets and name not in referenced_names(value_expr):
            # no when clause sets it at the initialization (else refused there): v = pre(v) then
            assignments.append(Statement("assign", (("ref", name, subscripts), value_expr), equation.location,
                                         equation.text))
            continue
        if ca.symvar(value):
            discrete.append(equation)
            continue
        for slot, number in _assigned_slots(evaluator, flat.variables[name], subscripts, ca.SX(ca.evalf(value))):
            d_start[_slot_index(d_slots, slot)] = float(number)
            fixed.add(_slot_index(d_slots, slot))
    return rest, assignments, discrete, fixed


def _initialization(flat, initial_equations, evaluator, groups, group_symbols, implicit_form, continuous_values,
                    loops, demoted_fixed=()):
    """Residuals of the initial equations, their Jacobian in the unknowns, the unknown
    states' and parameters' indices (all empty without initial equations).

    The unknowns are the states without ``fixed = true`` and the parameters with
    ``fixed = false``; their start values are Newton's first guess. The equations see der()
    and the algebraic variables as the model's equations give them at the start time
    (steady state: ``der(x) = 0``).
    """
    no_checks = (ca.SX(0, 1), [])
    if not initial_equations and not demoted_fixed:
        return ca.SX(0, 1), ca.SX(0, 0), [], [], no_checks
    states = groups["state"]
    fixed = {}
    for variable in flat.variables.values():
        if variable.name in evaluator.derivative_symbols:
            for element in _elements(variable.shape):
                fixed[_scalar_name(variable.name, element)] = variable.attribute("fixed") is True
    free = [k for k, v in enumerate(states) if not fixed.get(v.name, False)]
    free_parameters = [k for k, v in enumerate(groups["parameter"]) if v.start_is_guess]
    residuals = []
    saved_slot, evaluator.new_slot = evaluator.new_slot, None  # relations here need no events
    try:
        for equation in initial_equations:
            evaluator.location, evaluator.text = equation.location, equation.text
            residuals.extend(_equation_residuals(evaluator, equation))
    finally:
        evaluator.new_slot = saved_slot
    # a state that index reduction made algebraic keeps its fixed = true start as an initial equation
    n_explicit = len(residuals)
    residuals.extend(symbol - start for symbol, start, _, _ in demoted_fixed)
    checks = no_checks
    if demoted_fixed and len(residuals) > len(free) + len(free_parameters):
        # over-determined: a demoted fixed start that the other initial conditions determine
        # already (no unknown left for it in a matching that takes the initial equations
        # first) is redundant; it must agree with them, which the FMU checks once initialized
        unknown_symbols = [group_symbols["state"][k] for k in free] + \
                          [group_symbols["parameter"][k] for k in free_parameters]
        forms = [continuous_values(implicit_form(r)) for r in residuals]
        # the initial equations first, then the fixed starts of variables that are no state,
        # then those of the demoted states: the last are the ones left over
        order = list(range(n_explicit)) + \
            [k for k in range(n_explicit, len(residuals)) if demoted_fixed[k - n_explicit][3] == NOT_A_STATE] + \
            [k for k in range(n_explicit, len(residuals)) if demoted_fixed[k - n_explicit][3] != NOT_A_STATE]
        matched = {order[k] for k in _matched_equations([forms[k] for k in order], unknown_symbols)}
        # (the fixed starts of states index reduction demoted; one on a variable that is no
        # state, an alias of a fixed state with another start, stays an equation: refused)
        redundant = [k for k in range(n_explicit, len(residuals))
                     if k not in matched and demoted_fixed[k - n_explicit][3] != NOT_A_STATE]
        conditions, messages = [], []
        for k in redundant:
            symbol, start, name, reason = demoted_fixed[k - n_explicit]
            value = continuous_values(implicit_form(symbol))
            conditions.append(ca.substitute(
                ca.fabs(forms[k]) <= INIT_CHECK_TOLERANCE * (1 + ca.fabs(value)), evaluator.initial_symbol, ca.SX(1)))
            where = reason if len(reason) <= 300 else reason[:300] + " ..."
            messages.append(f"{name} = {start} (its fixed = true start) does not hold at the values the other initial "
                            f"conditions give: it is not a state (index reduction; the constraints differentiated: "
                            f"{where}) and is redundant with them (within {INIT_CHECK_TOLERANCE:g} relative)")
        checks = (ca.vertcat(*conditions), messages)
        residuals = [r for k, r in enumerate(residuals) if k not in set(redundant)]
        demoted_fixed = [d for k, d in enumerate(demoted_fixed) if k + n_explicit not in set(redundant)]
        if not residuals:
            return ca.SX(0, 1), ca.SX(0, 0), [], [], checks
    if demoted_fixed and not initial_equations and 0 < len(residuals) < len(free):
        # no initial equations: the states without fixed = true start at their start values
        # (as without index reduction), except one for each demoted fixed start, chosen by a
        # matching of those equations to the states they depend on
        free = _matched_states(continuous_values(implicit_form(ca.vertcat(*residuals))), free,
                               group_symbols["state"])
    n_unknowns = len(free) + len(free_parameters)
    names = ", ".join([states[k].name for k in free] + [groups["parameter"][k].name for k in free_parameters]) or "none"
    if demoted_fixed and len(residuals) != n_unknowns:
        held = ", ".join(name for _, _, name, _ in demoted_fixed)
        where = flat.variables[_base_name(demoted_fixed[0][2])]
        kind = "over-determined" if len(residuals) > n_unknowns else "under-determined"
        _fail_at(where, f"the initialization is {kind}: index reduction made {held} algebraic (the constraints "
                        f"differentiated, {demoted_fixed[0][3]}, determine it from the states), so its fixed = true "
                        f"start is an initial equation: "
                        f"{len(residuals)} initial equation(s) for {n_unknowns} unknown(s), the states without "
                        f"fixed = true and the parameters with fixed = false ({names}); "
                        + ("drop fixed = true from one of the constrained variables"
                           if kind == "over-determined" else "give each state fixed = true or an initial equation"))
    if len(residuals) != n_unknowns:
        where = initial_equations[0]
        _fail_at(where, f"the initialization has {len(residuals)} initial equation(s) for {n_unknowns} unknown(s): "
                        f"the states without fixed = true and the parameters with fixed = false ({names}); "
                        f"give each state fixed = true or an initial equation")
    residual = implicit_form(ca.vertcat(*residuals))
    unknowns = ca.vertcat(*[group_symbols["state"][k] for k in free],
                          *[group_symbols["parameter"][k] for k in free_parameters])
    jacobian = continuous_values(loops.jacobian(residual, unknowns, resolve=False))
    residual = continuous_values(residual)
    residual = ca.substitute(residual, evaluator.initial_symbol, ca.SX(1))
    jacobian = ca.substitute(jacobian, evaluator.initial_symbol, ca.SX(1))
    for k in free:
        states[k].start_is_guess = True
    return residual, jacobian, free, free_parameters, checks


def _matched_equations(residuals, unknowns) -> set[int]:
    """The equations of a maximum matching of ``residuals`` to ``unknowns`` (structural) that
    takes the equations in their order: an equation matched stays matched, so the earlier ones
    are preferred (augmenting paths, Kuhn)."""
    if not unknowns:
        return set()
    vector = ca.vertcat(*unknowns)
    incidence = [sorted(set(ca.jacobian(r, vector).sparsity().get_col())) for r in residuals]
    owner: dict[int, int] = {}  # unknown -> equation

    def augment(e, seen):
        for v in incidence[e]:
            if v in seen:
                continue
            seen.add(v)
            if v not in owner or augment(owner[v], seen):
                owner[v] = e
                return True
        return False

    for e in range(len(residuals)):
        augment(e, set())
    return set(owner.values())




def _matched_states(residual, free, state_symbols):
    """The states of ``free`` that a maximum matching pairs with the equations ``residual``
    (all of ``free`` when some equation is left unmatched: the count check then refuses)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    incidence = ca.jacobian(residual, ca.vertcat(*[state_symbols[k] for k in free])).sparsity()
    rows, cols = incidence.get_triplet()
    if not rows:
        return free
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=incidence.shape)
    match = maximum_bipartite_matching(graph, perm_type="column")
    if any(c < 0 for c in match):
        return free
    return sorted(free[int(c)] for c in match)


def _drop_vanished_states(residual_vec, groups, group_symbols, vec, start_values):
    """The states whose derivative a structural zero removes (:mod:`ip3d.fmus.vanished_states`:
    ``i = C*der(v)`` with ``C = 0`` evaluated) become algebraic variables (``groups``,
    ``group_symbols``, ``vec`` and ``start_values`` updated in place). Returns the residuals
    and the unknowns (the derivatives, then the algebraic variables)."""
    from dataclasses import replace

    from ip3d.fmus.vanished_states import vanished_states

    residuals = [residual_vec[k] for k in range(residual_vec.numel())]
    residuals, gone = vanished_states(residuals, group_symbols["derivative"], group_symbols["algebraic"])
    if gone:
        for k in gone:
            scalar, symbol = groups["state"][k], group_symbols["state"][k]
            start_values.pop(symbol.name())
            groups["algebraic"].append(replace(scalar, category="algebraic", start=None, nominal=None))
            group_symbols["algebraic"].append(symbol)
        keep = [k for k in range(len(groups["state"])) if k not in set(gone)]
        for c in ("state", "derivative"):
            groups[c] = [groups[c][k] for k in keep]
            group_symbols[c] = [group_symbols[c][k] for k in keep]
            vec[c] = ca.vertcat(*group_symbols[c]) if group_symbols[c] else ca.SX(0, 1)
        vec["algebraic"] = ca.vertcat(*group_symbols["algebraic"]) if group_symbols["algebraic"] else ca.SX(0, 1)
        residual_vec = ca.vertcat(*residuals)
    return residual_vec, ca.vertcat(vec["derivative"], vec["algebraic"])


def _reduce_index(flat, residual_vec, origins, unknowns, names, guesses, groups, group_symbols, vec, start_values,
                  non_real, parameters, inputs, time):
    """Index reduction (:mod:`ip3d.fmus.index_reduction`) of a structurally singular system:
    the demoted states move to the algebraic variables (``groups``, ``group_symbols``,
    ``vec`` and ``start_values`` updated in place). Returns the new residuals, unknowns (the
    derivatives, the algebraic variables, then the new unknowns: dummy derivatives and higher
    derivatives), origins, names, guesses, and the (symbol, start, name, the equations
    differentiated) of every demoted state with ``fixed = true``."""
    from dataclasses import replace

    from ip3d.fmus import index_reduction

    state_vars = [flat.variables[_base_name(v.name)] for v in groups["state"]]
    info = [(var.state_select, var.attribute("fixed") is True) for var in state_vars]
    values = [v.start if v.start is not None else 0.0 for v in groups["parameter"]] + \
             [v.start if v.start is not None else 0.0 for v in non_real if v.area == "parameter"]
    residuals = [residual_vec[k] for k in range(residual_vec.numel())]
    try:
        reduced = index_reduction.reduce_index(
            residuals, origins, vec["state"], vec["derivative"], [v.name for v in groups["state"]],
            vec["algebraic"], [v.name for v in groups["algebraic"]], time, inputs, parameters,
            [float(v) for v in values], info)
    except index_reduction.NotHighIndex:
        incidence = ca.jacobian(residual_vec, unknowns).sparsity()
        raise ModelStructureError("structurally singular model (not a high-index DAE: no differentiation of "
                                  "its equations makes it regular): " + _structural_report(incidence, origins, names)) from None
    except index_reduction.IndexReductionError as error:
        raise ModelStructureError(str(error)) from None
    n_der = vec["derivative"].numel()
    guess_of = dict(zip(names, guesses))
    demoted = set(reduced.demoted)
    demoted_fixed = []
    for k in sorted(demoted):
        scalar, symbol = groups["state"][k], group_symbols["state"][k]
        literal, expression = start_values.pop(symbol.name())
        start = literal if literal is not None else expression
        if state_vars[k].attribute("fixed") is True:
            demoted_fixed.append((symbol, start, scalar.name, "; ".join(reduced.differentiated)))
        groups["algebraic"].append(replace(scalar, category="algebraic", start=None, nominal=None))
        group_symbols["algebraic"].append(symbol)
        guess_of[scalar.name] = literal if literal is not None else 0.0
    keep = [k for k in range(len(groups["state"])) if k not in demoted]
    for c in ("state", "derivative"):
        groups[c] = [groups[c][k] for k in keep]
        group_symbols[c] = [group_symbols[c][k] for k in keep]
        vec[c] = ca.vertcat(*group_symbols[c]) if group_symbols[c] else ca.SX(0, 1)
    vec["algebraic"] = ca.vertcat(*group_symbols["algebraic"]) if group_symbols["algebraic"] else ca.SX(0, 1)
    del n_der
    unknowns = ca.vertcat(vec["derivative"], vec["algebraic"], *reduced.extra_unknowns)
    names = [v.name for v in groups["derivative"] + groups["algebraic"]] + reduced.extra_names
    guesses = [guess_of.get(n, 0.0) for n in names]
    residual_vec = ca.vertcat(*reduced.residuals)
    if residual_vec.numel() != unknowns.numel():
        raise ModelStructureError(f"index reduction left {residual_vec.numel()} equations for {unknowns.numel()} "
                                  f"unknowns (an internal error)")
    return residual_vec, unknowns, list(reduced.origins), names, guesses, demoted_fixed


def _resolve_current_values(new_values, d, pre_d):
    """The slots' new values in an event pass in terms of pre(d) alone.

    ``new_values[k]`` is slot k's new value in terms of the current values ``d``. The slots
    are taken in dependency order, their strongly connected components first to last; a
    slot's current values are the new values of the slots already computed, and the pre
    values of those still to come (those of its own cycle only). An acyclic dependency is
    then resolved exactly; a cycle is one pass of the event iteration, which repeats until
    d no longer changes.
    """
    n = d.numel()
    sparsity = ca.jacobian_sparsity(new_values, d)
    rows, cols = sparsity.get_triplet()
    depends = [[] for _ in range(n)]
    for k, j in zip(rows, cols):
        depends[k].append(j)
    current = [pre_d[k] for k in range(n)]
    for component in _components_in_dependency_order(depends):
        for k in component:
            current[k] = ca.substitute(new_values[k], d, ca.vertcat(*current))
    return ca.vertcat(*current)


def _components_in_dependency_order(depends):
    """Tarjan's strongly connected components of the graph ``k -> depends[k]``: every
    component after those it depends on, its members in the order the depth-first search
    finished them (what a member reaches first comes first)."""
    n = len(depends)
    index, low, finish, on_stack = [None] * n, [0] * n, [0] * n, [False] * n
    stack, components, counter, finished = [], [], 0, 0
    for root in range(n):
        if index[root] is not None:
            continue
        work = [(root, 0)]
        while work:
            node, edge = work.pop()
            if edge == 0:
                index[node] = low[node] = counter
                counter += 1
                stack.append(node)
                on_stack[node] = True
            if edge < len(depends[node]):
                work.append((node, edge + 1))
                successor = depends[node][edge]
                if index[successor] is None:
                    work.append((successor, 0))
                elif on_stack[successor]:
                    low[node] = min(low[node], index[successor])
                continue
            finish[node], finished = finished, finished + 1
            if work:  # the frame below is the parent's, which descended into this node
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack[member] = False
                    component.append(member)
                    if member == node:
                        break
                components.append(sorted(component, key=lambda m: finish[m]))
    return components


def _pre_of_vector(held_vec, d_slots, pre_d):
    """pre(v) of discrete variables, as the pre symbols of their slots."""
    if held_vec.numel() == 0:
        return held_vec
    return ca.substitute(held_vec, ca.vertcat(*d_slots), pre_d)


def _positions(shape):
    for index in _elements(shape):
        yield (index[0] - 1 if index else 0, index[1] - 1 if len(index) > 1 else 0)


def _slot_index(d_slots, slot):
    for k, s in enumerate(d_slots):
        if ca.is_equal(s, slot):
            return k
    raise ModelStructureError(f"internal: {slot} is not a discrete slot")


def _base_name(scalar_name: str) -> str:
    """``a.b[2,1]`` -> ``a.b`` (the variable of a scalar)."""
    return scalar_name.split("[", 1)[0] if scalar_name.endswith("]") else scalar_name


def _literal_attribute(evaluator, variable, name):
    expr = variable.modifiers.get(name)
    if expr is None:
        return None
    try:
        value = evaluator(expr)
    except FlatModelError:
        return None
    if ca.symvar(value) or not value.is_scalar():
        return None
    return float(ca.evalf(value))


def _orient_discrete_aliases(definitions, discrete_names, when_targets):
    """Point each equation ``a = b`` of two discrete variables from the one defined elsewhere.

    connect() of Boolean or Integer connectors gives such equations in either order
    (``pulse.y = switch.control``), and either side may be the one a block defines (by an
    equation, a when clause or an algorithm). Each alias is turned to define the side that
    has no definition of its own from the side that has one, through chains of aliases;
    one with no defined side keeps its written order. A variable defined twice stays so
    (and is refused where the definitions meet).
    """
    def key(name, subscripts):
        return name, repr(subscripts)

    aliases, others = [], []
    for definition in definitions:
        _, _, value, _ = definition
        if isinstance(value, tuple) and value[0] == "ref" and value[1] in discrete_names:
            aliases.append(definition)
        else:
            others.append(definition)
    if not aliases:
        return definitions
    defined = {key(name, subs) for name, subs, _, _ in others}
    whole = {name for name, subs, _, _ in others if not subs} | set(when_targets)

    def is_defined(name, subscripts):
        return name in whole or key(name, subscripts) in defined

    oriented, pending = [], list(aliases)
    while pending:
        left = []
        for name, subs, value, equation in pending:
            other, other_subs = value[1], value[2]
            if is_defined(other, other_subs) and not is_defined(name, subs):
                oriented.append((name, subs, value, equation))
                defined.add(key(name, subs))
            elif is_defined(name, subs) and not is_defined(other, other_subs):
                oriented.append((other, other_subs, ("ref", name, subs), equation))
                defined.add(key(other, other_subs))
            else:
                left.append((name, subs, value, equation))
        if len(left) == len(pending):
            oriented.extend(left)  # no side defined (or both): as written
            break
        pending = left
    return others + oriented


def _split_discrete_arrays(equations, discrete_names):
    """``{a, b, c} = expr`` of discrete scalars (MSL's StateGraph ``join.occupied =
    fill(outPort.occupied, nBranches)``, rumoca's array of the elements on the left) as one
    equation per element, ``a = expr[1]``, so that each defines its discrete variable."""
    out = []
    for equation in equations:
        items = equation.lhs[1] if equation.lhs[0] == "array" else ()
        if items and all(item[0] == "ref" and item[1] in discrete_names for item in items):
            out.extend(Equation(item, ("element", equation.rhs, k, len(items)), equation.location, equation.text)
                       for k, item in enumerate(items))
        else:
            out.append(equation)
    return out


def _discrete_target(equation: Equation, discrete_names, when_targets, continuous_unknowns):
    """(name, subscripts, value) when the equation is ``v = expr`` for a discrete ``v``.

    Written ``expr = v``, it defines ``v`` only when ``expr`` has no continuous unknown
    (no der(), no continuous algebraic variable): ``der(z) = i`` is an equation of der(z)
    in which the Integer ``i`` is known.
    """
    lhs, rhs = equation.lhs, equation.rhs
    if lhs[0] == "ref" and lhs[1] in discrete_names:
        return lhs[1], lhs[2], rhs
    if rhs[0] == "ref" and rhs[1] in discrete_names and not when_targets.get(rhs[1]) and lhs[0] != "ref" \
            and not _mentions_unknown(lhs, continuous_unknowns):
        return rhs[1], rhs[2], lhs
    return None


def _mentions_unknown(node, names) -> bool:
    """Whether an expression tuple has a der() call or a reference to one of ``names``."""
    if isinstance(node, list):
        return any(_mentions_unknown(item, names) for item in node)
    if not isinstance(node, tuple):
        return False
    if len(node) >= 2 and node[0] == "call" and node[1] == "der":
        return True
    if len(node) >= 2 and node[0] == "ref" and node[1] in names:
        return True
    return any(_mentions_unknown(item, names) for item in node)


def _assigned_slots(evaluator, variable, subscripts, value):
    """(slot symbol, value) for each element of ``variable`` (or the subscripted one)."""
    matrix = evaluator.symbols[variable.name]
    if subscripts:
        target = evaluator.subscripted(matrix, variable.name, subscripts)
        if target.numel() != value.numel() and not value.is_scalar():
            evaluator.fail(f"{variable.name}[...] of size {target.numel()} gets a value of size {value.numel()}")
        values = [value] * target.numel() if value.is_scalar() else [value[k] for k in range(value.numel())]
        return [(target[k], values[k]) for k in range(target.numel())]
    slots = _flat_elements(matrix, variable.shape)
    return list(zip(slots, _broadcast(value, variable, len(slots), evaluator)))


def _equation_residuals(evaluator, equation: Equation) -> list:
    """The scalar residuals of one equation (tuples on the left for function calls)."""
    lhs, rhs = equation.lhs, equation.rhs
    if lhs[0] == "tuple" or rhs[0] == "tuple":
        targets, call = (lhs, rhs) if lhs[0] == "tuple" else (rhs, lhs)
        if call[0] != "fcall":
            evaluator.fail("a tuple equation needs a function call on the other side")
        outputs = evaluator.function_call(call[1], call[2])
        out = []
        for target, value in zip(targets[1], outputs):
            if target is None or target == ("tuple", ()):
                continue
            left = evaluator(target)
            out.extend(_difference(evaluator, left, value))
        return out
    return _difference(evaluator, evaluator(lhs), evaluator(rhs))


def _difference(evaluator, left, right):
    if left.shape != right.shape and not (left.is_scalar() or right.is_scalar()):
        evaluator.fail(f"the two sides have shapes {left.shape} and {right.shape}")
    difference = ca.vec(left - right)
    return [difference[k] for k in range(difference.numel())]


def _solve(residuals, unknowns, origins, names, guesses=None, loops=None, homotopies=(), parameters=None):
    """Solve residuals = 0 for the unknowns, block by block (see module docstring).

    Returns the solution in the implicit form (fmus/loops.py): a block nonlinear in its
    unknowns (a loop) keeps them as symbols, its residual is added to ``loops`` (a
    :class:`~ip3d.fmus.loops.Loops`; Newton's method from ``guesses``, the unknowns' start
    values, in the generated code). Without ``loops`` such a block is refused. ``homotopies``:
    (location, text) of the equations with a ``homotopy()`` that has a simplified model of its
    own; one in an algebraic loop (a block of several unknowns, or a nonlinear one) is
    refused: a tool's homotopy method follows the simplified model to pick the loop's solution
    at the start (a Schmitt trigger's state), which Newton from the start values, or the
    branches the relations start in, may not (MSL's OpAmps.SignalGenerator stayed at its
    unstable 0 V).

    Each block is solved in the symbols of the unknowns of earlier blocks; their values are
    put in once at the end, in block order (``substitute_inplace``): substituting them into
    every block first made each Jacobian of a block differentiate the whole model before it.

    A loop is torn first (:func:`_tearing`): the unknowns its equations give explicitly are
    expressions of the torn ones, and Newton's method runs on the torn ones only.
    ``parameters``: the symbols constant in time, by which a loop's equations may be divided
    when it is torn. A ``guesses`` entry None: no start value (0 as Newton's guess).
    """
    at_homotopy = {location for location, _ in homotopies if location is not None}
    n = unknowns.numel()
    if n == 0:
        return ca.SX(0, 1)
    incidence = ca.jacobian(residuals, unknowns).sparsity()
    if ca.sprank(incidence) < n:
        unmatched = _structural_report(incidence, origins, names)
        raise ModelStructureError("structurally singular model (or a high-index DAE, which needs index "
                                  "reduction: not supported): " + unmatched)
    _, rowperm, colperm, rowblock, colblock, _, _ = incidence.btf()
    blocks = [(rowperm[rowblock[b]:rowblock[b + 1]], colperm[colblock[b]:colblock[b + 1]])
              for b in range(len(rowblock) - 1)]
    order = _topological_blocks(blocks, incidence)
    defined_cols, defined_syms, defined_vals = [], [], []  # explicit unknowns, in block order
    loop_blocks = []  # (names, equations, unknowns, residual, guess)
    for b in order:
        rows, cols = blocks[b]
        block_res = ca.vertcat(*[residuals[r] for r in rows])
        block_unk = ca.vertcat(*[unknowns[c] for c in cols])
        # the earlier unknowns are symbols here: they do not depend on this block's unknowns
        jac = ca.jacobian(block_res, block_unk)
        nonlinear = ca.depends_on(jac, block_unk)
        if (len(cols) > 1 or nonlinear) and at_homotopy:
            row = next((r for r in rows if origins[r].location in at_homotopy), None)
            if row is not None:
                raise FlatModelError(
                    f"homotopy() with a simplified model in the algebraic loop in {', '.join(names[c] for c in cols)}: "
                    f"its start needs the homotopy method, which picks the solution the loop starts in (not "
                    f"supported; Newton's method from the start values, or the branches its relations start in, "
                    f"may settle on another solution)", origins[row].location, origins[row].text)
        if nonlinear:
            equations = "; ".join(sorted({f"{origins[r].location}: {origins[r].text}" for r in rows}))
            loop_names = [names[c] for c in cols]
            if loops is None:
                raise ModelStructureError(
                    f"nonlinear algebraic loop in the unknowns {', '.join(loop_names)} (equations {equations})")
            guess = [guesses[c] if guesses else None for c in cols]
            assignments, torn, residual_rows = _tearing(block_res, block_unk, parameters, guess)
            assigned_syms, assigned_vals = [], []
            for i, j in assignments:  # each from the torn unknowns and the ones before it
                r = block_res[i]
                if assigned_syms:
                    r = ca.substitute(r, ca.vertcat(*assigned_syms), ca.vertcat(*assigned_vals))
                u = block_unk[j]
                assigned_syms.append(u)
                assigned_vals.append(-ca.substitute(r, u, ca.SX(0)) / ca.jacobian(r, u))
            for (_, j), value in zip(assignments, assigned_vals):
                defined_cols.append(cols[j])
                defined_syms.append(block_unk[j])
                defined_vals.append(value)
            if torn:
                tear = ca.vertcat(*[block_unk[j] for j in torn])
                residual = ca.vertcat(*[block_res[i] for i in residual_rows])
                if assigned_syms:
                    residual = ca.substitute(residual, ca.vertcat(*assigned_syms), ca.vertcat(*assigned_vals))
                loop_blocks.append((loop_names, equations, tear, residual,
                                    [guess[j] if guess[j] is not None else 0.0 for j in torn]))
            continue
        offset = ca.substitute(block_res, block_unk, ca.SX.zeros(block_unk.shape))
        values = -offset / jac if len(cols) == 1 else ca.solve(jac, -offset)
        values = ca.simplify(values) if len(cols) == 1 else values
        for k, c in enumerate(cols):
            defined_cols.append(c)
            defined_syms.append(unknowns[c])
            defined_vals.append(values[k])
    loop_residuals = [block_res for _, _, _, block_res, _ in loop_blocks]
    if defined_syms:
        defined_vals, loop_residuals = ca.substitute_inplace(defined_syms, defined_vals, loop_residuals, False)
    for (loop_names, equations, block_unk, _, guess), residual in zip(loop_blocks, loop_residuals):
        loops.add(loop_names, equations, block_unk, residual, guess)
    solution = [unknowns[c] for c in range(n)]  # a loop's unknowns: themselves
    for c, value in zip(defined_cols, defined_vals):
        solution[c] = value
    return ca.vertcat(*solution)


def _tearing(block_res, block_unk, parameters=None, guess=None):
    """Tear variables for a nonlinear block: (assignments, torn, residual rows).

    Greedy (Cellier's heuristic): an equation left with one unknown that it is linear in, with
    a coefficient that is a nonzero constant or a function of ``parameters`` only, is solved
    for it (a coefficient that varies in time, such as ``v`` in ``P = v*i``, may pass through
    0: ``i = P/v`` divides by zero at t = 0 of a sine source); when none is left, the unknown that occurs in the most equations left
    is torn (an iteration variable of Newton's method), one whose start value (``guess``) is
    not 0 before one whose start is 0 or missing: Newton starts from the start values, and a
    product of unknowns that start at 0 has a zero derivative there (``v = R_actual*i`` with
    ``R_actual`` and ``i`` at 0 makes the Jacobian singular; rumoca gives a Real without a
    start modifier the start 0). ``assignments`` lists (row, column)
    in the order they are computed from the torn unknowns; the rows left over are the
    residuals of the Newton iteration, one per torn unknown.
    """
    n = block_unk.numel()
    jac = ca.jacobian(block_res, block_unk)
    occurs = [[False] * n for _ in range(n)]
    rows, cols = jac.sparsity().get_triplet()
    for r, c in zip(rows, cols):
        occurs[r][c] = True
    constant = [parameters[k] for k in range(parameters.numel())] if parameters is not None else []

    def solvable(i, j):
        coefficient = jac[i, j]
        if coefficient.is_zero():
            return False
        return all(any(ca.is_equal(s, c) for c in constant) for s in ca.symvar(coefficient))

    left_rows, left_cols = set(range(n)), set(range(n))
    assignments, torn = [], []
    while left_cols:
        progress = True
        while progress:
            progress = False
            for i in sorted(left_rows):
                inside = [j for j in left_cols if occurs[i][j]]
                if len(inside) == 1 and solvable(i, inside[0]):
                    assignments.append((i, inside[0]))
                    left_rows.discard(i)
                    left_cols.discard(inside[0])
                    progress = True
        if left_cols:
            j = max(sorted(left_cols), key=lambda c: (guess is not None and bool(guess[c]),
                                                      sum(occurs[i][c] for i in left_rows)))
            torn.append(j)
            left_cols.discard(j)
    return assignments, torn, sorted(left_rows)


def _topological_blocks(blocks, incidence):
    col_block = {}
    for b, (_, cols) in enumerate(blocks):
        for c in cols:
            col_block[c] = b
    rows_of, cols_of = incidence.get_triplet()
    needs = {b: set() for b in range(len(blocks))}
    row_block = {r: b for b, (rows, _) in enumerate(blocks) for r in rows}
    for r, c in zip(rows_of, cols_of):
        if row_block[r] != col_block[c]:
            needs[row_block[r]].add(col_block[c])
    order, done = [], set()

    def visit(b):
        stack = [(b, iter(sorted(needs[b])))]
        while stack:
            node, deps = stack[-1]
            if node in done:
                stack.pop()
                continue
            for dep in deps:
                if dep not in done:
                    stack.append((dep, iter(sorted(needs[dep]))))
                    break
            else:
                done.add(node)
                order.append(node)
                stack.pop()

    for b in range(len(blocks)):
        visit(b)
    return order


def _structural_report(incidence, origins, names):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    rows, cols = incidence.get_triplet()
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=incidence.shape)
    match = maximum_bipartite_matching(graph, perm_type="column")
    free_eq = [r for r in range(incidence.shape[0]) if match[r] < 0]
    matched_cols = set(int(c) for c in match if c >= 0)
    free_unknowns = [names[c] for c in range(incidence.shape[1]) if c not in matched_cols]
    eqs = "; ".join(sorted({f"{origins[r].location}: {origins[r].text}" for r in free_eq}))
    return f"no equation determines {', '.join(free_unknowns)}; equations left over: {eqs}"
