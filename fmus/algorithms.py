"""Algorithm sections of models (MLS 11.1) as the equations, when clauses and asserts they mean.

An algorithm section is one block of equations whose unknowns are the variables it assigns;
its statements run in order, and at the start of each run a discrete variable it assigns
holds ``pre(v)`` (MLS 11.1.2). The reader turns a section into what the back end already
compiles, exactly:

- assignments and ``if``-statements outside ``when`` run symbolically: each assigned
  variable's value at the end of the section (an if-expression of the branches) becomes the
  equation ``v = value``; a variable read before the section assigns it is ``pre(v)``
  (discrete variables only: a continuous one would be its start value, refused), one read
  after an assignment that is not its last is that assignment's value;
- each ``when``-statement becomes a when clause of its own; the clauses of one section are
  given to the back end in reverse order, so that where two of them fire at one event and
  assign the same variable, the later statement's value is kept (the back end gives the
  earlier of two clauses the priority). A variable a ``when`` assigns may be read in the
  section only after its one assignment there, or before any (then ``pre(v)``);
- ``assert`` (also inside ``if``) becomes an assert of the model, holding where its branch
  runs.

Anything else (loops, function-call statements, a variable assigned both inside and outside
``when``, ``when`` inside ``if``, reads whose value the rules above do not give) is refused
with its file and line.
"""
from __future__ import annotations

from ip3d.fmus.flat import Assertion, Equation, Statement, WhenClause

__all__ = ["read_algorithm"]


def _tag(node):
    if isinstance(node, dict) and len(node) == 1:
        (key, body), = node.items()
        return key, body
    return None, node


def _span(body):
    if not isinstance(body, dict):
        return None
    return body.get("span") or (body.get("comp") or {}).get("span")


class _Section:
    def __init__(self, reader, variables, section):
        self.reader = reader
        self.variables = variables
        self.section = section
        self.env: dict[tuple, tuple] = {}  # (name, subscripts) -> value so far (outside when)
        self.equations: list[Equation] = []
        self.whens: list[WhenClause] = []
        self.assertions: list[Assertion] = []
        self.when_assigned: dict[str, int] = {}  # name -> number of assignments in when statements
        self.plain_assigned: dict[str, int] = {}  # name -> number of assignments outside when
        self.done: dict[str, int] = {}  # name -> assignments met so far (in statement order)
        self.where: dict[tuple, tuple] = {}  # (name, subscripts) -> (location, text) of its last assignment

    # -- what the section assigns -------------------------------------------------------------
    def scan(self, items, in_when=False):
        """Count each variable's assignments, inside and outside when-statements, in the
        order :meth:`run` meets them (the text's order)."""
        for item in items or []:
            kind, body = _tag(item)
            if kind == "Assignment":
                name = self.target_name(body)
                counts = self.when_assigned if in_when else self.plain_assigned
                counts[name] = counts.get(name, 0) + 1
            elif kind == "FunctionCall":
                counts = self.when_assigned if in_when else self.plain_assigned
                for output in body.get("outputs") or []:
                    name = self.output_name(output, body)
                    counts[name] = counts.get(name, 0) + 1
            elif kind == "When":
                for block in body["blocks"]:
                    self.scan(block.get("stmts"), True)
            elif kind == "If":
                for block in body.get("cond_blocks") or []:
                    self.scan(block.get("stmts"), in_when)
                self.scan(body.get("else_block"), in_when)

    def output_name(self, output, body):
        parts = output.get("parts") or []
        if not parts or any(part.get("subs") for part in parts):
            self.fail("a call's result into an element of an array in an algorithm is not supported", body)
        return ".".join(part["ident"] for part in parts)

    def call_results(self, body):
        """``(a, b) := f(x)``: (name, value) of each assigned result, the values read at this
        point of the section."""
        outputs = body.get("outputs") or []
        if not outputs:
            self.fail("a call whose results are not assigned in an algorithm section of a model is not supported",
                      body)
        name = body["comp"]["name"]
        args = tuple(self.value(self.reader.expr(a), body) for a in body.get("args") or [])
        return [(self.output_name(output, body), ("fcall_output", k, name, args))
                for k, output in enumerate(outputs)]

    def target_name(self, body):
        parts = body["comp"]["parts"]
        if any(part.get("subs") for part in parts[:-1]):
            self.fail("an assignment into an array of components in an algorithm is not supported", body)
        return ".".join(part["ident"] for part in parts)

    def fail(self, message, body=None):
        self.reader.fail(message, _span(body) if body is not None else self.section.get("span"))

    def enter(self, body):
        span = _span(body)
        self.reader.enter(span or self.section.get("span"))

    def discrete(self, name) -> bool:
        variable = self.variables.get(name)
        return variable is not None and (variable.variability == "discrete" or not variable.is_real
                                         or name in self.when_assigned)

    # -- reads --------------------------------------------------------------------------------
    def value(self, expr, body):
        """``expr`` with the section's variables as they are at this point of the section."""
        kind = expr[0] if isinstance(expr, tuple) and expr else None
        if kind == "ref":
            name, subs = expr[1], expr[2]
            subs = tuple(self.value(s, body) for s in subs)
            expr = ("ref", name, subs)
            total = self.when_assigned.get(name, 0) + self.plain_assigned.get(name, 0)
            if total:
                met = self.done.get(name, 0)
                if met == total:
                    return expr  # every assignment is behind: the value the section ends with
                entries = [key for key in self.env if key[0] == name]
                if met == 0 or (name in self.when_assigned and not entries):
                    if met and name in self.when_assigned:
                        self.fail(f"the algorithm reads {name} between its assignments in when-statements; "
                                  f"write it as equations", body)
                    if not self.discrete(name):
                        self.fail(f"the algorithm reads the continuous variable {name} before it assigns it (its "
                                  f"start value); write it as equations", body)
                    return ("call", "pre", (expr,))
                key = (name, subs)
                if key in self.env and len(entries) == 1:
                    return self.env[key]  # its value so far on this path
                self.fail(f"the algorithm reads {name} between assignments of parts of it; write it as equations",
                          body)
            return expr
        if kind == "call" and expr[1] == "pre":
            return expr  # pre(v): the value before the event, whatever the section assigns
        if isinstance(expr, tuple):
            return tuple(self.value(e, body) if isinstance(e, tuple) else
                         [self.value(x, body) if isinstance(x, tuple) else x for x in e] if isinstance(e, list) else e
                         for e in expr)
        return expr

    # -- statements ---------------------------------------------------------------------------
    def run(self, items, condition=None):
        """Run statements outside when; ``condition`` is the if-branch's (for asserts)."""
        for item in items or []:
            kind, body = _tag(item)
            self.enter(body)
            if kind == "Assignment":
                name = self.target_name(body)
                if name in self.when_assigned:
                    self.fail(f"the algorithm assigns {name} both inside and outside when-statements; "
                              f"write it as equations", body)
                subs = tuple(self.value(self.reader.subscript(s), body) for s in body["comp"]["parts"][-1].get("subs", []))
                if any(s[0] != "num" for s in subs):
                    self.fail(f"an assignment to {name} with a subscript that is not a constant in an algorithm "
                              f"is not supported", body)
                value = self.value(self.reader.expr(body["value"]), body)
                if any(k[0] == name and k != (name, subs) and (not k[1] or not subs) for k in self.env):
                    self.fail(f"the algorithm assigns {name} whole and by elements; write it as equations", body)
                self.env[(name, subs)] = value
                self.where[(name, subs)] = (self.reader.where, self.reader.text)
                self.done[name] = self.done.get(name, 0) + 1
            elif kind == "FunctionCall":
                for name, value in self.call_results(body):
                    if name in self.when_assigned:
                        self.fail(f"the algorithm assigns {name} both inside and outside when-statements; "
                                  f"write it as equations", body)
                    self.env[(name, ())] = value
                    self.where[(name, ())] = (self.reader.where, self.reader.text)
                    self.done[name] = self.done.get(name, 0) + 1
            elif kind == "If":
                self.run_if(body, condition)
            elif kind == "Assert":
                self.assertion(body, condition)
            elif kind == "When":
                if condition is not None:
                    self.fail("a when-statement inside an if-statement is not supported", body)
                self.when(body)
            else:
                self.fail(f"the statement {kind!r} in an algorithm section of a model is not supported "
                          f"(assignments, if, when and assert are)", body)

    def run_if(self, body, outer):
        before = dict(self.env)
        branches = []  # (condition, env after the branch)
        for block in body.get("cond_blocks") or []:
            self.env = dict(before)
            self.enter(block)
            test = self.value(self.reader.expr(block["cond"]), block)
            guard = test if outer is None else ("bin", "and", outer, test)
            self.run(block.get("stmts"), guard)
            branches.append((test, self.env))
            # a later branch runs where this one's condition is false
            outer = ("not", test) if outer is None else ("bin", "and", outer, ("not", test))
        self.env = dict(before)
        self.run(body.get("else_block"), outer)
        otherwise = self.env
        keys = set(otherwise) | {k for _, env in branches for k in env}
        merged = dict(before)
        for key in keys:
            values = [env.get(key) for _, env in branches] + [otherwise.get(key)]
            fallback = before.get(key)
            if fallback is None and any(v is None for v in values):
                name = key[0]
                if not self.discrete(name):
                    self.fail(f"the algorithm leaves the continuous variable {name} unassigned in a branch of an "
                              f"if-statement (its start value); write it as equations", body)
                fallback = ("call", "pre", (("ref", name, key[1]),))
            values = [fallback if v is None else v for v in values]
            merged[key] = ("if", [(test, v) for (test, _), v in zip(branches, values[:-1])], values[-1])
        self.env = merged

    def assertion(self, body, condition):
        message_kind, _ = _tag(body["message"])
        text = self.reader.text
        if message_kind == "Literal":
            message = self.reader.expr(body["message"])
            if message[0] != "str":
                self.fail("the message of an assert must be a string", body)
            message = message[1]
        else:
            message = f"assertion failed: {text}"
        level = "error"
        if body.get("level") is not None:
            value = self.reader.expr(body["level"])
            level = {1.0: "warning", 2.0: "error"}.get(value[1]) if value[0] == "num" else \
                {1: "warning", 2: "error"}.get(value[2]) if value[0] == "enum" else None
            if level is None:
                self.fail("the level of an assert must be AssertionLevel.warning or .error", body)
        holds = self.value(self.reader.expr(body["condition"]), body)
        if condition is not None:
            holds = ("if", [(condition, holds)], ("bool", True))
        self.assertions.append(Assertion(holds, message, level, self.reader.where, text))

    def when(self, body):
        branches = []
        location, text = self.reader.where, self.reader.text
        for block in body["blocks"]:
            self.enter(block)
            test = self.value(self.reader.expr(block["cond"]), block)
            statements = []
            for item in block.get("stmts") or []:
                kind, inner = _tag(item)
                self.enter(inner)
                if kind == "FunctionCall":
                    for name, value in self.call_results(inner):
                        statements.append(Statement("assign", (("ref", name, ()), value), self.reader.where,
                                                    self.reader.text))
                        self.done[name] = self.done.get(name, 0) + 1
                    continue
                if kind != "Assignment":
                    self.fail(f"the statement {kind!r} inside a when-statement of an algorithm is not supported "
                              f"(assignments and calls are)", inner)
                name = self.target_name(inner)
                subs = tuple(self.value(self.reader.subscript(s), inner)
                             for s in inner["comp"]["parts"][-1].get("subs", []))
                value = self.value(self.reader.expr(inner["value"]), inner)
                statements.append(Statement("assign", (("ref", name, subs), value), self.reader.where,
                                            self.reader.text))
                self.done[name] = self.done.get(name, 0) + 1
            branches.append((test, statements))
        self.whens.append(WhenClause(branches, location, text))

    def finish(self):
        for key, value in self.env.items():
            location, text = self.where.get(key, (self.reader.where, self.reader.text))
            self.equations.append(Equation(("ref",) + key, value, location, text))
        # the later of two when-statements that fire together wins: the back end gives the
        # earlier clause the priority
        self.whens.reverse()


def read_algorithm(reader, variables, section):
    """The equations, when clauses and asserts an algorithm section of a model means (module
    docstring), read with the flat IR reader ``reader`` (its ``expr``, ``subscript``,
    ``enter`` and ``fail``)."""
    work = _Section(reader, variables, section)
    reader.enter(section.get("span"))
    work.scan(section.get("statements"))
    both = sorted(set(work.when_assigned) & set(work.plain_assigned))
    if both:
        work.fail(f"the algorithm assigns {both[0]} both inside and outside when-statements; write it as equations")
    for name in list(work.when_assigned) + list(work.plain_assigned):
        if name not in variables:
            work.fail(f"the algorithm assigns {name}, which is not a variable of the model")
    work.run(section.get("statements"))
    work.finish()
    return work.equations, work.whens, work.assertions
