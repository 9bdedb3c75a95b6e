"""The flat model the back end compiles: variables, equations, when clauses, asserts.

:mod:`ip3d.fmus.rumoca_ir` fills it from rumoca's flat IR; :mod:`ip3d.fmus.symbolic` turns it into
CasADi expressions. Expressions are small tuples whose first item names their kind:

    ("num", float) ("bool", bool) ("str", text) ("enum", type, ordinal) ("time",)
    ("ref", name, subscripts)            a variable, with subscript expressions
    ("call", builtin, args)              a built-in operator or function (Modelica name)
    ("fcall", name, args)                a user function
    ("bin", op, left, right)             + - * / ^ .* ./ .^ .+ .- < <= > >= == <> and or
    ("neg", operand) ("not", operand)
    ("if", [(condition, value), ...], else_value)
    ("array", items)  ("hcat", items)  ("vcat", items)   {..}, [a, b], [a; b]
    ("range", start, step, stop)  ("tuple", items)

Every equation, statement and variable carries the :class:`~ip3d.fmus.frontend.SourceLocation`
of the ``.mo`` text it came from, and that text, for messages.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ip3d.fmus.frontend import SourceLocation

__all__ = ["Expr", "FlatModelError", "Variable", "Equation", "Statement", "WhenClause",
           "Assertion", "Function", "FlatModel", "referenced_names"]

Expr = tuple


class FlatModelError(Exception):
    """A construct of the model that the back end does not handle (names it and where)."""

    def __init__(self, message: str, location: SourceLocation | None = None, text: str = ""):
        self.message = message
        self.location = location
        self.text = text
        where = f"{location}: " if location else ""
        quoted = f" (in: {text})" if text else ""
        super().__init__(f"{where}{message}{quoted}")


@dataclass
class Variable:
    """One declared variable of the flat model (a scalar or an array)."""

    name: str
    shape: tuple[int, ...] = ()
    type: str = "Real"  # "Real", "Integer", "Boolean", or "enum:<full type name>"
    variability: str = "continuous"  # "constant", "parameter", "discrete" or "continuous"
    causality: str = "local"  # "input", "output" or "local" (top-level only)
    modifiers: dict[str, Expr] = field(default_factory=dict)  # start, fixed, min, max, nominal
    unit: str = ""
    quantity: str = ""
    binding: Expr | None = None
    description: str = ""
    location: SourceLocation | None = None
    protected: bool = False
    structural: bool = False  # a parameter rumoca evaluated into the structure: not settable
    state_select: str = "default"  # stateSelect: "never", "avoid", "default", "prefer" or "always"
    final: bool = False  # declared or modified `final`: no modification can change it

    @property
    def is_real(self) -> bool:
        return self.type == "Real"

    def attribute(self, name: str):
        """A modifier given as a literal number or boolean, else None."""
        value = self.modifiers.get(name)
        if value is not None and value[0] in ("num", "bool"):
            return value[1]
        if value is not None and value[0] == "neg" and value[1][0] == "num":
            return -value[1][1]
        return None


@dataclass
class Equation:
    """``lhs = rhs``, where it came from and its source text."""

    lhs: Expr
    rhs: Expr
    location: SourceLocation | None = None
    text: str = ""


@dataclass
class Statement:
    """One equation of a when clause: ``("assign", target, value)``, ``("reinit", state,
    value)``, ``("assert", condition, message, level)`` or ``("terminate", message)``."""

    kind: str
    args: tuple
    location: SourceLocation | None = None
    text: str = ""


@dataclass
class WhenClause:
    """``when c1 then ... elsewhen c2 then ... end when``: its branches in order."""

    branches: list[tuple[Expr, list[Statement]]]
    location: SourceLocation | None = None
    text: str = ""


@dataclass
class Assertion:
    """``assert(condition, message, level)`` as an equation (level "error" or "warning")."""

    condition: Expr
    message: str
    level: str
    location: SourceLocation | None = None
    text: str = ""


@dataclass
class Function:
    """A user function: inputs and outputs (name, shape, default) and its algorithm."""

    name: str
    inputs: list[tuple[str, tuple[int, ...], Expr | None]]
    outputs: list[tuple[str, tuple[int, ...], Expr | None]]
    locals: list[tuple[str, tuple[int, ...], Expr | None]]
    body: list[tuple]  # statements: ("assign", target, value), ("if", [(c, body)], else),
    #                    ("for", name, range, body), ("while", c, body), ("return",), ("break",)
    location: SourceLocation | None = None


@dataclass
class FlatModel:
    """A flattened model."""

    name: str
    description: str
    variables: dict[str, Variable]
    equations: list[Equation]
    initial_equations: list[Equation] = field(default_factory=list)
    whens: list[WhenClause] = field(default_factory=list)
    assertions: list[Assertion] = field(default_factory=list)
    functions: dict[str, Function] = field(default_factory=dict)
    enumerations: dict[str, list[tuple[str, str]]] = field(default_factory=dict)  # type -> (literal, description)
    location: SourceLocation | None = None
    # initial algorithm sections: their assignments ("assign" Statements) of discrete variables,
    # each variable once and read only after its assignment (checked when read)
    initial_algorithms: list[list[Statement]] = field(default_factory=list)


def referenced_names(expr) -> set[str]:
    """The variable names an expression tuple refers to (``("ref", name, subscripts)``)."""
    names, stack = set(), [expr]
    while stack:
        node = stack.pop()
        if isinstance(node, tuple) and node and node[0] == "ref" and len(node) == 3 and isinstance(node[1], str):
            names.add(node[1])
            stack.extend(node[2])
        elif isinstance(node, (tuple, list)):
            stack.extend(node)
    return names
