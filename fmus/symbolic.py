"""Back end: a :class:`~fmus.basemodelica.FlatModel` becomes CasADi expressions.

The flat equations are residuals ``lhs - rhs = 0`` in the unknowns (state derivatives and
algebraic variables). They are sorted into blocks (block lower triangular form, from
CasADi's Dulmage-Mendelsohn decomposition of the incidence), and every block is solved
symbolically: a block linear in its unknowns (the implicit Lagrange equations of the rod,
an alias, an output definition) is solved exactly; a block nonlinear in its unknowns is an
algebraic loop, reported as :class:`ModelStructureError` naming its equations.

The result, :class:`SymbolicModel`, is an explicit ODE with outputs::

    der(x) = f(t, x, u, p)      z = h(t, x, u, p)      x(t0) = x0(p, x_start)

with every scalar variable described by a :class:`ScalarVariable`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .basemodelica import Equation, FlatModel, Variable

__all__ = ["ModelStructureError", "ScalarVariable", "SymbolicModel", "build_symbolic"]


class ModelStructureError(Exception):
    """The flat model cannot be turned into an explicit ODE (names what and where)."""


# Categories of scalar variables, in the order of their value references.
CATEGORIES = ("parameter", "calculated_parameter", "state", "derivative", "input", "algebraic")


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


@dataclass
class SymbolicModel:
    """An explicit ODE with outputs, in CasADi SX, and the description of every scalar."""

    name: str
    description: str
    time: ca.SX
    states: ca.SX
    inputs: ca.SX
    parameters: ca.SX  # independent parameters only
    state_start: ca.SX  # symbols standing for the settable start values of the states
    derivatives: ca.SX  # f(t, x, u, p)
    algebraics: ca.SX  # h(t, x, u, p)
    calculated_parameters: ca.SX  # of p
    initial_states: ca.SX  # of p and state_start
    variables: dict[str, list[ScalarVariable]] = field(default_factory=dict)

    def of(self, category: str) -> list[ScalarVariable]:
        return self.variables[category]

    @property
    def scalars(self) -> list[ScalarVariable]:
        """All scalars in value-reference order."""
        return [v for c in CATEGORIES for v in self.variables[c]]


_UNARY = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "asin": ca.asin, "acos": ca.acos,
    "atan": ca.atan, "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh, "exp": ca.exp,
    "log": ca.log, "log10": lambda a: ca.log(a) / math.log(10), "sqrt": ca.sqrt,
    "abs": ca.fabs, "sign": ca.sign, "floor": ca.floor, "ceil": ca.ceil,
    "noEvent": lambda a: a, "transpose": lambda a: a.T, "sum": ca.sum1,
}


def _elements(shape):
    """1-based subscripts of an array in row-major order (``[()]`` for a scalar)."""
    if not shape:
        return [()]
    return [tuple(int(i) + 1 for i in index) for index in np.ndindex(*shape)]


def _scalar_name(name, index):
    return name + ("[" + ",".join(map(str, index)) + "]" if index else "")


class _Evaluator:
    """Evaluates expression tuples to CasADi SX with a symbol table of variables."""

    def __init__(self, symbols, derivative_symbols, time):
        self.symbols = symbols  # name -> SX of the variable's shape (vectors as columns)
        self.derivative_symbols = derivative_symbols  # state name -> SX of der(state)
        self.time = time
        self.context = ""

    def fail(self, message):
        raise ModelStructureError(f"{self.context}: {message}" if self.context else message)

    def __call__(self, expr):
        kind = expr[0]
        if kind == "num":
            return ca.SX(expr[1])
        if kind == "bool":
            return ca.SX(1.0 if expr[1] else 0.0)
        if kind == "time":
            return self.time
        if kind == "ref":
            return self.reference(expr[1], expr[2])
        if kind == "neg":
            return -self(expr[1])
        if kind == "not":
            return ca.logic_not(self(expr[1]))
        if kind == "bin":
            return self.binary(expr[1], self(expr[2]), self(expr[3]))
        if kind == "if":
            result = self(expr[2])
            for condition, value in reversed(expr[1]):
                result = ca.if_else(self(condition), self(value), result)
            return result
        if kind == "array":
            items = [self(item) for item in expr[1]]
            if all(i.is_scalar() for i in items):
                return ca.vertcat(*items)
            if all(i.is_column() for i in items):
                return ca.horzcat(*items).T
            self.fail("arrays of more than two dimensions are not supported")
        if kind == "matrix":
            return ca.vertcat(*[ca.horzcat(*[self(item) for item in row]) for row in expr[1]])
        if kind == "call":
            return self.call(expr[1], expr[2])
        self.fail(f"unsupported expression {kind!r}")

    def reference(self, name, subscripts):
        if name not in self.symbols:
            self.fail(f"unknown variable {name!r}")
        value = self.symbols[name]
        if not subscripts:
            return value
        indices = []
        for sub in subscripts:
            number = self(sub)
            if not number.is_constant():
                self.fail(f"subscript of {name} must be a constant")
            indices.append(int(float(number)) - 1)
        if len(indices) == 1:
            return value[indices[0]] if value.is_column() else value[indices[0], :].T
        return value[indices[0], indices[1]]

    def binary(self, op, a, b):
        if op == "+":
            return a + b
        if op == "-":
            return a - b
        if op == "*":
            if a.is_scalar() or b.is_scalar():
                return a * b
            if a.is_column() and b.is_column() and a.shape == b.shape:
                return ca.dot(a, b)  # vector * vector is the scalar product in Modelica
            return ca.mtimes(a, b)
        if op in ("/", "./"):
            return a / b
        if op == ".*":
            return a * b
        if op in ("^", ".^"):
            return a ** b
        table = {"<": ca.lt, "<=": ca.le, ">": ca.gt, ">=": ca.ge, "==": ca.eq, "<>": ca.ne,
                 "and": ca.logic_and, "or": ca.logic_or}
        return table[op](a, b)

    def call(self, function, args):
        if function == "der":
            if len(args) != 1 or args[0][0] != "ref" or args[0][1] not in self.derivative_symbols:
                self.fail("der() is supported only of a state variable")
            name, subscripts = args[0][1], args[0][2]
            saved = self.symbols
            self.symbols = {name: self.derivative_symbols[name]}
            try:
                return self.reference(name, subscripts)
            finally:
                self.symbols = saved
        values = [self(a) for a in args]
        if function in _UNARY and len(values) == 1:
            return _UNARY[function](values[0])
        if function == "atan2" and len(values) == 2:
            return ca.atan2(values[0], values[1])
        if function in ("min", "max") and len(values) == 2:
            return (ca.fmin if function == "min" else ca.fmax)(values[0], values[1])
        if function in ("smooth",) and len(values) == 2:
            return values[1]
        if function == "homotopy" and len(values) == 2:
            return values[0]
        if function in ("zeros", "ones") and values:
            dims = [int(float(v)) for v in values]
            return (ca.SX.zeros if function == "zeros" else ca.SX.ones)(*(dims + [1] * (2 - len(dims))))
        if function == "identity" and len(values) == 1:
            return ca.SX.eye(int(float(values[0])))
        self.fail(f"unsupported function {function}() with {len(values)} argument(s)")


def _symbol_matrix(name, shape):
    """An SX of ``shape`` whose elements are fresh symbols named like FMI scalars."""
    rows, cols = (shape + (1, 1))[:2] if len(shape) < 2 else shape
    if len(shape) > 2:
        raise ModelStructureError(f"{name}: arrays of more than two dimensions are not supported")
    matrix = ca.SX(rows, cols)
    for index in _elements(shape):
        i = index[0] - 1 if index else 0
        j = index[1] - 1 if len(index) > 1 else 0
        matrix[i, j] = ca.SX.sym(_scalar_name(name, index))
    return matrix


def _flat_elements(matrix, shape):
    """The elements of an SX in the row-major order of :func:`_elements`."""
    out = []
    for index in _elements(shape):
        i = index[0] - 1 if index else 0
        j = index[1] - 1 if len(index) > 1 else 0
        out.append(matrix[i, j])
    return out


def _broadcast(value, variable: Variable, count: int) -> list:
    """The scalar expressions of ``value`` for each element of ``variable`` (row-major)."""
    if value.is_scalar():
        return [value] * count
    if value.numel() != count:
        raise ModelStructureError(f"line {variable.line}: {variable.name} of shape {variable.shape} "
                                  f"gets a value of shape {value.shape}")
    rows, cols = (variable.shape + (1,))[:2]
    return _flat_elements(ca.reshape(value, rows, cols), variable.shape)


def _is_interface(variable: Variable) -> bool:
    # rumoca keeps input/output prefixes of sub-components; only top-level ones are the
    # model's interface. Its names are dotted for sub-components.
    return "." not in variable.name


def _number(expr, what):
    if expr is None:
        return None
    if expr[0] == "num":
        return expr[1]
    if expr[0] == "neg" and expr[1][0] == "num":
        return -expr[1][1]
    return None


def _constant_values(evaluator, expr, variable: Variable, count: int):
    """The numbers of an expression free of variables (e.g. ``3/180*3.14159``), or None."""
    if expr is None:
        return [0.0] * count
    value = evaluator(expr)
    if ca.symvar(value):
        return None
    return [float(v) for v in _broadcast(ca.evalf(value), variable, count)]


def build_symbolic(flat: FlatModel) -> SymbolicModel:
    """Turn a flat model into an explicit ODE with outputs.

    Raises
    ------
    ModelStructureError
        When a variable or equation is outside what the back end supports, when the model
        is structurally singular, or when it contains a nonlinear algebraic loop.
    """
    time = ca.SX.sym("time")
    evaluator = _Evaluator({}, {}, time)
    state_names = _states_of(flat)
    for name in state_names:
        if flat.variables[name].variability != "continuous":
            raise ModelStructureError(f"line {flat.variables[name].line}: der() of parameter {name}")

    # Symbols for every variable (shape-aware) and for the derivatives of the states.
    symbols, derivative_symbols = {}, {}
    for variable in flat.variables.values():
        symbols[variable.name] = _symbol_matrix(variable.name, variable.shape)
    for name in state_names:
        derivative_symbols[name] = _symbol_matrix(f"der({name})", flat.variables[name].shape)
    evaluator.symbols, evaluator.derivative_symbols = symbols, derivative_symbols

    groups = {c: [] for c in CATEGORIES}
    group_symbols = {c: [] for c in CATEGORIES}
    bindings = {}  # calculated parameter scalar symbol -> expression
    start_values = {}  # state scalar name -> (literal or None, SX expression)

    def describe(variable, index, category, start=None, **extra):
        return ScalarVariable(
            name=_scalar_name(variable.name, index), category=category,
            unit=variable.unit, quantity=variable.attribute("quantity") or "",
            description=variable.description, start=start,
            minimum=_number(variable.modifiers.get("min"), "min"),
            maximum=_number(variable.modifiers.get("max"), "max"), **extra)

    for variable in flat.variables.values():
        elements = _elements(variable.shape)
        scalars = _flat_elements(symbols[variable.name], variable.shape)
        evaluator.context = f"line {variable.line} ({variable.name})"
        if variable.variability == "constant":
            raise ModelStructureError(f"line {variable.line}: constants are not supported ({variable.name}); use a parameter")
        if variable.variability == "parameter":
            expr = variable.binding if variable.binding is not None else variable.modifiers.get("start")
            literals = _constant_values(evaluator, expr, variable, len(elements))
            if literals is not None:
                for index, symbol, value in zip(elements, scalars, literals):
                    groups["parameter"].append(describe(variable, index, "parameter", value))
                    group_symbols["parameter"].append(symbol)
            else:
                value = evaluator(expr)
                values = _broadcast(value, variable, len(elements))
                for index, symbol, expression in zip(elements, scalars, values):
                    groups["calculated_parameter"].append(describe(variable, index, "calculated_parameter"))
                    group_symbols["calculated_parameter"].append(symbol)
                    bindings[symbol.name()] = expression
            continue
        if variable.binding is not None:
            raise ModelStructureError(f"line {variable.line}: binding equation of non-parameter {variable.name} is not supported")
        if variable.name in state_names:
            start_expr = variable.modifiers.get("start")
            literals = _constant_values(evaluator, start_expr, variable, len(elements))
            if literals is None:
                expressions = _broadcast(evaluator(start_expr), variable, len(elements))
            for k, (index, symbol) in enumerate(zip(elements, scalars)):
                literal = literals[k] if literals is not None else None
                groups["state"].append(describe(variable, index, "state", literal,
                                                is_output=_is_interface(variable) and variable.causality == "output"))
                group_symbols["state"].append(symbol)
                start_values[symbol.name()] = (literal, None if literal is not None else expressions[k])
            derivative_elements = _flat_elements(derivative_symbols[variable.name], variable.shape)
            for index, symbol in zip(elements, derivative_elements):
                groups["derivative"].append(ScalarVariable(
                    name=f"der({_scalar_name(variable.name, index)})", category="derivative",
                    unit=_derivative_unit(variable.unit), description=f"der({variable.description or variable.name})",
                    state_of=_scalar_name(variable.name, index)))
                group_symbols["derivative"].append(symbol)
            continue
        if _is_interface(variable) and variable.causality == "input":
            literals = _constant_values(evaluator, variable.modifiers.get("start"), variable, len(elements))
            if literals is None:
                raise ModelStructureError(f"line {variable.line}: the start value of input {variable.name} must be a constant")
            for index, symbol, value in zip(elements, scalars, literals):
                groups["input"].append(describe(variable, index, "input", value))
                group_symbols["input"].append(symbol)
            continue
        for index, symbol in zip(elements, scalars):
            groups["algebraic"].append(describe(variable, index, "algebraic",
                                                is_output=_is_interface(variable) and variable.causality == "output"))
            group_symbols["algebraic"].append(symbol)

    vec = {c: ca.vertcat(*group_symbols[c]) if group_symbols[c] else ca.SX(0, 1) for c in CATEGORIES}

    # Calculated parameters in terms of the independent parameters only.
    calculated = _resolve_bindings(group_symbols["calculated_parameter"], bindings, vec["parameter"])

    residuals, origins = _residuals(flat.equations, evaluator)
    unknowns = ca.vertcat(vec["derivative"], vec["algebraic"])
    if residuals.numel() != unknowns.numel():
        raise ModelStructureError(
            f"{flat.name}: {residuals.numel()} scalar equations for {unknowns.numel()} unknowns "
            f"(state derivatives and algebraic variables)")
    residuals = ca.substitute(residuals, vec["calculated_parameter"], calculated)
    solution = _solve(residuals, unknowns, origins, [v.name for v in groups["derivative"] + groups["algebraic"]])
    n_der = vec["derivative"].numel()
    derivatives, algebraics = solution[:n_der], solution[n_der:]

    state_start = ca.vertcat(*[ca.SX.sym(f"start({v.name})") for v in groups["state"]]) if groups["state"] else ca.SX(0, 1)
    initial = []
    for k, scalar in enumerate(group_symbols["state"]):
        literal, expression = start_values[scalar.name()]
        initial.append(state_start[k] if literal is not None else expression)
    initial_states = ca.vertcat(*initial) if initial else ca.SX(0, 1)
    initial_states = ca.substitute(initial_states, vec["calculated_parameter"], calculated)
    allowed = {s.name() for s in ca.symvar(ca.vertcat(vec["parameter"], state_start))}
    free = sorted(s.name() for s in ca.symvar(initial_states) if s.name() not in allowed)
    if free:
        raise ModelStructureError(f"start values of states depend on non-parameters: {', '.join(free)}")

    return SymbolicModel(
        name=flat.name, description=flat.description, time=time, states=vec["state"],
        inputs=vec["input"], parameters=vec["parameter"], state_start=state_start,
        derivatives=derivatives, algebraics=algebraics, calculated_parameters=calculated,
        initial_states=initial_states, variables=groups)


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


def _residuals(equations: list[Equation], evaluator: _Evaluator):
    residuals, origins = [], []
    for equation in equations:
        evaluator.context = f"line {equation.line} ({equation.text})"
        lhs, rhs = evaluator(equation.lhs), evaluator(equation.rhs)
        if lhs.shape != rhs.shape and not (lhs.is_scalar() or rhs.is_scalar()):
            evaluator.fail(f"the two sides have shapes {lhs.shape} and {rhs.shape}")
        difference = ca.vec(lhs - rhs)
        for k in range(difference.numel()):
            residuals.append(difference[k])
            origins.append(equation)
    return (ca.vertcat(*residuals) if residuals else ca.SX(0, 1)), origins


def _solve(residuals, unknowns, origins, names):
    """Solve residuals = 0 for the unknowns, block by block (see module docstring)."""
    n = unknowns.numel()
    if n == 0:
        return ca.SX(0, 1)
    incidence = ca.jacobian(residuals, unknowns).sparsity()
    if ca.sprank(incidence) < n:
        unmatched = _structural_report(incidence, origins, names)
        raise ModelStructureError("structurally singular model: " + unmatched)
    _, rowperm, colperm, rowblock, colblock, _, _ = incidence.btf()
    blocks = [(rowperm[rowblock[b]:rowblock[b + 1]], colperm[colblock[b]:colblock[b + 1]])
              for b in range(len(rowblock) - 1)]
    order = _topological_blocks(blocks, incidence)
    solution = [None] * n
    known_syms, known_vals = [], []
    for b in order:
        rows, cols = blocks[b]
        block_res = ca.vertcat(*[residuals[r] for r in rows])
        block_unk = ca.vertcat(*[unknowns[c] for c in cols])
        if known_syms:
            block_res = ca.substitute(block_res, ca.vertcat(*known_syms), ca.vertcat(*known_vals))
        jac = ca.jacobian(block_res, block_unk)
        if ca.depends_on(jac, block_unk):
            equations = "; ".join(sorted({f"line {origins[r].line}: {origins[r].text}" for r in rows}))
            raise ModelStructureError(
                f"nonlinear algebraic loop in the unknowns {', '.join(names[c] for c in cols)} "
                f"(equations {equations}); the back end solves only equations linear in their unknowns")
        offset = ca.substitute(block_res, block_unk, ca.SX.zeros(block_unk.shape))
        values = -offset / jac if len(cols) == 1 else ca.solve(jac, -offset)
        values = ca.simplify(values) if len(cols) == 1 else values
        for k, c in enumerate(cols):
            solution[c] = values[k]
            known_syms.append(unknowns[c])
            known_vals.append(values[k])
    return ca.vertcat(*solution)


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

    def visit(b, stack=()):
        if b in done:
            return
        for dep in needs[b]:
            visit(dep, stack + (b,))
        done.add(b)
        order.append(b)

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
    eqs = "; ".join(sorted({f"line {origins[r].line}: {origins[r].text}" for r in free_eq}))
    return f"no equation determines {', '.join(free_unknowns)}; equations left over: {eqs}"
