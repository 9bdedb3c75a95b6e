"""Parser of flat Base Modelica text into a :class:`FlatModel`.

Accepts the subset that a flattened continuous-time model needs: ``Real`` declarations
(scalars and arrays) with ``parameter``/``constant`` and ``input``/``output`` prefixes,
modifiers (``start``, ``fixed``, ``unit``, ``quantity``, ``min``, ``max``, ``nominal``),
bindings and description strings; an ``equation`` section of ``lhs = rhs`` equations.
Names may be dotted (``cart.x``, as rumoca prints them) or quoted (``'cart.x'``, as Base
Modelica specifies). Expressions become small tuples (see :data:`Expr`), evaluated later
by :mod:`fmus.symbolic`.

Anything outside that subset is reported as :class:`FlatModelError` with the line of the
flat text, never skipped silently.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

__all__ = ["FlatModel", "Variable", "Equation", "FlatModelError", "parse"]

# An expression is a tuple whose first item names its kind:
#   ("num", float) ("bool", bool) ("str", text) ("ref", name, subscripts) ("time",)
#   ("call", function, args) ("bin", op, left, right) ("neg", operand) ("not", operand)
#   ("if", [(condition, value), ...], else_value) ("array", items) ("matrix", rows)
#   ("range", start, step, stop)
Expr = tuple


class FlatModelError(Exception):
    """The flat model text is outside the supported subset or malformed."""

    def __init__(self, message: str, line: int | None = None):
        self.line = line
        super().__init__(f"line {line} of the flat model: {message}" if line else message)


@dataclass
class Variable:
    """One declared variable of the flat model."""

    name: str
    shape: tuple[int, ...] = ()
    variability: str = "continuous"  # "parameter", "constant" or "continuous"
    causality: str = "local"  # "input", "output" or "local" (as printed, sub-components too)
    modifiers: dict[str, Expr] = field(default_factory=dict)
    binding: Expr | None = None
    description: str = ""
    line: int = 0

    def attribute(self, name: str):
        """A modifier given as a literal (string, number or boolean), else None."""
        value = self.modifiers.get(name)
        if value is not None and value[0] in ("num", "str", "bool"):
            return value[1]
        return None

    @property
    def unit(self) -> str:
        return self.attribute("unit") or ""


@dataclass
class Equation:
    """``lhs = rhs`` with the line it came from."""

    lhs: Expr
    rhs: Expr
    line: int
    text: str = ""


@dataclass
class FlatModel:
    """A flattened model: its variables in declaration order and its equations."""

    name: str
    description: str
    variables: dict[str, Variable]
    equations: list[Equation]


_TOKEN = re.compile(
    r"""(?P<ws>\s+|//[^\n]*|/\*.*?\*/)
      |(?P<num>\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)
      |(?P<str>"(?:[^"\\]|\\.)*")
      |(?P<qid>'(?:[^'\\]|\\.)*')
      |(?P<id>[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)
      |(?P<op>\.\^|\.\*|\./|\.\+|\.-|<=|>=|==|<>|:=|[-+*/^=<>(){}\[\],;:])
    """,
    re.S | re.X,
)

_KEYWORDS = {"model", "end", "equation", "parameter", "constant", "input", "output", "if",
             "then", "else", "elseif", "and", "or", "not", "true", "false", "initial",
             "algorithm", "discrete", "der", "time", "each", "final", "package", "function",
             "type", "record", "block", "class", "when", "for", "loop", "in"}


def _tokenize(text: str):
    tokens, pos, line = [], 0, 1
    while pos < len(text):
        match = _TOKEN.match(text, pos)
        if not match:
            raise FlatModelError(f"unexpected character {text[pos]!r}", line)
        kind = match.lastgroup
        value = match.group()
        if kind != "ws":
            if kind == "qid":
                kind, value = "id", value[1:-1]
            elif kind == "id" and value in _KEYWORDS:
                kind = "kw"
            tokens.append((kind, value, line))
        line += value.count("\n") if kind == "ws" else 0
        pos = match.end()
    tokens.append(("eof", "", line))
    return tokens


class _Parser:
    def __init__(self, text: str):
        self.tokens = _tokenize(text)
        self.pos = 0

    # -- token helpers --
    @property
    def tok(self):
        return self.tokens[self.pos]

    def line(self):
        return self.tok[2]

    def accept(self, value):
        if self.tok[1] == value and self.tok[0] in ("kw", "op"):
            self.pos += 1
            return True
        return False

    def expect(self, value):
        if not self.accept(value):
            raise FlatModelError(f"expected {value!r}, found {self.tok[1] or 'end of text'!r}", self.line())

    def name(self):
        kind, value, line = self.tok
        if kind != "id":
            raise FlatModelError(f"expected a name, found {value or 'end of text'!r}", line)
        self.pos += 1
        return value

    # -- model structure --
    def model(self) -> FlatModel:
        while self.tok[0] == "kw" and self.tok[1] in ("package",):
            raise FlatModelError("packages in flat text are not supported", self.line())
        if not (self.accept("model") or self.accept("block") or self.accept("class")):
            raise FlatModelError(f"expected 'model', found {self.tok[1] or 'end of text'!r}", self.line())
        name = self.name()
        description = self.description()
        variables: dict[str, Variable] = {}
        equations: list[Equation] = []
        section = "declarations"
        while True:
            kind, value, line = self.tok
            if kind == "kw" and value == "end":
                break
            if kind == "eof":
                raise FlatModelError("text ends before 'end " + name + ";'", line)
            if kind == "kw" and value == "equation":
                self.pos += 1
                section = "equations"
                continue
            if kind == "kw" and value in ("initial", "algorithm", "when", "for"):
                raise FlatModelError(f"'{value}' sections or statements are not supported", line)
            if section == "declarations":
                variable = self.declaration()
                if variable.name in variables:
                    raise FlatModelError(f"variable {variable.name!r} declared twice", line)
                variables[variable.name] = variable
            else:
                equations.append(self.equation())
        self.expect("end")
        self.name()
        self.accept(";")
        return FlatModel(name, description, variables, equations)

    def description(self):
        parts = []
        while self.tok[0] == "str":
            parts.append(_unquote(self.tok[1]))
            self.pos += 1
            self.accept("+")
        return "".join(parts)

    def declaration(self) -> Variable:
        line = self.line()
        variability, causality = "continuous", "local"
        while self.tok[0] == "kw" and self.tok[1] in ("parameter", "constant", "input", "output", "discrete", "final"):
            word = self.tok[1]
            self.pos += 1
            if word in ("parameter", "constant"):
                variability = word
            elif word in ("input", "output"):
                causality = word
            elif word == "discrete":
                raise FlatModelError("discrete variables are not supported", line)
        type_name = self.name()
        if type_name != "Real":
            raise FlatModelError(f"only Real variables are supported, found type {type_name!r}", line)
        shape = self.dimensions()
        name = self.name()
        shape = shape + self.dimensions()
        modifiers = self.modifiers() if self.tok[1] == "(" else {}
        binding = None
        if self.accept("="):
            binding = self.expression()
        description = self.description()
        if self.tok[1] == "annotation":
            raise FlatModelError("annotations in flat text are not supported", line)
        self.expect(";")
        return Variable(name, shape, variability, causality, modifiers, binding, description, line)

    def dimensions(self):
        dims = []
        if self.accept("["):
            while True:
                kind, value, line = self.tok
                if kind != "num" or "." in value:
                    raise FlatModelError(f"array dimensions must be integer literals, found {value!r}", line)
                dims.append(int(value))
                self.pos += 1
                if not self.accept(","):
                    break
            self.expect("]")
        return tuple(dims)

    def modifiers(self):
        self.expect("(")
        result = {}
        while not self.accept(")"):
            while self.tok[0] == "kw" and self.tok[1] in ("each", "final"):
                self.pos += 1
            key = self.name()
            self.expect("=")
            result[key] = self.expression()
            self.accept(",")
        return result

    def equation(self) -> Equation:
        line = self.line()
        start = self.pos
        lhs = self.expression()
        self.expect("=")
        rhs = self.expression()
        self.description()
        self.expect(";")
        text = " ".join(t[1] for t in self.tokens[start:self.pos - 1])
        return Equation(lhs, rhs, line, text)

    # -- expressions, by increasing precedence --
    def expression(self) -> Expr:
        if self.accept("if"):
            branches = [(self.expression(), None)]
            self.expect("then")
            branches[-1] = (branches[-1][0], self.expression())
            while self.accept("elseif"):
                condition = self.expression()
                self.expect("then")
                branches.append((condition, self.expression()))
            self.expect("else")
            return ("if", branches, self.expression())
        return self.range_expression()

    def range_expression(self):
        first = self.logical_or()
        if self.tok[1] == ":" and self.tok[0] == "op":
            self.pos += 1
            second = self.logical_or()
            if self.accept(":"):
                return ("range", first, second, self.logical_or())
            return ("range", first, ("num", 1.0), second)
        return first

    def logical_or(self):
        left = self.logical_and()
        while self.accept("or"):
            left = ("bin", "or", left, self.logical_and())
        return left

    def logical_and(self):
        left = self.logical_not()
        while self.accept("and"):
            left = ("bin", "and", left, self.logical_not())
        return left

    def logical_not(self):
        if self.accept("not"):
            return ("not", self.logical_not())
        return self.relation()

    def relation(self):
        left = self.arithmetic()
        if self.tok[0] == "op" and self.tok[1] in ("<", "<=", ">", ">=", "==", "<>"):
            op = self.tok[1]
            self.pos += 1
            return ("bin", op, left, self.arithmetic())
        return left

    def arithmetic(self):
        if self.tok[0] == "op" and self.tok[1] in ("-", "+", ".-", ".+"):
            op = self.tok[1]
            self.pos += 1
            term = self.term()
            left = ("neg", term) if op in ("-", ".-") else term
        else:
            left = self.term()
        while self.tok[0] == "op" and self.tok[1] in ("+", "-", ".+", ".-"):
            op = self.tok[1].lstrip(".")
            self.pos += 1
            left = ("bin", op, left, self.term())
        return left

    def term(self):
        left = self.factor()
        while self.tok[0] == "op" and self.tok[1] in ("*", "/", ".*", "./"):
            op = self.tok[1]
            self.pos += 1
            left = ("bin", op, left, self.factor())
        return left

    def factor(self):
        base = self.primary()
        if self.tok[0] == "op" and self.tok[1] in ("^", ".^"):
            op = self.tok[1]
            self.pos += 1
            if self.tok[0] == "op" and self.tok[1] in ("-", "+"):
                # Modelica forbids a sign here, but printers emit it; accept as a unary.
                sign = self.tok[1]
                self.pos += 1
                exponent = self.primary()
                exponent = ("neg", exponent) if sign == "-" else exponent
            else:
                exponent = self.primary()
            return ("bin", op, base, exponent)
        return base

    def primary(self):
        kind, value, line = self.tok
        if kind == "num":
            self.pos += 1
            return ("num", float(value))
        if kind == "str":
            self.pos += 1
            return ("str", _unquote(value))
        if kind == "kw" and value in ("true", "false"):
            self.pos += 1
            return ("bool", value == "true")
        if kind == "kw" and value == "time":
            self.pos += 1
            return ("time",)
        if kind == "kw" and value in ("der", "initial"):
            self.pos += 1
            return ("call", value, self.arguments())
        if kind == "op" and value == "(":
            self.pos += 1
            inner = self.expression()
            self.expect(")")
            return inner
        if kind == "op" and value == "{":
            self.pos += 1
            items = []
            while not self.accept("}"):
                items.append(self.expression())
                self.accept(",")
            return ("array", items)
        if kind == "op" and value == "[":
            self.pos += 1
            rows, row = [], []
            while True:
                row.append(self.expression())
                if self.accept(","):
                    continue
                if self.accept(";"):
                    rows.append(row)
                    row = []
                    continue
                self.expect("]")
                rows.append(row)
                return ("matrix", rows)
        if kind == "id":
            self.pos += 1
            if self.tok[1] == "(" and self.tok[0] == "op":
                return ("call", value, self.arguments())
            subscripts = []
            if self.accept("["):
                while True:
                    subscripts.append(self.expression())
                    if not self.accept(","):
                        break
                self.expect("]")
            return ("ref", value, tuple(subscripts))
        raise FlatModelError(f"unexpected {value or 'end of text'!r} in an expression", line)

    def arguments(self):
        self.expect("(")
        args = []
        while not self.accept(")"):
            args.append(self.expression())
            if self.tok[1] == "=" and self.tok[0] == "op":
                raise FlatModelError("named function arguments are not supported", self.line())
            self.accept(",")
        return args


def _unquote(text: str) -> str:
    return text[1:-1].replace('\\"', '"').replace("\\\\", "\\")


def parse(text: str) -> FlatModel:
    """Parse flat Base Modelica text.

    Examples
    --------
    >>> m = parse('model M "demo" Real x(start = 1, fixed = true); equation der(x) = -x; end M;')
    >>> m.name, list(m.variables), m.equations[0].text
    ('M', ['x'], 'der ( x ) = - x')
    """
    return _Parser(text).model()
