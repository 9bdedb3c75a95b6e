"""The hand-written test models of the FMI shell (tests/c/model_*.c) built into FMUs.

Each model implements the descriptor of ``fmus/shell/ip3d_model.h`` directly in C, so the
shell (``fmus/shell/fmi2_shell.c``) can be tested without the code generator. ``build``
compiles one with the shell into an extracted FMU directory (binary plus a hand-written
``modelDescription.xml``) that FMPy can load or simulate; ``pack`` zips it.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ip3d.fmus.build import c_compiler, fmi_include
from ip3d.fmus.codegen import SHELL_DIR, SHELL_SOURCES

C_DIR = Path(__file__).parent / "c"


@dataclass(frozen=True)
class Var:
    """One FMI variable of a test model, as its C descriptor lays it out."""

    name: str
    type: str  # Real, Integer, Boolean
    vr: int
    causality: str = "local"
    variability: str = "continuous"
    initial: str | None = None
    start: float | None = None
    derivative_of: str | None = None  # the state's name, for a derivative
    min: float | None = None
    max: float | None = None


def _p(name, vr, start, **kw):
    return Var(name, kw.pop("type", "Real"), vr, "parameter", "fixed", "exact", start, **kw)


FIXED_STEP = "solver.fixed_step"

# The variables of each model, in the order of its C file's value references.
MODELS: dict[str, list[Var]] = {
    "bouncing_ball": [
        _p("g", 0, 9.81, min=0.0), _p("e", 1, 0.8, min=0.0, max=1.0), _p("h0", 2, 1.0, min=0.0),
        Var("v1", "Real", 3, "calculatedParameter", "fixed", "calculated"),
        Var("h", "Real", 4, initial="calculated"),
        Var("v", "Real", 5, initial="exact", start=0.0),
        Var("der(h)", "Real", 6, derivative_of="h"),
        Var("der(v)", "Real", 7, derivative_of="v"),
        Var("a", "Real", 8, "input", start=0.0, min=-20.0, max=20.0),
        Var("energy", "Real", 9, "output", initial="calculated"),
        Var("v_impact", "Real", 10, "output", "discrete", "calculated"),
        Var("t_last", "Real", 11, "output", "discrete", "calculated"),
        _p(FIXED_STEP, 12, 0.0),
        Var("n", "Integer", 0, "output", "discrete", "calculated"),
    ],
    "sampled": [
        _p("T", 0, 0.1, min=1e-6),
        Var("x", "Real", 1, initial="exact", start=0.0),
        Var("der(x)", "Real", 2, derivative_of="x"),
        Var("y", "Real", 3, "output", initial="calculated"),
        Var("xs", "Real", 4, "output", "discrete", "calculated"),
        _p(FIXED_STEP, 5, 0.0),
        Var("ticks", "Integer", 0, "output", "discrete", "calculated"),
    ],
    "switch": [
        _p("k", 0, 2.0, min=0.0, max=100.0),
        Var("x", "Real", 1, initial="exact", start=0.0),
        Var("der(x)", "Real", 2, derivative_of="x"),
        Var("u", "Real", 3, "input", start=1.0, min=-10.0, max=10.0),
        Var("y", "Real", 4, "output", initial="calculated"),
        _p(FIXED_STEP, 5, 0.0),
        _p("N", 0, 3, type="Integer", min=1, max=10),
        Var("mode", "Integer", 1, "input", "discrete", start=1, min=0, max=2),
        _p("enabled", 0, 1, type="Boolean"),
        Var("on", "Boolean", 1, "input", "discrete", start=1),
        Var("positive", "Boolean", 2, "output", "continuous", "calculated"),
    ],
    "decay": [
        _p("k", 0, 1.0), _p("c", 1, 2.0), _p("x0", 2, 0.5),
        Var("x", "Real", 3, initial="calculated"),
        Var("der(x)", "Real", 4, derivative_of="x"),
        Var("u", "Real", 5, "input", start=0.0),
        Var("y", "Real", 6, "output", initial="calculated"),
        _p(FIXED_STEP, 7, 0.0),
    ],
}

N_EVENT_INDICATORS = {"bouncing_ball": 1, "sampled": 0, "switch": 0, "decay": 0}


@dataclass
class BuiltModel:
    name: str
    directory: Path  # the extracted FMU
    binary: Path
    model_identifier: str
    guid: str
    variables: list[Var]

    def var(self, name: str) -> Var:
        return next(v for v in self.variables if v.name == name)

    @property
    def n_model_reals(self) -> int:
        return sum(v.type == "Real" and v.name != FIXED_STEP for v in self.variables)


def _descriptor_field(source: str, field: str) -> str:
    match = re.search(rf"\.{field} = \"([^\"]+)\"", source)
    assert match, f"no .{field} in the test model"
    return match.group(1)


def compile_model(name: str, binary: Path, extra_flags: tuple[str, ...] = ()) -> None:
    """Compile tests/c/model_<name>.c with the shell into a shared library (warnings are errors)."""
    compiler = shutil.which(c_compiler())
    if compiler is None:
        import pytest

        pytest.skip(f"no C compiler ({c_compiler()})")
    binary.parent.mkdir(parents=True, exist_ok=True)
    command = [compiler, "-shared", "-fPIC", "-O2", "-std=c99", "-fvisibility=hidden", "-Wall", "-Wextra",
               "-Werror", *extra_flags, "-I", str(fmi_include()), "-I", str(SHELL_DIR), "-I", str(C_DIR),
               *[str(SHELL_DIR / n) for n in SHELL_SOURCES if n.endswith(".c")], str(C_DIR / f"model_{name}.c"),
               "-o", str(binary), "-lm"]
    completed = subprocess.run(command, capture_output=True, text=True)
    assert completed.returncode == 0, f"{' '.join(command)}\n{completed.stderr}"


def _scalar_variable(v: Var, index_of: dict[str, int]) -> str:
    attributes = [f"name={quoteattr(v.name)}", f'valueReference="{v.vr}"', f'causality="{v.causality}"',
                  f'variability="{v.variability}"']
    if v.initial:
        attributes.append(f'initial="{v.initial}"')
    element = [f"{a}={quoteattr(str(value))}" for a, value in (("min", v.min), ("max", v.max)) if value is not None]
    if v.start is not None:
        value = ("true" if v.start else "false") if v.type == "Boolean" else repr(v.start)
        element.append(f'start="{value}"')
    if v.derivative_of:
        element.append(f'derivative="{index_of[v.derivative_of]}"')
    return f"    <ScalarVariable {' '.join(attributes)}><{v.type} {' '.join(element)}/></ScalarVariable>"


def model_description(name: str, model_identifier: str, guid: str, variables: list[Var]) -> str:
    """A minimal FMI 2.0 modelDescription.xml (ME and CS) for one test model."""
    index_of = {v.name: i + 1 for i, v in enumerate(variables)}
    scalars = "\n".join(_scalar_variable(v, index_of) for v in variables)
    outputs = "".join(f'<Unknown index="{index_of[v.name]}"/>' for v in variables if v.causality == "output")
    derivatives = "".join(f'<Unknown index="{index_of[v.name]}"/>' for v in variables if v.derivative_of)
    initial = "".join(
        f'<Unknown index="{index_of[v.name]}"/>' for v in variables
        if (v.causality == "output" and v.initial in ("approx", "calculated")) or v.causality == "calculatedParameter"
        or v.derivative_of or (v.name in {d.derivative_of for d in variables} and v.initial != "exact"))
    capabilities = ('canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
                    'providesDirectionalDerivative="true"')
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}" variableNamingConvention="structured"
  numberOfEventIndicators="{N_EVENT_INDICATORS[name]}" generationTool="ip3d tests (hand-written test model)">
  <ModelExchange modelIdentifier="{model_identifier}" {capabilities}/>
  <CoSimulation modelIdentifier="{model_identifier}" canHandleVariableCommunicationStepSize="true" {capabilities}/>
  <DefaultExperiment startTime="0" stopTime="1" tolerance="1e-6"/>
  <ModelVariables>
{scalars}
  </ModelVariables>
  <ModelStructure>
    <Outputs>{outputs}</Outputs>
    <Derivatives>{derivatives}</Derivatives>
    <InitialUnknowns>{initial}</InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build(name: str, root: Path, extra_flags: tuple[str, ...] = ()) -> BuiltModel:
    """Compile test model ``name`` and lay it out as an extracted FMU under ``root``."""
    source = (C_DIR / f"model_{name}.c").read_text()
    model_identifier = _descriptor_field(source, "model_name")
    guid = _descriptor_field(source, "guid")
    directory = Path(root) / name
    binary = directory / "binaries" / "linux64" / f"{model_identifier}.so"
    compile_model(name, binary, extra_flags)
    variables = MODELS[name]
    (directory / "modelDescription.xml").write_text(model_description(name, model_identifier, guid, variables))
    return BuiltModel(name, directory, binary, model_identifier, guid, variables)


def pack(model: BuiltModel, fmu_path: Path) -> Path:
    """Zip an extracted test model into an .fmu file."""
    with zipfile.ZipFile(fmu_path, "w") as archive:
        for path in sorted(model.directory.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(model.directory).as_posix())
    return fmu_path
