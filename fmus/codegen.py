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

from ip3d.fmus.symbolic import SymbolicModel

__all__ = ["casadi_functions", "write_sources", "SHELL_DIR", "SHELL_SOURCES", "shell_constant"]

SHELL_DIR = Path(__file__).with_name("shell")


def shell_constant(name: str) -> float:
    """A ``#define NAME value`` of the shell (``fmi2_shell.c``), the one source of its
    limits, for a check before any work (e.g. ``FIXED_STEP_MAX_COUNT``)."""
    import re

    match = re.search(rf"^#define {re.escape(name)} +([0-9.eE+-]+)", (SHELL_DIR / "fmi2_shell.c").read_text(), re.M)
    if match is None:
        raise LookupError(f"fmi2_shell.c defines no {name}")
    return float(match.group(1))
SHELL_SOURCES = ("fmi2_shell.c", "integrators.c", "integrators.h", "rosenbrock.c", "rosenbrock.h", "ip3d_model.h")
PREFIX = "ip3d_eq_"


FUNCTIONS = ("initial", "ode", "outputs", "jacobian", "indicators", "event_update", "init_residual", "asserts",
             "init_checks", "loop_values")


def casadi_functions(model: SymbolicModel) -> dict[str, ca.Function]:
    """The CasADi functions the shell calls (``ip3d_model.h``), with dense outputs."""
    t, x, u, p, d = model.time, model.states, model.inputs, model.parameters, model.discrete
    unknowns = ca.vertcat(model.derivatives, model.algebraics)
    # the model's own (nonlinear loops differentiated by the implicit function theorem, fmus/loops.py)
    jacobian = model.jacobian if model.jacobian is not None else ca.jacobian(unknowns, ca.vertcat(x, model.real_inputs))
    g = model.loop_guess  # the loops' warm start (fmus/loops.py)
    args = [t, x, u, p, d, g]
    return {
        "initial": ca.Function(PREFIX + "initial", [p, model.state_start],
                               [ca.densify(model.calculated_parameters), ca.densify(model.initial_states)]),
        "ode": ca.Function(PREFIX + "ode", args, [ca.densify(model.derivatives)]),
        "outputs": ca.Function(PREFIX + "outputs", args, [ca.densify(model.algebraics)]),
        "jacobian": ca.Function(PREFIX + "jacobian", args, [jacobian]),  # sparse: ip3d_model.h
        "indicators": ca.Function(PREFIX + "indicators", args, [ca.densify(model.indicators)]),
        "asserts": ca.Function(PREFIX + "asserts", args, [ca.densify(model.assert_conditions)]),
        "init_checks": ca.Function(PREFIX + "init_checks", args, [ca.densify(model.init_check_conditions)]),
        "init_residual": ca.Function(PREFIX + "init_residual", args,
                                     [ca.densify(model.init_residual), ca.densify(model.init_jacobian)]),
        "loop_values": ca.Function(PREFIX + "loop_values", args, [ca.densify(model.loop_values)]),
        "event_update": ca.Function(PREFIX + "event_update", [t, x, u, p, model.pre_discrete, g, model.initial_flag],
                                    [ca.densify(model.discrete_update), ca.densify(model.reinit_states),
                                     model.next_event_time]),
    }


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (control characters as octal escapes: MSL's assert
    messages span lines).

    >>> print(_c_string('a "b" \\\\ c\\nd'))
    "a \\"b\\" \\\\ c\\012d"
    """
    out = []
    for ch in text:
        if ch in '\\"':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\{ord(ch):03o}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _c_double(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "NAN"
    return repr(float(value))


def write_sources(model: SymbolicModel, guid: str, tolerance: float, directory: Path) -> list[str]:
    """Write the per-model C files into ``directory``; returns their names."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    generator = ca.CodeGenerator("model_equations.c", {"with_header": False, "prefix": PREFIX})
    functions_of_model = casadi_functions(model)
    for function in functions_of_model.values():
        generator.add(function)
    (directory / "model_equations.c").write_text(
        "/* Equations of " + model.name + ", written by CasADi's code generator from the flat model. */\n"
        + generator.dump())

    reals = model.reals
    names = ",\n    ".join(_c_string(v.name) for v in reals)
    starts = ", ".join(_c_double(v.start) for v in reals)
    minima = ", ".join(_c_double(v.minimum) for v in reals)
    maxima = ", ".join(_c_double(v.maximum) for v in reals)
    exact = ", ".join("1" if v.start is not None else "0" for v in model.of("state")) or "0"
    nominal = ", ".join(_c_double(v.nominal if v.nominal is not None else 1.0) for v in model.of("state")) or "1.0"
    start_all = ", ".join(_c_double(v.start) for v in model.non_real_parameters + model.non_real_inputs)
    discrete_start = ", ".join(_c_double(v) for v in model.discrete_start)
    loop_start = ", ".join(_c_double(v) for v in model.loop_start)
    functions = "\n".join(
        f"int {PREFIX}{f}(const double **arg, double **res, ip3d_int *iw, double *w, int mem);\n"
        f"int {PREFIX}{f}_work(ip3d_int *sz_arg, ip3d_int *sz_res, ip3d_int *sz_iw, ip3d_int *sz_w);"
        for f in FUNCTIONS)
    integers = ",\n    ".join(_c_ref(v) for v in model.fmi_integers) or "{IP3D_IN_P, 0, \"\", NAN, NAN, 0}"
    booleans = ",\n    ".join(_c_ref(v) for v in model.fmi_booleans) or "{IP3D_IN_P, 0, \"\", NAN, NAN, 0}"
    counts = model.counts()
    pattern = functions_of_model["jacobian"].sparsity_out(0)
    rows, cols = pattern.get_triplet()  # in CasADi's column-major nonzero order
    jac_rows = ", ".join(map(str, rows)) or "0"
    jac_cols = ", ".join(map(str, cols)) or "0"
    calls = "\n".join(f"    .{f} = {{{PREFIX}{f}, {PREFIX}{f}_work}}," for f in FUNCTIONS)
    text = f"""/* Model descriptor of {model.name} for the shared FMI 2.0 shell (written by fmus/codegen.py). */
#include <math.h>
#include "ip3d_model.h"

{functions}

static const char *const names[] = {{
    {names or '""'}
}};

static const double start[] = {{ {starts or "0"} }};
static const double minimum[] = {{ {minima or "0"} }};
static const double maximum[] = {{ {maxima or "0"} }};
static const unsigned char state_start_exact[] = {{ {exact} }};
static const double state_nominal[] = {{ {nominal} }};
static const double start_all[] = {{ {start_all or "0"} }};
static const double discrete_start[] = {{ {discrete_start or "0"} }};
static const double loop_start[] = {{ {loop_start or "0"} }};
static const char *const assert_messages[] = {{ {", ".join(_c_string(m) for m in model.assert_messages) or '""'} }};
static const char *const init_check_messages[] = {{ {", ".join(_c_string(m) for m in model.init_check_messages) or '""'} }};
static const unsigned char assert_warning[] = {{ {", ".join("1" if w else "0" for w in model.assert_warning) or "0"} }};
static const int init_unknown_states[] = {{ {", ".join(map(str, model.init_unknown_states)) or "0"} }};
static const int init_unknown_parameters[] = {{ {", ".join(map(str, model.init_unknown_parameters)) or "0"} }};
static const int jacobian_rows[] = {{ {jac_rows} }};
static const int jacobian_cols[] = {{ {jac_cols} }};
static const ip3d_discrete_ref integers[] = {{
    {integers}
}};
static const ip3d_discrete_ref booleans[] = {{
    {booleans}
}};

const ip3d_model_t ip3d_model = {{
    .model_name = {_c_string(model.name)},
    .guid = {_c_string(guid)},
    .n_parameters = {counts["parameter"]},
    .n_calculated = {counts["calculated_parameter"]},
    .n_states = {counts["state"]},
    .n_inputs = {counts["input"]},
    .n_algebraics = {counts["algebraic"]},
    .start = start,
    .names = names,
    .minimum = minimum,
    .maximum = maximum,
    .state_start_exact = state_start_exact,
    .state_nominal = state_nominal,
    .default_tolerance = {tolerance!r},
    .n_parameters_all = {counts["parameter_all"]},
    .n_inputs_all = {counts["input_all"]},
    .n_algebraics_all = {counts["algebraic_all"]},
    .n_discrete_reals = {counts["discrete_real"]},
    .n_discrete = {counts["discrete"]},
    .n_event_indicators = {counts["event_indicator"]},
    .start_all = start_all,
    .discrete_start = discrete_start,
    .n_integers = {len(model.fmi_integers)},
    .integers = integers,
    .n_booleans = {len(model.fmi_booleans)},
    .booleans = booleans,
{calls}
    .n_asserts = {len(model.assert_messages)},
    .assert_messages = assert_messages,
    .assert_warning = assert_warning,
    .n_init_checks = {len(model.init_check_messages)},
    .init_check_messages = init_check_messages,
    .n_init_unknowns = {len(model.init_unknown_states)},
    .init_unknown_states = init_unknown_states,
    .n_init_parameters = {len(model.init_unknown_parameters)},
    .init_unknown_parameters = init_unknown_parameters,
    .jacobian_nnz = {len(rows)},
    .jacobian_rows = jacobian_rows,
    .jacobian_cols = jacobian_cols,
    .n_loop_unknowns = {len(model.loop_start)},
    .loop_start = loop_start,
}};
"""
    (directory / "model.c").write_text(text)
    return ["model.c", "model_equations.c"]


_AREA = {"parameter": "IP3D_IN_P", "input": "IP3D_IN_U", "algebraic": "IP3D_IN_ALG", "discrete": "IP3D_IN_D"}


def _c_ref(variable) -> str:
    """One ``ip3d_discrete_ref`` entry: where an Integer/Boolean variable lives."""
    return (f"{{{_AREA[variable.area]}, {variable.index}, {_c_string(variable.name)}, "
            f"{_c_double(variable.minimum)}, {_c_double(variable.maximum)}, {1 if variable.structural else 0}}}")
