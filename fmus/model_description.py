"""The FMI 2.0 ``modelDescription.xml`` of a :class:`~ip3d.fmus.symbolic.SymbolicModel`.

Value references follow the shell's layout (``fmus/shell/ip3d_model.h``): parameters,
calculated parameters, states, derivatives, inputs, algebraics, then the shell's solver
parameter. The ModelStructure dependencies come from the sparsity of the symbolic
equations, so they are exact, not conservative guesses.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import casadi as ca

from ip3d.fmus.symbolic import SymbolicModel
from ip3d.fmus.units import UnitError, base_units

__all__ = ["Experiment", "model_description", "SHELL_VARIABLES", "DISPLAY_UNITS"]

# How importers show a unit: (display unit, factor) with display value = factor * value.
# Angles in degrees (the rig's people think in degrees; the model computes in radians).
DISPLAY_UNITS = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi)}

# The shell's own variables (fmus/shell/fmi2_shell.c), after the model's reals.
SHELL_VARIABLES = [
    {"name": "solver.fixed_step", "unit": "s", "start": 0.0,
     "description": "Co-Simulation only: step of the fixed-step Runge-Kutta 4 integrator; "
                    "0 selects the error-controlled Dormand-Prince 5(4) integrator"},
]


@dataclass
class Experiment:
    """The DefaultExperiment of an FMU."""

    start_time: float = 0.0
    stop_time: float = 5.0
    tolerance: float = 1e-6
    step_size: float = 1e-3


def _fmt(value: float) -> str:
    return repr(float(value))


def _calls_a_function(expressions: ca.SX) -> bool:
    inputs = ca.symvar(expressions)
    f = ca.Function("dependencies", [ca.vertcat(*inputs) if inputs else ca.SX(0, 1)], [expressions])
    return any(f.instruction_id(k) == ca.OP_CALL for k in range(f.n_instructions()))


def _dependencies(expressions: ca.SX, knowns: list[tuple[ca.SX, int]]) -> list[list[int]]:
    """For each expression, the (1-based) indices of the knowns it depends on."""
    if expressions.numel() == 0:
        return []
    if not knowns:
        return [[] for _ in range(expressions.numel())]
    symbols = ca.vertcat(*[s for s, _ in knowns])
    if _calls_a_function(expressions):
        # a nonlinear loop's rootfinder call (fmus/loops.py): its structure, without
        # differentiating through it
        sparsity = ca.jacobian_sparsity(expressions, symbols)
    else:
        sparsity = ca.jacobian(expressions, symbols).sparsity()
    rows, cols = sparsity.get_triplet()
    result = [set() for _ in range(expressions.numel())]
    for r, c in zip(rows, cols):
        result[r].add(knowns[c][1])
    return [sorted(s) for s in result]


def model_description(model: SymbolicModel, model_identifier: str, guid: str, experiment: Experiment,
                      generation_tool: str, source_files: list[str], description: str = "",
                      version: str = "") -> bytes:
    """The XML text (UTF-8 bytes) of the model description.

    ``model.name`` (the Modelica class name) is the ``modelName``; ``version`` the FMU's
    ``version`` attribute (default: the ip3d package version).
    """
    from ip3d import __version__

    scalars = model.scalars
    index = {v.name: i + 1 for i, v in enumerate(scalars)}
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model.name, "guid": guid,
        "description": description or model.description, "version": version or __version__,
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(model.indicators.numel()),
    })
    common = {"modelIdentifier": model_identifier, "canGetAndSetFMUstate": "true",
              "canSerializeFMUstate": "true", "providesDirectionalDerivative": "true",
              "canNotUseMemoryManagementFunctions": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false", "needsExecutionTool": "false"}
    # the asserts are checked at fmi2CompletedIntegratorStep
    me = ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded":
                                               "false" if model.assert_messages else "true"})
    cs = ET.SubElement(root, "CoSimulation", {**common, "canHandleVariableCommunicationStepSize": "true",
                                             "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0",
                                             "canRunAsynchronuously": "false"})
    for element in (me, cs):
        files = ET.SubElement(element, "SourceFiles")
        for name in source_files:
            if name.endswith(".c"):
                ET.SubElement(files, "File", {"name": name})

    units = sorted({v.unit for v in scalars if v.unit} | {s["unit"] for s in SHELL_VARIABLES})
    unit_defs = ET.SubElement(root, "UnitDefinitions")
    for unit in units:
        element = ET.SubElement(unit_defs, "Unit", {"name": unit})
        try:
            factor, exponents = base_units(unit)
        except UnitError:  # (degC, a unit with an offset, or one we do not know): named, not converted
            factor, exponents = None, None
        if exponents is not None:
            attributes = {k: str(v) for k, v in exponents.items()}
            if factor != 1.0:
                attributes["factor"] = _fmt(factor)
            ET.SubElement(element, "BaseUnit", attributes)
        if unit in DISPLAY_UNITS:
            shown, scale = DISPLAY_UNITS[unit]
            ET.SubElement(element, "DisplayUnit", {"name": shown, "factor": _fmt(scale)})

    if model.enumerations and any(v.fmi_type == "Enumeration" for v in model.non_real):
        types = ET.SubElement(root, "TypeDefinitions")
        for type_name, literals in sorted(model.enumerations.items()):
            if not any(v.type == "enum:" + type_name for v in model.non_real):
                continue
            simple = ET.SubElement(types, "SimpleType", {"name": type_name})
            enumeration = ET.SubElement(simple, "Enumeration")
            for ordinal, (literal, text) in enumerate(literals, 1):
                item = {"name": literal, "value": str(ordinal)}
                if text:
                    item["description"] = text
                ET.SubElement(enumeration, "Item", item)

    categories = ET.SubElement(root, "LogCategories")
    for name, text in (("logEvents", "Life-cycle events of the instance"),
                       ("logStatusWarning", "Warnings"), ("logStatusError", "Errors"),
                       ("logAll", "Everything")):
        ET.SubElement(categories, "Category", {"name": name, "description": text})

    ET.SubElement(root, "DefaultExperiment", {
        "startTime": _fmt(experiment.start_time), "stopTime": _fmt(experiment.stop_time),
        "tolerance": _fmt(experiment.tolerance), "stepSize": _fmt(experiment.step_size)})

    variables = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(scalars):
        attributes = {"name": v.name, "valueReference": str(vr)}
        if v.description:
            attributes["description"] = v.description
        real = {}
        if v.category == "parameter" and v.start_is_guess:  # fixed = false: the initial equations give it
            attributes.update(causality="calculatedParameter", variability="fixed", initial="approx")
            real["start"] = _fmt(v.start)
        elif v.category == "parameter":
            attributes.update(causality="parameter", variability="fixed", initial="exact")
            real["start"] = _fmt(v.start)
        elif v.category == "calculated_parameter":
            attributes.update(causality="calculatedParameter", variability="fixed", initial="calculated")
        elif v.category == "state":
            attributes.update(causality="output" if v.is_output else "local", variability="continuous")
            if v.start_is_guess:  # solved by the initial equations, from this first guess
                attributes["initial"] = "approx"
                real["start"] = _fmt(v.start if v.start is not None else 0.0)
            elif v.start is not None:
                attributes["initial"] = "exact"
                real["start"] = _fmt(v.start)
            else:
                attributes["initial"] = "calculated"
        elif v.category == "derivative":
            attributes.update(causality="local", variability="continuous", initial="calculated")
            real["derivative"] = str(index[v.state_of])
        elif v.category == "input":
            attributes.update(causality="input", variability="continuous")
            real["start"] = _fmt(v.start if v.start is not None else 0.0)
        elif v.category == "discrete_real":
            attributes.update(causality="output" if v.is_output else "local", variability="discrete",
                              initial="exact")
            real["start"] = _fmt(v.start)
        else:
            attributes.update(causality="output" if v.is_output else "local", variability="continuous",
                              initial="calculated")
        if v.quantity:
            real["quantity"] = v.quantity
        if v.unit:
            real["unit"] = v.unit
            if v.unit in DISPLAY_UNITS:
                real["displayUnit"] = DISPLAY_UNITS[v.unit][0]
        if v.minimum is not None:
            real["min"] = _fmt(v.minimum)
        if v.maximum is not None:
            real["max"] = _fmt(v.maximum)
        if v.nominal is not None:
            real["nominal"] = _fmt(v.nominal)
        element = ET.SubElement(variables, "ScalarVariable", attributes)
        ET.SubElement(element, "Real", {k: real[k] for k in ("quantity", "unit", "displayUnit", "min", "max", "nominal",
                                                             "start", "derivative") if k in real})
    for offset, shell in enumerate(SHELL_VARIABLES):
        element = ET.SubElement(variables, "ScalarVariable", {
            "name": shell["name"], "valueReference": str(len(scalars) + offset),
            "description": shell["description"], "causality": "parameter", "variability": "fixed",
            "initial": "exact"})
        ET.SubElement(element, "Real", {"unit": shell["unit"], "min": "0.0", "start": _fmt(shell["start"])})

    # Integer, Boolean and enumeration variables: value references of their own per type
    type_index = {"Integer": 0, "Boolean": 0}
    for v in model.non_real:
        fmi = "Boolean" if v.fmi_type == "Boolean" else "Integer"
        attributes = {"name": v.name, "valueReference": str(type_index[fmi])}
        type_index[fmi] += 1
        if v.description:
            attributes["description"] = v.description
        if v.area == "parameter" and v.structural:
            # rumoca evaluated it into the model's structure: a constant of this FMU
            attributes.update(causality="local", variability="constant", initial="exact")
        elif v.area == "parameter":
            attributes.update(causality="parameter", variability="fixed", initial="exact")
        elif v.area == "input":
            attributes.update(causality="input", variability="discrete")
        else:
            attributes.update(causality="output" if v.is_output else "local", variability="discrete",
                              initial="exact")
        element = ET.SubElement(variables, "ScalarVariable", attributes)
        typed = {}
        if v.fmi_type == "Enumeration":
            typed["declaredType"] = v.type[len("enum:"):]
        if v.fmi_type != "Boolean":
            if v.minimum is not None:
                typed["min"] = str(int(v.minimum))
            if v.maximum is not None:
                typed["max"] = str(int(v.maximum))
        if v.start is not None:
            typed["start"] = ("true" if v.start else "false") if fmi == "Boolean" else str(int(v.start))
        ET.SubElement(element, v.fmi_type, typed)
        index[v.name] = len(scalars) + len(SHELL_VARIABLES) + type_index["Integer"] + type_index["Boolean"]

    structure = ET.SubElement(root, "ModelStructure")
    states = model.of("state")
    knowns_run = [(model.states[k], index[v.name]) for k, v in enumerate(states)] + \
                 [(model.inputs[k], index[v.name]) for k, v in enumerate(model.of("input"))]
    algebraics = model.of("algebraic")
    output_rows = [k for k, v in enumerate(algebraics) if v.is_output]
    algebraic_deps = _dependencies(model.algebraics, knowns_run)
    derivative_deps = _dependencies(model.derivatives, knowns_run)

    outputs = []  # (index, dependencies)
    for k, v in enumerate(states):
        if v.is_output:
            outputs.append((index[v.name], [index[v.name]]))
    for k in output_rows:
        outputs.append((index[algebraics[k].name], algebraic_deps[k]))
    for v in model.of("discrete_real") + [v for v in model.non_real if v.area == "discrete"]:
        if v.is_output:
            outputs.append((index[v.name], []))  # changes at events only
    outputs.sort()
    if outputs:
        element = ET.SubElement(structure, "Outputs")
        for i, deps in outputs:
            ET.SubElement(element, "Unknown", {"index": str(i), "dependencies": " ".join(map(str, deps))})
    if states:
        element = ET.SubElement(structure, "Derivatives")
        for k, v in enumerate(model.of("derivative")):
            ET.SubElement(element, "Unknown", {"index": str(index[v.name]),
                                               "dependencies": " ".join(map(str, derivative_deps[k]))})

    # Initialization: knowns are the parameters, the inputs and the states with exact starts.
    knowns_init = [(model.parameters[k], index[v.name]) for k, v in enumerate(model.of("parameter"))
                   if not v.start_is_guess] + \
                  [(model.state_start[k], index[v.name]) for k, v in enumerate(states) if v.start is not None] + \
                  [(model.inputs[k], index[v.name]) for k, v in enumerate(model.of("input"))]
    at_start = lambda expr: ca.substitute(expr, model.states, model.initial_states)
    initial = []
    initial += list(zip([index[v.name] for v in model.of("calculated_parameter")],
                        _dependencies(model.calculated_parameters, knowns_init)))
    state_deps = _dependencies(model.initial_states, knowns_init)
    initial += [(index[v.name], state_deps[k]) for k, v in enumerate(states) if v.start is None and not v.start_is_guess]
    # unknowns of the initialization system: they depend on everything known (no list)
    initial += [(index[v.name], None) for v in states + model.of("parameter") if v.start_is_guess]
    initial += list(zip([index[v.name] for v in model.of("derivative")],
                        _dependencies(at_start(model.derivatives), knowns_init)))
    alg_init = _dependencies(at_start(model.algebraics), knowns_init)
    initial += [(index[algebraics[k].name], alg_init[k]) for k in output_rows]
    initial.sort(key=lambda item: item[0])
    if initial:
        element = ET.SubElement(structure, "InitialUnknowns")
        for i, deps in initial:
            item = {"index": str(i)}
            if deps is not None:
                item["dependencies"] = " ".join(map(str, deps))
            ET.SubElement(element, "Unknown", item)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
