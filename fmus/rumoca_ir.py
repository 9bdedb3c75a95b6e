"""Reader of rumoca's flat IR (``Model.to_dict("flat")``, rumoca 0.10) into a FlatModel.

The IR is a tree of tagged dictionaries (``{"Binary": {...}}``, ``{"VarRef": {...}}``).
Every tag this reader knows becomes an expression tuple of :mod:`ip3d.fmus.flat`; any other
tag, field or form is a :class:`~ip3d.fmus.flat.FlatModelError` naming it with the file and
line of the ``.mo`` source it came from -- never skipped. That is what keeps a model the
back end does not understand from becoming a wrong FMU.
"""
from __future__ import annotations

import itertools
import math

from ip3d.fmus.flat import (Assertion, Equation, FlatModel, FlatModelError, Function, Statement, Variable,
                   WhenClause, referenced_names)
from ip3d.fmus.algorithms import read_algorithm
from ip3d.fmus.connectors import connector_refusal, equation_origin
from ip3d.fmus.frontend import FlatSource
from ip3d.fmus.tables import TABLE_FUNCTIONS, TableObjects

__all__ = ["read_flat_ir"]

_BINARY = {"Add": "+", "Sub": "-", "Mul": "*", "Div": "/", "Exp": "^",
           "AddElem": ".+", "SubElem": ".-", "MulElem": ".*", "DivElem": "./", "ExpElem": ".^",
           "Lt": "<", "Le": "<=", "Gt": ">", "Ge": ">=", "Eq": "==", "Neq": "<>",
           "And": "and", "Or": "or"}

# rumoca's builtin tags -> Modelica names
_BUILTINS = {
    "Der": "der", "Pre": "pre", "Abs": "abs", "Sign": "sign", "Sqrt": "sqrt", "Div": "div",
    "Mod": "mod", "Rem": "rem", "Floor": "floor", "Ceil": "ceil", "Min": "min", "Max": "max",
    "Sin": "sin", "Cos": "cos", "Tan": "tan", "Asin": "asin", "Acos": "acos", "Atan": "atan",
    "Atan2": "atan2", "Sinh": "sinh", "Cosh": "cosh", "Tanh": "tanh", "Exp": "exp", "Log": "log",
    "Log10": "log10", "Edge": "edge", "Change": "change", "Reinit": "reinit", "Sample": "sample",
    "Initial": "initial", "Terminal": "terminal", "NoEvent": "noEvent", "Smooth": "smooth",
    "Homotopy": "homotopy", "SemiLinear": "semiLinear", "Delay": "delay", "Integer": "integer",
    "Sum": "sum", "Product": "product", "Ndims": "ndims", "Size": "size", "Scalar": "scalar",
    "Vector": "vector", "Matrix": "matrix", "Identity": "identity", "Diagonal": "diagonal",
    "Zeros": "zeros", "Ones": "ones", "Fill": "fill", "Linspace": "linspace",
    "Transpose": "transpose", "OuterProduct": "outerProduct", "Symmetric": "symmetric",
    "Cross": "cross", "Skew": "skew", "Cat": "cat",
}

# external "builtin" functions of MSL (Modelica.Math) -> the built-in the back end evaluates
_EXTERNAL_BUILTINS = {name: name for name in (
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "exp", "log", "log10",
    "sqrt", "abs", "sign", "floor", "ceil")}


def _error_function(ir: dict, name: str) -> bool:
    """Whether ``name`` is MSL's ``Modelica.Utilities.Streams.error`` (or a copy of it): no
    outputs, one String input, ``external "C" ModelicaError(string)``. A call statement of it
    is ``assert(false, message)`` where it runs."""
    body = (ir.get("functions") or {}).get(name)
    external = body.get("external") if isinstance(body, dict) else None
    return isinstance(external, dict) and external.get("function_name") == "ModelicaError" \
        and not body.get("outputs") and [i.get("type_name") for i in body.get("inputs") or []] == ["String"]


def _builtin_external(external) -> bool:
    return (isinstance(external, dict) and external.get("language") == "builtin"
            and external.get("function_name") in _EXTERNAL_BUILTINS)


_VARIABILITY = {"Parameter": "parameter", "Constant": "constant", "Discrete": "discrete", "Empty": "continuous"}
_CAUSALITY = {"Input": "input", "Output": "output", "Empty": "local"}


def _tag(node):
    """The single key of a tagged dict and its body."""
    if isinstance(node, dict) and len(node) == 1:
        (key, body), = node.items()
        return key, body
    if isinstance(node, str):
        return node, None
    return None, node


class _Reader:
    def __init__(self, source: FlatSource):
        self.source = source
        self.where = None  # location of the equation being read
        self.text = ""
        ordinals = source.ir.get("enum_literal_ordinals", {})
        self.enum_literals: dict[str, int] = {k: v for k, v in ordinals.items() if "'" not in k}
        self.binders: dict[str, int] = {}  # for-equation indices while a template is read
        self.tables = TableObjects(self)  # MSL's CombiTimeTable objects (fmus/tables.py)
        self.initial_checks: list[Assertion] = []  # calls of an initial algorithm for their asserts

    # -- locations ---------------------------------------------------------------------------
    def locate(self, span):
        location = self.source.location(span)
        return location

    def excerpt(self, span) -> str:
        if not isinstance(span, dict) or span.get("source") not in self.source.files:
            return ""
        _, text = self.source.files[span["source"]]
        raw = text.encode()[int(span.get("start", 0)):int(span.get("end", 0))]
        return " ".join(raw.decode(errors="replace").split())[:160]

    def fail(self, message, span=None):
        location = self.locate(span) if span else None
        raise FlatModelError(message, location or self.where, self.text if location is None else self.excerpt(span))

    def enter(self, span):
        self.where = self.locate(span)
        self.text = self.excerpt(span)

    # -- expressions ---------------------------------------------------------------------------
    def expr(self, node):
        kind, body = _tag(node)
        span = body.get("span") if isinstance(body, dict) else None
        if kind == "Literal":
            value_kind, value = _tag(body["value"])
            if value_kind in ("Real", "Integer"):
                return ("num", float(value))
            if value_kind == "Boolean":
                return ("bool", bool(value))
            if value_kind == "String":
                return ("str", str(value))
            self.fail(f"literal of kind {value_kind!r} is not supported", span)
        if kind == "VarRef":
            name = body["name"]["name"]
            subs = tuple(self.subscript(s) for s in body.get("subscripts", []))
            if name == "time" and not subs:
                return ("time",)
            if name in self.binders and not subs:
                return ("num", float(self.binders[name]))
            if name in self.enum_literals:
                type_name = name.rsplit(".", 1)[0]
                return ("enum", type_name, self.enum_literals[name])
            if not subs and name in self.source.structural and \
                    (self.source.ir.get("variable_type_names") or {}).get(name) == "Integer":
                value = self.build_time_integer(node)  # a structural size (nout): its value
                if value is not None:
                    return ("num", float(value))
            return ("ref", name, subs)
        if kind == "Binary":
            op = _BINARY.get(body["op"])
            if op is None:
                self.fail(f"operator {body['op']!r} is not supported", span)
            return ("bin", op, self.expr(body["lhs"]), self.expr(body["rhs"]))
        if kind == "Unary":
            op = body["op"]
            if op in ("Minus", "DotMinus"):
                return ("neg", self.expr(body["rhs"]))
            if op in ("Plus", "DotPlus"):
                return self.expr(body["rhs"])
            if op == "Not":
                return ("not", self.expr(body["rhs"]))
            self.fail(f"unary operator {op!r} is not supported", span)
        if kind == "BuiltinCall":
            name = _BUILTINS.get(body["function"])
            if name is None:
                self.fail(f"built-in {body['function']!r} is not supported", span)
            return ("call", name, tuple(self.expr(a) for a in body["args"]))
        if kind == "FunctionCall":
            name = body["name"]["name"]
            if name in TABLE_FUNCTIONS:
                return self.tables.call(name, tuple(self.expr(a) for a in body["args"]), span)
            if body.get("is_constructor"):
                self.fail(f"record constructor {name}() is not supported", span)
            return ("fcall", name, tuple(self.expr(a) for a in body["args"]))
        if kind == "If":
            # a condition that a for loop's index makes constant picks its branch, and the
            # branches not taken are not read (StateGraph's `if i == 1 then ... else port[i-1]`)
            branches = []
            for raw, value in body["branches"]:
                condition = self.expr(raw)
                truth = _constant_truth(condition)
                if truth is None:  # a comparison of sizes and structural Integers (n > 0)
                    truth = self.build_time_truth(raw)
                if truth is False:
                    continue
                if truth is True and not branches:
                    return self.expr(value)
                branches.append((condition, self.expr(value)))
            if not branches:
                return self.expr(body["else_branch"])
            return ("if", branches, self.expr(body["else_branch"]))
        if kind == "Array":
            items = tuple(self.expr(e) for e in body["elements"])
            layout = body.get("kind", "Array")
            if layout == "Array":
                return ("array", items)
            if layout == "Horizontal":
                return ("hcat", items)
            if layout == "Vertical":
                return ("vcat", items)
            self.fail(f"array constructor of kind {layout!r} is not supported", span)
        if kind == "Tuple":
            return ("tuple", tuple(self.expr(e) for e in body["elements"]))
        if kind == "Range":
            step = self.expr(body["step"]) if body.get("step") is not None else ("num", 1.0)
            return ("range", self.expr(body["start"]), step, self.expr(body["end"]))
        if kind == "Index":
            base = self.expr(body["base"])
            subs = tuple(self.subscript(s) for s in body.get("subscripts", []))
            if base[0] == "ref" and not base[2]:
                return ("ref", base[1], subs)
            self.fail("subscripts of an expression (other than a variable) are not supported", span)
        if kind == "ArrayComprehension":
            return self.comprehension(body, span)
        if kind == "FieldAccess":
            access = self.field_access(body)
            if access is None:
                self.fail(f"record field access (.{body.get('field')}) is not supported", span)
            return access
        self.fail(f"expression of kind {kind!r} is not supported", span)

    def comprehension(self, body, span):
        """``{e for i in a:b}`` (MLS 10.4.2.1) as the array of ``e`` at each ``i``, the range's
        bounds known at build time (literals, constants, structural parameters, sizes)."""
        indices = body.get("indices") or []
        if len(indices) != 1 or body.get("filter") is not None:
            self.fail("array comprehensions with several indices or a filter are not supported", span)
        index = indices[0]
        range_kind, range_body = _tag(index.get("range"))
        if range_kind != "Range":
            self.fail("an array comprehension over anything but a range a:b or a:s:b is not supported", span)
        bounds = [self.build_time_integer(range_body.get(key)) if range_body.get(key) is not None else 1
                  for key in ("start", "step", "end")]
        if any(b is None for b in bounds) or bounds[1] == 0:
            self.fail("the range of an array comprehension must be known at build time (integer literals, "
                      "constants, structural parameters, sizes)", span)
        start, step, stop = bounds
        outer = dict(self.binders)
        items = []
        try:
            for value in range(start, stop + (1 if step > 0 else -1), step):
                self.binders = {**outer, index["name"]: value}
                items.append(self.expr(body["expr"]))
        finally:
            self.binders = outer
        return ("array", tuple(items))

    def build_time_truth(self, node) -> bool | None:
        """True or False for a comparison of build-time integers (:meth:`build_time_integer`)."""
        kind, body = _tag(node)
        ops = {"Lt": int.__lt__, "Le": int.__le__, "Gt": int.__gt__, "Ge": int.__ge__, "Eq": int.__eq__,
               "Neq": int.__ne__}
        if kind != "Binary" or body.get("op") not in ops:
            return None
        a, b = self.build_time_integer(body["lhs"]), self.build_time_integer(body["rhs"])
        return None if a is None or b is None else ops[body["op"]](a, b)

    def build_time_integer(self, node, depth=0) -> int | None:
        """The integer an IR expression is at build time, or None: integer literals, a for
        loop's index, constants and structural parameters by their bindings, ``size(a, k)``
        of an array of known dimensions, ``+ - *`` of those."""
        if depth > 50:
            return None
        kind, body = _tag(node)
        if kind == "Literal":
            value_kind, value = _tag(body["value"])
            if value_kind in ("Integer", "Real") and float(value).is_integer():
                return int(value)
            return None
        if kind == "VarRef":
            name = body["name"]["name"]
            if body.get("subscripts"):
                return None
            if name in self.binders:
                return self.binders[name]
            variable = self.source.ir["variables"].get(name)
            if variable is None or variable.get("dims"):
                return None
            variability, _ = _tag(variable.get("variability", "Empty"))
            if not (variability == "Constant" or (variability == "Parameter" and name in self.source.structural)):
                return None
            binding = variable.get("binding")
            return None if binding is None else self.build_time_integer(binding, depth + 1)
        if kind == "BuiltinCall" and body.get("function") == "Size" and len(body.get("args") or []) == 2:
            array_kind, array = _tag(body["args"][0])
            axis = self.build_time_integer(body["args"][1], depth + 1)
            if array_kind != "VarRef" or array.get("subscripts") or axis is None:
                return None
            variable = self.source.ir["variables"].get(array["name"]["name"])
            dims = (variable or {}).get("dims") or []
            return int(dims[axis - 1]) if 1 <= axis <= len(dims) else None
        if kind == "BuiltinCall" and body.get("function") in ("Max", "Min") and body.get("args"):
            items, stack = [], list(body["args"])
            while stack:  # max(a, b), max({a, b}), max([a; b])
                item_kind, item = _tag(stack.pop(0))
                if item_kind == "Array":
                    stack = list(item["elements"]) + stack
                else:
                    items.append(self.build_time_integer({item_kind: item}, depth + 1))
            if not items or any(i is None for i in items):
                return None
            return max(items) if body["function"] == "Max" else min(items)
        if kind == "Binary" and body.get("op") in ("Add", "Sub", "Mul"):
            a, b = self.build_time_integer(body["lhs"], depth + 1), self.build_time_integer(body["rhs"], depth + 1)
            if a is None or b is None:
                return None
            return a + b if body["op"] == "Add" else a - b if body["op"] == "Sub" else a * b
        if kind == "Unary" and body.get("op") == "Minus":
            value = self.build_time_integer(body["rhs"], depth + 1)
            return None if value is None else -value
        return None

    def field_access(self, body):
        """``a[k].f`` of an array of components, the index constant once a for loop's is
        (StateGraph's ``inPort[i-1].occupied``), as the flattened ``a[k].f``; ``a.f`` as the
        vector of the elements' ``a[1].f``, ``a[2].f``, ...; None for anything else (a
        record-valued expression)."""
        base = self.expr(body["base"])
        field = body.get("field")
        if base[0] != "ref" or not isinstance(field, str):
            return None
        names = self.source.ir["variables"]
        if base[2]:
            indices = [_integer_value(s) for s in base[2]]
            if any(i is None for i in indices):
                return None
            name = f"{base[1]}[{','.join(map(str, indices))}].{field}"
            return ("ref", name, ()) if name in names else None
        if f"{base[1]}.{field}" in names:
            return ("ref", f"{base[1]}.{field}", ())
        items, k = [], 1
        while f"{base[1]}[{k}].{field}" in names:
            items.append(("ref", f"{base[1]}[{k}].{field}", ()))
            k += 1
        return ("array", tuple(items)) if items else None

    def subscript(self, node):
        kind, body = _tag(node)
        if kind == "Index":
            return ("num", float(body["value"]))
        if kind == "Expr":
            return self.expr(body["expr"])
        if kind == "Colon":
            return ("colon",)
        self.fail(f"subscript of kind {kind!r} is not supported")

    def for_equations(self, entries, structured) -> list[Equation]:
        """The equations, those of ``for`` loops expanded from their templates.

        rumoca 0.10.2 expands ``for i in 1:n loop der(x[i]) = f(i); end for;`` with
        ``der(x[i]) = 0`` for every i >= 3 (its expanded equations are wrong, its
        ``structured_equations`` templates right), so the loops' equations are read from
        the templates here. Array equations (rumoca's own ``__array`` binders) keep the
        expanded form.
        """
        templated = set()  # the entries read from a template: their expanded form is not read
        for block in structured or []:
            if not any(b["display_name"].startswith("__") for b in block["domain"]["binders"]):
                if not (block.get("template") or {}).get("body"):
                    # (rumoca's own expansion of a for-equation can be wrong: never taken unchecked)
                    if self._literal_expansion(block, entries):
                        continue
                    self.fail("a for-equation that rumoca's flat IR gives without its template (its expanded "
                              "equations cannot be checked against it) is not supported", block.get("span"))
                points = math.prod(len(range(b["lower"], b["upper"] + (1 if b["step"] > 0 else -1), b["step"]))
                                   for b in block["domain"]["binders"])
                first = block["first_equation_index"]
                templated.update(range(first, first + points * block["equations_per_point"]))
        equations = [None if k in templated else self.residual_equation(e) for k, e in enumerate(entries)]
        for block in structured or []:
            binders = block["domain"]["binders"]
            if any(b["display_name"].startswith("__") for b in binders) or not (block.get("template") or {}).get("body"):
                continue  # (an expansion without a template was checked above: read as expanded)
            points = list(itertools.product(*[range(b["lower"], b["upper"] + (1 if b["step"] > 0 else -1), b["step"])
                                              for b in binders]))
            body = block["template"]["body"]
            per_point = block["equations_per_point"]
            first = block["first_equation_index"]
            if len(body) != per_point or first + len(points) * per_point > len(entries):
                self.fail("a for-equation's template does not match its expansion (rumoca's flat IR)",
                          block.get("span"))
            for k, point in enumerate(points):
                self.binders = {b["display_name"]: value for b, value in zip(binders, point)}
                try:
                    for j, residual in enumerate(body):
                        index = first + k * per_point + j
                        equations[index] = self.residual_equation({"residual": residual,
                                                                   "span": entries[index].get("span")})
                finally:
                    self.binders = {}
        if any(equation is None for equation in equations):
            self.fail("a for-equation's template does not cover its expansion (rumoca's flat IR)")
        return equations

    def _literal_expansion(self, block, entries) -> bool:
        """Whether a for-equation without a template is one whose expansion can be checked
        against the source alone: one binder, every expanded equation ``v[i]... = literal``
        with its point's index ``[i]`` in ``v``'s name and the literal's own text at its span
        (MSL's StateGraph ``for i in 1:n loop if cardinality(suspend[i]) == 0 then
        suspend[i].reset = false; ...``, the if-equation resolved by rumoca). rumoca's wrong
        expansions (``der(x[i]) = 0`` for i >= 3) are literals without that text."""
        binders = block["domain"]["binders"]
        if len(binders) != 1 or binders[0]["step"] == 0:
            return False
        b = binders[0]
        points = list(range(b["lower"], b["upper"] + (1 if b["step"] > 0 else -1), b["step"]))
        per_point, first = block["equations_per_point"], block["first_equation_index"]
        if not points or first + len(points) * per_point > len(entries):
            return False
        for k, point in enumerate(points):
            for j in range(per_point):
                kind, body = _tag(entries[first + k * per_point + j].get("residual"))
                if kind != "Binary" or body.get("op") != "Sub":
                    return False
                lhs_kind, lhs = _tag(body["lhs"])
                rhs_kind, rhs = _tag(body["rhs"])
                if lhs_kind != "VarRef" or rhs_kind != "Literal" or f"[{point}]" not in lhs["name"]["name"]:
                    return False
                value_kind, value = _tag(rhs.get("value"))
                written = self.excerpt(rhs.get("span"))
                if value_kind == "Boolean":
                    if written != ("true" if value else "false"):
                        return False
                elif value_kind in ("Integer", "Real"):
                    try:
                        if float(written) != float(value):
                            return False
                    except ValueError:
                        return False
                else:
                    return False
        return True

    def residual_equation(self, entry) -> Equation:
        self.enter(entry.get("span"))
        origin = equation_origin(entry)
        if origin:  # rumoca's span of a generated equation is the connect(); say what it means
            self.text = f"{origin}; {self.text}" if self.text else origin
        kind, body = _tag(entry["residual"])
        if kind == "Binary" and body["op"] == "Sub":
            return Equation(self.expr(body["lhs"]), self.expr(body["rhs"]), self.where, self.text)
        return Equation(self.expr(entry["residual"]), ("num", 0.0), self.where, self.text)

    # -- when clauses and statements -----------------------------------------------------------
    def when_branch(self, branch):
        self.enter(branch.get("span"))
        condition = self.expr(branch["condition"])
        statements = []
        for item in branch["equations"]:
            kind, body = _tag(item)
            span = body.get("span") if isinstance(body, dict) else None
            location = self.locate(span) or self.where
            text = self.excerpt(span) or self.text
            if kind == "Assign":
                target = body["target"]
                statements.append(Statement("assign", (self.target(target), self.expr(body["value"])), location, text))
            elif kind == "Reinit":
                statements.append(Statement("reinit", (self.target(body["state"]), self.expr(body["value"])), location, text))
            elif kind == "Assert":
                statements.append(Statement("assert", (self.expr(body["condition"]), self.expr(body["message"]),
                                                       self.expr(body["level"]) if body.get("level") else None),
                                            location, text))
            elif kind == "Terminate":
                statements.append(Statement("terminate", (self.expr(body["message"]),), location, text))
            else:
                self.fail(f"'{kind}' inside a when clause is not supported", span)
        return condition, statements

    def initial_algorithm(self, section) -> list[Statement]:
        """An initial algorithm section as its assignments, in order. Each variable is assigned
        once and read only after its assignment (then the section means what its statements
        as initial equations of those variables mean: MSL's sources set their counters so);
        anything else is refused at its statement."""
        statements, assigned = [], set()
        items = section.get("statements") or []
        # what each statement assigns: a name read before (or by) its own assignment is refused
        targets = [".".join(part["ident"] for part in _tag(item)[1]["comp"]["parts"])
                   if _tag(item)[0] == "Assignment" else None for item in items]
        for k, item in enumerate(items):
            kind, body = _tag(item)
            span = body.get("span") or (body.get("comp") or {}).get("span") if isinstance(body, dict) else None
            self.enter(span or section.get("span"))
            if kind == "FunctionCall" and not body.get("outputs"):
                # a call for its asserts (BooleanTable's isValidTable(table)): they are checked
                # with the model's asserts (fmus/symbolic.py), a superset of the initialization
                name = body["comp"]["name"]
                function = (self.source.ir.get("functions") or {}).get(name) or {}
                if function.get("outputs"):
                    self.fail(f"the initial algorithm calls {name} and drops its results: not supported", span)
                call = ("fcall", name, tuple(self.expr(a) for a in body.get("args") or []))
                self.initial_checks.append(Assertion(("checks", call), "", "error", self.where, self.text))
                continue
            if kind != "Assignment":
                self.fail(f"'{kind}' in an initial algorithm is not supported (only assignments, each variable "
                          f"once); write it as initial equations", span)
            parts = body["comp"]["parts"]
            if any(part.get("subs") for part in parts[:-1]):
                self.fail("an initial algorithm's assignment into an array of components is not supported", span)
            name = ".".join(part["ident"] for part in parts)
            subs = tuple(self.subscript(sub) for sub in parts[-1].get("subs", []))
            value = self.expr(body["value"])
            if name in assigned:
                self.fail(f"the initial algorithm assigns {name} twice; write it as initial equations", span)
            later = [n for n in referenced_names(value) if n in targets[k:]]
            if later:
                self.fail(f"the initial algorithm reads {later[0]} before it assigns it (the value before the "
                          f"algorithm); write it as initial equations", span)
            assigned.add(name)
            statements.append(Statement("assign", (("ref", name, subs), value), self.where, self.text))
        return statements

    def target(self, target):
        if isinstance(target, str):
            return ("ref", target, ())
        return self.expr(target)

    # -- functions -------------------------------------------------------------------------------
    def function(self, name, body) -> Function:
        external = body.get("external")
        if external and not _builtin_external(external):
            language = external.get("language") if isinstance(external, dict) else None
            self.fail(f"external function {name} (external \"{language or '?'}\": a C library) is not supported",
                      body.get("span"))
        def params(items):
            out = []
            for item in items:
                dims = tuple(int(d) for d in item.get("effective_type", {}).get("dimensions", []) or [])
                if 0 in dims and len(item.get("shape_expr") or []) == len(dims):
                    # a size given by an expression (Real r[size(c, 1)]): evaluated at each call
                    dims = tuple(d if d else self.subscript(e) for d, e in zip(dims, item["shape_expr"]))
                if item.get("type_name") not in ("Real", "Integer", "Boolean"):
                    self.fail(f"function {name}: argument {item['name']} of type {item.get('type_name')} is not supported")
                default = self.expr(item["default"]) if item.get("default") is not None else None
                out.append((item["name"], dims, default))
            return out
        inputs, outputs = params(body["inputs"]), params(body["outputs"])
        if external:
            # external "builtin": the Modelica built-in of that name (Modelica.Math.sin is sin)
            if len(outputs) != 1 or external.get("output_name") not in (None, outputs[0][0]):
                self.fail(f"external \"builtin\" function {name} with {len(outputs)} outputs is not supported",
                          body.get("span"))
            args = tuple(self.expr(a) for a in external.get("args") or [])
            if not external.get("args"):
                args = tuple(("ref", n, ()) for n, _, _ in inputs)
            call = ("call", _EXTERNAL_BUILTINS[external["function_name"]], args)
            return Function(name, inputs, outputs, [], [("assign", ("ref", outputs[0][0], ()), call)])
        statements = list(body["body"])
        if statements and _tag(statements[-1])[0] == "Return":
            statements.pop()  # a return at the end of the algorithm changes nothing
        return Function(name, inputs, outputs, params(body.get("locals", [])),
                        [self.statement(s, name) for s in statements])

    def statement(self, node, where):
        kind, body = _tag(node)
        if isinstance(body, dict) and body.get("span") is not None:
            self.enter(body.get("span"))
        if kind == "Assignment":
            parts = body["comp"]["parts"]
            if len(parts) != 1:
                self.fail(f"function {where}: assignment to a dotted name is not supported")
            subs = tuple(self.subscript(s) for s in parts[0].get("subs", []))
            return ("assign", ("ref", parts[0]["ident"], subs), self.expr(body["value"]))
        if kind == "If":
            blocks = [(self.expr(b["cond"]), [self.statement(s, where) for s in b["stmts"]]) for b in body["cond_blocks"]]
            return ("if", blocks, [self.statement(s, where) for s in body.get("else_block") or []])
        if kind == "Assert":
            message_kind, _ = _tag(body["message"])
            message = self.expr(body["message"]) if message_kind == "Literal" else ("str", f"assertion failed: {self.text}")
            if message[0] != "str":
                self.fail(f"function {where}: the message of an assert must be a string")
            level = "error"
            if body.get("level") is not None:
                value = self.expr(body["level"])
                level = {("num", 1.0): "warning", ("num", 2.0): "error"}.get(value[:2]) if value[0] == "num" else \
                    {1: "warning", 2: "error"}.get(value[2]) if value[0] == "enum" else None
                if level is None:
                    self.fail(f"function {where}: the level of an assert must be AssertionLevel.warning or .error")
            return ("assert", self.expr(body["condition"]), message[1], level, self.where, self.text)
        if kind == "Return":
            self.fail(f"function {where}: a return before the end of the algorithm is not supported")
        if kind == "For":
            indices = body.get("indices") or []
            statements = [self.statement(s, where) for s in body.get("equations") or []]
            for index in reversed(indices):  # for i in a, j in b loop: i outermost
                statements = [("for", index["ident"], self.expr(index["range"]), statements)]
            return statements[0] if statements else ("for", "_", ("array", ()), [])
        if kind == "FunctionCall":
            targets = []
            for output in body.get("outputs") or []:
                parts = output.get("parts") or []
                if len(parts) != 1:
                    self.fail(f"function {where}: an output of a call into a dotted name is not supported")
                targets.append(("ref", parts[0]["ident"], tuple(self.subscript(x) for x in parts[0].get("subs", []))))
            if not targets and _error_function(self.source.ir, body["comp"]["name"]):
                # Modelica.Utilities.Streams.error(message): the call stops the simulation with
                # its message, an assert(false, message) where it runs (its branch of an if)
                args = body.get("args") or []
                literal = bool(args) and _tag(args[0])[0] == "Literal"
                message = self.expr(args[0]) if literal else ("str", f"error: {self.text}")
                if message[0] != "str":
                    self.fail(f"function {where}: the message of Streams.error must be a string")
                return ("assert", ("bool", False), message[1], "error", self.where, self.text)
            if not targets:
                self.fail(f"function {where}: a call whose results are not assigned is not supported")
            return ("call", body["comp"]["name"], tuple(self.expr(a) for a in body.get("args") or []), targets)
        if kind == "While":
            block = body.get("block") or {}
            if "cond" not in block:
                self.fail(f"function {where}: a while loop without its condition in rumoca's IR")
            return ("while", self.expr(block["cond"]), [self.statement(s, where) for s in block.get("stmts") or []],
                    self.where, self.text)
        self.fail(f"function {where}: statement {kind!r} is not supported")

    # -- variables -------------------------------------------------------------------------------
    def variable(self, name, body, enum_types) -> Variable:
        self.enter(body.get("source_span"))
        variability_kind, _ = _tag(body.get("variability", "Empty"))
        causality_kind, _ = _tag(body.get("causality", "Empty"))
        if variability_kind not in _VARIABILITY:
            self.fail(f"variability {variability_kind!r} of {name} is not supported")
        if causality_kind not in _CAUSALITY:
            self.fail(f"causality {causality_kind!r} of {name} is not supported")
        refusal = connector_refusal(name, body)
        if refusal:
            self.fail(refusal)
        type_name = self.source.ir.get("variable_type_names", {}).get(name, "Real")
        if type_name not in ("Real", "Integer", "Boolean"):
            full = enum_types.get(type_name)
            if full is None:  # a name relative to its scope (Types.LimiterHomotopy): the one type it ends
                endings = [f for f in enum_types.values() if f.endswith("." + type_name)]
                full = endings[0] if len(set(endings)) == 1 else None
            if full is None:
                self.fail(f"variable {name} has type {type_name}, which is not supported "
                          f"(Real, Integer, Boolean and enumerations are)")
            type_name = "enum:" + full
        modifiers = {}
        for key in ("start", "fixed", "min", "max", "nominal"):
            value = body.get(key)
            if value is None:
                continue
            if key == "fixed":
                values = value if isinstance(value, list) else [value]
                if len(set(map(bool, values))) != 1:
                    self.fail(f"{name}: different fixed attributes per element are not supported")
                modifiers[key] = ("bool", bool(values[0]))
            else:
                modifiers[key] = self.expr(value)
        binding = self.expr(body["binding"]) if body.get("binding") is not None else None
        if body.get("binding_from_modification") is None:
            pass
        return Variable(
            name=name, shape=tuple(int(d) for d in body.get("dims", [])), type=type_name,
            variability=_VARIABILITY[variability_kind], causality=_CAUSALITY[causality_kind],
            modifiers=modifiers, unit=body.get("unit") or "", quantity=body.get("quantity") or "",
            binding=binding, description=body.get("description") or "", location=self.where,
            protected=bool(body.get("is_protected")), structural=name in self.source.structural,
            state_select=str(body.get("state_select") or "Default").lower(),
            final=bool(self.source.ir.get("variable_final_flags", {}).get(name)))


_KNOWN_KEYS = {
    "predefined_string_declaration", "predefined_types", "effective_types", "enumeration_types",
    "type_ids_by_def_id", "enumeration_type_roots", "variables", "record_instances", "record_types",
    "variable_type_names", "variable_final_flags", "equations", "structured_equations",
    "assert_equations", "initial_equations", "initial_structured_equations",
    "initial_assert_equations", "algorithms", "initial_algorithms", "when_chains", "functions",
    "is_partial", "class_type", "model_description", "definite_roots", "branches", "optional_edges",
    "potential_roots", "parameter_branch_selections", "top_level_connectors",
    "top_level_input_components", "oc_break_edge_scalar_count", "enum_literal_ordinals",
    "instance_relations",
}


def _constant_truth(expr) -> bool | None:
    """True or False for a comparison of constants (``i == 1`` with ``i`` bound), else None."""
    if expr[0] == "bool":
        return bool(expr[1])
    if expr[0] == "bin" and expr[1] in ("==", "<>", "<", "<=", ">", ">="):
        a, b = _integer_value(expr[2]), _integer_value(expr[3])
        if a is None or b is None:
            return None
        return {"==": a == b, "<>": a != b, "<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[expr[1]]
    return None


def _integer_value(expr) -> int | None:
    """The integer an index expression of constants is (``i - 1`` with ``i`` bound), else None."""
    kind = expr[0]
    if kind == "num":
        value = expr[1]
    elif kind == "neg":
        inner = _integer_value(expr[1])
        return None if inner is None else -inner
    elif kind == "bin" and expr[1] in ("+", "-", "*"):
        a, b = _integer_value(expr[2]), _integer_value(expr[3])
        if a is None or b is None:
            return None
        value = a + b if expr[1] == "+" else a - b if expr[1] == "-" else a * b
    else:
        return None
    return int(value) if float(value).is_integer() else None


def _called_functions(ir: dict, skipped_variables: set[str]) -> set[str]:
    """The functions the IR calls, outside the skipped variables (table objects, whose
    constructor reads Strings) and the table functions, and those these functions call."""
    functions = ir.get("functions") or {}
    called, stack = set(), [value for key, value in ir.items() if key not in ("variables", "functions")]
    stack.extend(body for name, body in ir["variables"].items() if name not in skipped_variables)
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            for key in ("FunctionCall",):
                call = node.get(key)
                if isinstance(call, dict):
                    name = (call.get("name") or {}).get("name") if isinstance(call.get("name"), dict) else \
                        (call.get("comp") or {}).get("name")
                    if isinstance(name, str) and name not in called and name not in TABLE_FUNCTIONS:
                        called.add(name)
                        if name in functions:
                            stack.append(functions[name])
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return called


def _unused_strings(ir: dict, skipped_variables: set[str] = frozenset()) -> set[str]:
    """The String variables nothing refers to (MSL's signal names for FMU export, a
    table's file name that no table reads): they are left out of the FMU. A String that an
    equation, a function call or another variable uses stays, and is refused."""
    types = ir.get("variable_type_names") or {}
    return _unreferenced(ir, {name for name in ir["variables"] if types.get(name) == "String"}, skipped_variables)


def _absent_bus_signals(ir: dict) -> set[str]:
    """The variables declared in an expandable connector that nothing connects and nothing
    refers to (MSL's BusUsage: ``controlBus.realSignal2``): only potentially present (MLS
    9.1.3), so not in the model; rumoca lists them. One that an equation uses stays."""
    return _unreferenced(ir, {name for name, body in ir["variables"].items()
                              if body.get("from_expandable_connector") is True and body.get("connected") is False})


def _unreferenced(ir: dict, names: set[str], skipped_variables: set[str] = frozenset()) -> set[str]:
    """Those of ``names`` that no part of the IR but their own declarations (and those of the
    skipped variables: table objects) refers to."""
    strings = names
    if not strings:
        return set()
    used, stack = set(), [value for key, value in ir.items() if key != "variables"]
    stack.extend(body for name, body in ir["variables"].items()
                 if name not in strings and name not in skipped_variables)
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            reference = node.get("VarRef")
            if isinstance(reference, dict) and isinstance(reference.get("name"), dict):
                used.add(reference["name"].get("name"))
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return strings - used


def read_flat_ir(source: FlatSource, class_location=None) -> FlatModel:
    """The :class:`~ip3d.fmus.flat.FlatModel` of a flattened class.

    Raises
    ------
    FlatModelError
        For any part of the IR outside what the back end handles, with its source location.
    """
    ir = source.ir
    reader = _Reader(source)
    reader.where = class_location
    unknown = sorted(set(ir) - _KNOWN_KEYS)
    if unknown:
        reader.fail(f"rumoca's flat IR has sections this back end does not know: {', '.join(unknown)}")
    for key, what in (("branches", "overconstrained connectors"),
                      ("initial_assert_equations", "asserts in initial equations")):
        if ir.get(key):
            first = ir[key][0] if isinstance(ir[key], list) else None
            span = first.get("span") if isinstance(first, dict) else None
            reader.fail(f"{what} are not supported; write them as equations", span)
    # records: rumoca flattens an instance into its fields (dcpm.coreParameters.PRef); a record
    # that is not flattened so, or a record-valued expression (field access, constructor), is refused
    for name, body in (ir.get("record_instances") or {}).items():
        if not any(v.startswith(name + ".") for v in ir["variables"]):
            reader.fail(f"the record {name} ({body.get('type_name', '?')}) is not flattened into fields; "
                        f"records are supported only as their fields", body.get("source_span"))
    if ir.get("is_partial"):
        reader.fail(f"{source.model} is partial: it cannot be built")

    # enumeration types: short name -> full name, full name -> literals in order
    enumerations: dict[str, list[tuple[str, str]]] = {}
    for literal, ordinal in sorted(reader.enum_literals.items(), key=lambda item: item[1]):
        type_name, _, name = literal.rpartition(".")
        if type_name in ("StateSelect", "AssertionLevel"):
            continue
        enumerations.setdefault(type_name, []).append((name, ""))
    # rumoca lists a type under several names (Pkg.Gear and Gear): one type per list of
    # literals, named by its longest (qualified) name
    canonical = {}
    for full, literals in sorted(enumerations.items(), key=lambda item: -len(item[0])):
        canonical.setdefault((full.rsplit(".", 1)[-1], tuple(literals)), full)
    enumerations = {full: list(literals) for (_, literals), full in canonical.items()}
    short = {}
    for full in enumerations:
        short.setdefault(full.rsplit(".", 1)[-1], []).append(full)
    enum_types = {name: fulls[0] for name, fulls in short.items() if len(fulls) == 1}
    enum_types.update({full: full for full in enumerations})  # MSL's types come by their full names

    # an external object (MSL's tables: tableID of type ExternalCombiTimeTable, its constructor
    # and its functions in C, ModelicaStandardTables), refused before its String parameters are
    type_names = ir.get("variable_type_names") or {}
    for name, body in ir["variables"].items():
        if name in reader.tables.names:
            continue  # MSL's CombiTimeTable objects are read as expressions (fmus/tables.py)
        type_name = type_names.get(name)
        constructor = (ir.get("functions") or {}).get(type_name) if type_name else None
        if isinstance(constructor, dict) and constructor.get("external"):
            reader.enter(body.get("source_span"))
            reader.fail(f"{name} is an external object ({type_name}: its constructor and functions are C code, "
                        f"MSL's ModelicaStandardTables for the tables), which is not supported")
    variables = {}
    tables = reader.tables.names  # table objects: their functions are expressions (fmus/tables.py)
    unused_strings = _unused_strings(ir, tables) | _absent_bus_signals(ir)
    for name, body in ir["variables"].items():
        if name not in unused_strings and name not in tables:
            variables[name] = reader.variable(name, body, enum_types)
    equations = reader.for_equations(ir["equations"], ir.get("structured_equations"))
    initial = reader.for_equations(ir.get("initial_equations", []), ir.get("initial_structured_equations"))
    whens = []
    for chain in ir.get("when_chains", []):
        branches = [reader.when_branch(chain["first"])] + [reader.when_branch(b) for b in chain.get("else_when", [])]
        reader.enter(chain["first"].get("span"))
        whens.append(WhenClause(branches, reader.where, reader.text))
    assertions = []
    for entry in ir.get("assert_equations", []):
        reader.enter(entry.get("span"))
        message_kind, _ = _tag(entry["message"])
        if message_kind == "Literal":
            message = reader.expr(entry["message"])
            if message[0] != "str":
                reader.fail("the message of an assert must be a string")
        else:  # a message built at run time (MSL: "... " + String(uMax)): the FMU reports its source text
            message = ("str", f"assertion failed: {reader.text}")
        level = "error"
        if entry.get("level") is not None:
            value = reader.expr(entry["level"])
            if value[0] == "num":
                level = {1.0: "warning", 2.0: "error"}.get(value[1])
            elif value[0] == "enum":
                level = {1: "warning", 2: "error"}.get(value[2])
            if level is None:
                reader.fail("the level of an assert must be AssertionLevel.warning or .error")
        assertions.append(Assertion(reader.expr(entry["condition"]), message[1], level, reader.where, reader.text))
    # algorithm sections of the model: the equations, when clauses and asserts they mean
    when_targets = {s.args[0][1] for clause in whens for _, body in clause.branches for s in body
                    if s.kind == "assign"}
    for section in ir.get("algorithms") or []:
        more_equations, more_whens, more_assertions = read_algorithm(reader, variables, section)
        for clause in more_whens:
            for _, body in clause.branches:
                for statement in body:
                    if statement.args[0][1] in when_targets:
                        raise FlatModelError(f"{statement.args[0][1]} is assigned by a when-statement of an "
                                             f"algorithm and by a when clause elsewhere", statement.location,
                                             statement.text)
        when_targets |= {s.args[0][1] for clause in more_whens for _, body in clause.branches for s in body}
        equations.extend(more_equations)
        whens.extend(more_whens)
        assertions.extend(more_assertions)
    called = _called_functions(ir, tables) if tables else None
    # Streams.error is read where it is called (an assert), not as a function of its own (C)
    functions = {name: reader.function(name, body) for name, body in (ir.get("functions") or {}).items()
                 if (called is None or name in called) and not _error_function(ir, name)}
    for name in reader.tables.tables:
        condition, span = reader.tables.time_order(name)
        reader.enter(span)
        assertions.append(Assertion(condition, f"the time points of the table of {name} must not decrease",
                                    "error", reader.where, reader.text))
        fixed = reader.tables.fixed_columns(name)
        if fixed is not None:
            assertions.append(Assertion(fixed[0], f"the columns of the table {name} cannot be changed from the "
                                        f"value it was built with", "error", reader.where, reader.text))
    initial_algorithms = [reader.initial_algorithm(section) for section in ir.get("initial_algorithms") or []]
    assertions.extend(reader.initial_checks)
    return FlatModel(source.model, ir.get("model_description") or "", variables, equations, initial, whens,
                     assertions, functions, enumerations, class_location, initial_algorithms)
