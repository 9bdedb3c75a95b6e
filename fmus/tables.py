"""MSL's ``CombiTimeTable`` (its external table object) evaluated by the back end.

``Modelica.Blocks.Sources.CombiTimeTable`` keeps its table in an external C object
(``Modelica.Blocks.Types.ExternalCombiTimeTable``, ModelicaStandardTables) and reads it
through external functions. For a table given in the model (``tableOnFile = false``) with
piecewise-constant segments (``smoothness = ConstantSegments``, what ``BooleanTable`` and
``IntegerTable`` use) and ``extrapolation = HoldLastPoint``, the functions are written
here as expressions of the table parameter, exactly:

- ``getNextTimeEvent(tableID, t)``: ``startTime`` while ``t`` is before it, else the first
  (shifted) time point after ``t`` (a relative 1e-12 beyond it, so that at the event the
  point just reached is behind), else ``Modelica.Constants.inf``. CombiTimeTable's
  ``when {time >= pre(nextTimeEvent), initial()}`` makes each point a time event.
- ``getTimeTableValueNoDer(tableID, i, t, nextTimeEvent, pre(nextTimeEvent))``: 0 before
  ``startTime`` (the block adds its offset), else the value of the segment that ends at
  ``nextTimeEvent``: row k with ``t_k < nextTimeEvent <= t_(k+1)`` (the first row before
  the table, the last after it). Read from the discrete ``nextTimeEvent``, the value changes
  at the event and nowhere else: the left value up to it, the right one from it (of
  repeated time points, the last row's).
- ``getTimeTableTmin``/``Tmax``: the first and last time points.

Anything else (a table on file, other smoothness or extrapolation, ``timeEvents`` other than
``Always``) is refused with the line of the table object.
"""
from __future__ import annotations

__all__ = ["TABLE_TYPE", "TABLE_FUNCTIONS", "TableObjects"]

TABLE_TYPE = "Modelica.Blocks.Types.ExternalCombiTimeTable"
_INTERNAL = "Modelica.Blocks.Tables.Internal."
TABLE_FUNCTIONS = {_INTERNAL + name for name in (
    "getTimeTableValueNoDer", "getTimeTableValueNoDer2", "getTimeTableValue", "getNextTimeEvent",
    "getTimeTableTmin", "getTimeTableTmax")} | {TABLE_TYPE}
_INF = 1e60  # Modelica.Constants.inf (ModelicaServices.Machine.inf)
_EPSILON = 1e-12  # relative: a time point this close after t is behind t at its event


def _tag(node):
    if isinstance(node, dict) and len(node) == 1:
        (key, body), = node.items()
        return key, body
    return None, node


class TableObjects:
    """The table objects of a flat IR, read on first use by the reader's ``expr``."""

    def __init__(self, reader):
        self.reader = reader
        self.ir = reader.source.ir
        types = self.ir.get("variable_type_names") or {}
        self.names = {name for name, type_name in types.items() if type_name == TABLE_TYPE}
        self.tables: dict[str, dict] = {}

    # -- build-time values ---------------------------------------------------------------------
    def constant(self, expr, depth=0, loose=False):
        """The value of a flat expression known at build time (literals, enumeration literals,
        constants and structural parameters by their bindings, if, comparisons, and/or/not,
        arrays), else None."""
        if depth > 50 or expr is None:
            return None
        kind = expr[0]
        if kind in ("num", "bool", "str"):
            return expr[1]
        if kind == "enum":
            return ("enum", expr[1], expr[2])
        if kind == "ref" and not expr[2]:
            body = self.ir["variables"].get(expr[1])
            if body is None:
                return None
            variability, _ = _tag(body.get("variability", "Empty"))
            if not (variability == "Constant" or (variability == "Parameter"
                                                  and (loose or expr[1] in self.reader.source.structural))):
                return None
            binding = body.get("binding")
            return None if binding is None else self.constant(self.reader.expr(binding), depth + 1, loose)
        if kind == "array":
            items = [self.constant(e, depth + 1, loose) for e in expr[1]]
            return None if any(i is None for i in items) else items
        if kind == "range":
            start, step, stop = (self.constant(e, depth + 1, loose) for e in expr[1:])
            if not all(isinstance(v, float) and v.is_integer() for v in (start, step, stop)) or step == 0:
                return None
            return [float(v) for v in range(int(start), int(stop) + (1 if step > 0 else -1), int(step))]
        if kind == "call" and expr[1] == "size" and len(expr[2]) == 2 and expr[2][0][0] == "ref" \
                and not expr[2][0][2]:
            dims = (self.ir["variables"].get(expr[2][0][1]) or {}).get("dims") or []
            axis = self.constant(expr[2][1], depth + 1, loose)
            if isinstance(axis, float) and axis.is_integer() and 1 <= axis <= len(dims):
                return float(dims[int(axis) - 1])
            return None
        if kind == "not":
            value = self.constant(expr[1], depth + 1, loose)
            return None if not isinstance(value, bool) else not value
        if kind == "if":
            for condition, value in expr[1]:
                truth = self.constant(condition, depth + 1, loose)
                if not isinstance(truth, bool):
                    return None
                if truth:
                    return self.constant(value, depth + 1, loose)
            return self.constant(expr[2], depth + 1, loose)
        if kind == "bin" and expr[1] in ("and", "or"):
            first = self.constant(expr[2], depth + 1, loose)
            if not isinstance(first, bool):
                return None
            if first == (expr[1] == "or"):
                return first
            second = self.constant(expr[3], depth + 1, loose)
            return second if isinstance(second, bool) else None
        if kind == "bin" and expr[1] in ("==", "<>"):
            a, b = self.constant(expr[2], depth + 1, loose), self.constant(expr[3], depth + 1, loose)
            if a is None or b is None:
                return None
            return (a == b) == (expr[1] == "==")
        return None

    # -- the table object ----------------------------------------------------------------------
    def table(self, name, span):
        if name in self.tables:
            return self.tables[name]
        body = self.ir["variables"][name]
        reader = self.reader
        constructor = body.get("binding") or body.get("start")
        kind, call = _tag(constructor)
        if kind != "FunctionCall" or call["name"]["name"] != TABLE_TYPE or len(call.get("args") or []) != 10:
            reader.fail(f"the table object {name} is not made by {TABLE_TYPE}(...) with its ten arguments",
                        body.get("source_span"))
        location = body.get("source_span")
        args = [reader.expr(a) for a in call["args"]]
        table_name, file_name = self.constant(args[0]), self.constant(args[1])
        if table_name != "NoName" or file_name != "NoName":
            reader.fail(f"the table of {name} is read from a file (tableOnFile = true): not supported; give it "
                        f"as the parameter table", location)
        columns = self.constant(args[4])
        fixed_columns = None
        if columns is None and args[4][0] == "ref" and not args[4][2]:
            # a settable columns parameter (CombiTimeTable's default 2:size(table, 2)): its
            # default, with an assert that it keeps it
            columns = self.constant(args[4], loose=True)
            fixed_columns = args[4][1]
        smoothness, extrapolation, events = (self.constant(args[k]) for k in (5, 6, 8))
        def enum_name(value):
            if not (isinstance(value, tuple) and value[0] == "enum"):
                return None
            return next((k for k, v in self.reader.enum_literals.items()
                         if v == value[2] and k.rsplit(".", 1)[0] == value[1]), None)
        smoothness, extrapolation, events = enum_name(smoothness), enum_name(extrapolation), enum_name(events)
        if not isinstance(columns, list) or not all(isinstance(c, float) and c.is_integer() for c in columns):
            reader.fail(f"the columns of the table {name} must be known at build time", location)
        if smoothness != "Modelica.Blocks.Types.Smoothness.ConstantSegments":
            reader.fail(f"the table {name} has smoothness {smoothness or '?'}: only ConstantSegments is supported "
                        f"(BooleanTable, IntegerTable)", location)
        if extrapolation != "Modelica.Blocks.Types.Extrapolation.HoldLastPoint":
            reader.fail(f"the table {name} has extrapolation {extrapolation or '?'}: only HoldLastPoint is "
                        f"supported", location)
        if events != "Modelica.Blocks.Types.TimeEvents.Always":
            reader.fail(f"the table {name} has timeEvents {events or '?'}: only Always is supported", location)
        matrix = args[2]
        if matrix[0] != "ref" or matrix[2]:
            reader.fail(f"the table of {name} must be a parameter matrix", location)
        dims = (self.ir["variables"].get(matrix[1]) or {}).get("dims") or []
        if len(dims) != 2 or dims[0] < 1 or dims[1] < 2:
            reader.fail(f"the table of {name} must be a matrix of at least one row and two columns "
                        f"(it is {dims})", location)
        if any(not 2 <= c <= dims[1] for c in columns):
            reader.fail(f"a column of the table {name} is outside its {dims[1]} columns", location)
        table = {"matrix": matrix[1], "rows": int(dims[0]), "columns": [int(c) for c in columns],
                 "start": args[3], "shift": args[7], "location": location, "fixed_columns": fixed_columns}
        self.tables[name] = table
        return table

    @staticmethod
    def element(table, row, column):
        return ("ref", table["matrix"], (("num", float(row)), ("num", float(column))))

    def time_point(self, table, row):
        return ("bin", "+", self.element(table, row, 1), table["shift"])

    # -- the functions -------------------------------------------------------------------------
    def call(self, function, args, span):
        reader = self.reader
        if function == TABLE_TYPE:
            reader.fail(f"{TABLE_TYPE}(...) outside the declaration of a table object is not supported", span)
        if not args or args[0][0] != "ref" or args[0][1] not in self.names or args[0][2]:
            reader.fail(f"{function} of anything but a table object is not supported", span)
        table = self.table(args[0][1], span)
        short = function[len(_INTERNAL):]
        rows = table["rows"]
        if short == "getTimeTableTmin":
            return self.element(table, 1, 1)
        if short == "getTimeTableTmax":
            return self.element(table, rows, 1)
        if short == "getNextTimeEvent":
            if len(args) != 2:
                reader.fail(f"{function} takes the table object and the time", span)
            time = args[1]
            later = ("bin", "+", time, ("bin", "*", ("num", _EPSILON),
                                         ("call", "max", (("num", 1.0), ("call", "abs", (time,))))))
            branches = [(("call", "noEvent", (("bin", "<", later, table["start"]),)), table["start"])]
            branches += [(("call", "noEvent", (("bin", ">", self.time_point(table, k), later),)),
                          self.time_point(table, k)) for k in range(1, rows + 1)]
            return ("if", branches, ("num", _INF))
        if short == "getTimeTableValueNoDer":
            if len(args) != 5:
                reader.fail(f"{function} takes the table object, the column, the time and the next events", span)
            column = int(args[1][1]) if args[1][0] == "num" and float(args[1][1]).is_integer() else None
            if column is None or not 1 <= column <= len(table["columns"]):
                reader.fail(f"the output index of {function} must be known at build time and within the "
                            f"table's {len(table['columns'])} columns", span)
            column = table["columns"][column - 1]
            following = args[3]
            value = self.element(table, rows, column)
            if rows > 1:
                value = ("if", [(("call", "noEvent", (("bin", "<=", following, self.time_point(table, k + 1)),)),
                                 self.element(table, k, column)) for k in range(1, rows)], value)
            before_start = ("call", "noEvent", (("bin", "<=", following, table["start"]),))
            return ("if", [(before_start, ("num", 0.0))], value)
        reader.fail(f"{function} (a table with smoothness other than ConstantSegments) is not supported", span)

    def time_order(self, name):
        """The assert that the table's time points do not decrease (the if-chains above read
        them in order)."""
        table = self.tables[name]
        rows = table["rows"]
        condition = ("bool", True)
        for k in range(1, rows):
            condition = ("bin", "and", condition, ("bin", "<=", self.element(table, k, 1),
                                                      self.element(table, k + 1, 1)))
        return condition, table["location"]

    def fixed_columns(self, name):
        """The assert that a settable columns parameter keeps the value the table was built
        with (None when the columns are constants)."""
        table = self.tables[name]
        if table["fixed_columns"] is None:
            return None
        condition = ("bool", True)
        for k, column in enumerate(table["columns"], 1):
            condition = ("bin", "and", condition, ("bin", "==", ("ref", table["fixed_columns"], (("num", float(k)),)),
                                                      ("num", float(column))))
        return condition, table["location"]
