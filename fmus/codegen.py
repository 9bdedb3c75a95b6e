"""C code of one model: the CasADi-generated equations and the shell's model descriptor.

The shell (``fmus/shell/fmi2_shell.c``) is shared by every FMU; what differs per model is
written here into two files of the FMU's ``sources/``:

- ``model_equations.c``: CasADi's code generator output for four functions
  (initial values, derivatives, algebraic variables, and their dense Jacobian);
- ``model.c``: the ``ip3d_model`` descriptor (sizes, names, start values) that
  ``ip3d_model.h`` declares.
"""
from __future__ import annotations

import math
from pathlib import Path

import casadi as ca

from .symbolic import SymbolicModel

__all__ = ["casadi_functions", "write_sources", "SHELL_DIR", "SHELL_SOURCES"]

SHELL_DIR = Path(__file__).with_name("shell")
SHELL_SOURCES = ("fmi2_shell.c", "ip3d_model.h")
PREFIX = "ip3d_eq_"


def casadi_functions(model: SymbolicModel) -> dict[str, ca.Function]:
    """The four CasADi functions the shell calls, with dense outputs."""
    t, x, u, p = model.time, model.states, model.inputs, model.parameters
    unknowns = ca.vertcat(model.derivatives, model.algebraics)
    jacobian = ca.jacobian(unknowns, ca.vertcat(x, u))
    return {
        "initial": ca.Function(PREFIX + "initial", [p, model.state_start],
                               [ca.densify(model.calculated_parameters), ca.densify(model.initial_states)]),
        "ode": ca.Function(PREFIX + "ode", [t, x, u, p], [ca.densify(model.derivatives)]),
        "outputs": ca.Function(PREFIX + "outputs", [t, x, u, p], [ca.densify(model.algebraics)]),
        "jacobian": ca.Function(PREFIX + "jacobian", [t, x, u, p], [ca.densify(jacobian)]),
    }


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "NAN"
    return repr(float(value))


def write_sources(model: SymbolicModel, guid: str, tolerance: float, directory: Path) -> list[str]:
    """Write the per-model C files into ``directory``; returns their names."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    generator = ca.CodeGenerator("model_equations.c", {"with_header": False, "prefix": PREFIX})
    for function in casadi_functions(model).values():
        generator.add(function)
    (directory / "model_equations.c").write_text(
        "/* Equations of " + model.name + ", written by CasADi's code generator from the flat model. */\n"
        + generator.dump())

    scalars = model.scalars
    names = ",\n    ".join(_c_string(v.name) for v in scalars)
    starts = ", ".join(_c_double(v.start) for v in scalars)
    exact = ", ".join("1" if v.start is not None else "0" for v in model.of("state")) or "0"
    functions = "\n".join(
        f"int {PREFIX}{f}(const double **arg, double **res, ip3d_int *iw, double *w, int mem);\n"
        f"int {PREFIX}{f}_work(ip3d_int *sz_arg, ip3d_int *sz_res, ip3d_int *sz_iw, ip3d_int *sz_w);"
        for f in ("initial", "ode", "outputs", "jacobian"))
    counts = {c: len(model.of(c)) for c in ("parameter", "calculated_parameter", "state", "input", "algebraic")}
    text = f"""/* Model descriptor of {model.name} for the shared FMI 2.0 shell (written by fmus/codegen.py). */
#include <math.h>
#include "ip3d_model.h"

{functions}

static const char *const names[] = {{
    {names}
}};

static const double start[] = {{ {starts or "0"} }};

static const unsigned char state_start_exact[] = {{ {exact} }};

const ip3d_model_t ip3d_model = {{
    {_c_string(model.name)},
    {_c_string(guid)},
    {counts["parameter"]}, {counts["calculated_parameter"]}, {counts["state"]}, {counts["input"]}, {counts["algebraic"]},
    start,
    names,
    state_start_exact,
    {tolerance!r},
    {{{PREFIX}initial, {PREFIX}initial_work}},
    {{{PREFIX}ode, {PREFIX}ode_work}},
    {{{PREFIX}outputs, {PREFIX}outputs_work}},
    {{{PREFIX}jacobian, {PREFIX}jacobian_work}},
}};
"""
    (directory / "model.c").write_text(text)
    return ["model.c", "model_equations.c"]
