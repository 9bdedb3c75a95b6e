"""The design as Modelica: ``Controllers/Design.mo``, the design stage of the build.

``ip3d design --write-modelica`` (run by ``make fmus`` after the Rig FMU and before the
controller FMUs) linearizes the Rig model of the package, designs, and writes the numbers
the controller blocks take as parameter defaults. The file records what it was computed
from (the Rig's flat model key, the weights files' digests: ``ip3d.fmus.build.generated_from_lines``),
so a controller build refuses a Design.mo older than its inputs. The file is committed (the
package opens in other tools without a build) and rewritten only when it changed.

It is the same on every machine: the solvers' rounding noise differs with the BLAS kernels
(OPENBLAS_CORETYPE=Prescott against Haswell moves K by 5e-14 and P's p14 by 1.5e-9 of
itself), so the planes' cross entries are exact zeros (cosim/design/controllers.py solves the planes
one at a time), every number is written to a step of 1e-9 of its array's largest entry
(:func:`_decimals`), and a file whose numbers are within one step of a new design is kept
as it is (:func:`same_design`: a number on a rounding boundary cannot flip the file).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np

from ip3d.cosim.design.controllers import DEFAULTS, Design, design_from_fmu, load_weights

__all__ = ["design_package_text", "write_design", "read_design_numbers", "same_design", "step_of",
           "DESIGN_FILE", "WRITE_COMMAND", "DIGITS"]

DESIGN_FILE = Path("Controllers") / "Design.mo"
WRITE_COMMAND = "ip3d design --write-modelica"  # modelica/fmus.toml names it as the step that writes DESIGN_FILE
DIGITS = 10  # significant digits of each array's largest entry: see _decimals


def _decimals(values) -> int:
    """Decimal places that keep :data:`DIGITS` significant digits of the largest entry of ``values``.

    The solvers' rounding noise is a few 1e-13 of an array's scale (an entry's error is
    eps times the norm of what it was computed from, not of the entry itself: P's p14 is
    3.1e-6 beside 3.6 and carries noise at 1e-13 absolute), so every entry of an array is
    written to the same absolute step, 1e-9 of its largest entry: four orders above the
    noise, and far below anything a controller or a test can tell apart (half a step,
    5e-10 of the scale, moves no simulated trajectory). An entry below half a step is a
    structural zero carrying noise (the transforms' 1e-15 entries) and is written as 0.0.
    """
    scale = float(np.abs(np.asarray(values, dtype=float)).max(initial=0.0))
    if scale == 0 or not np.isfinite(scale):
        return 1
    return int(DIGITS - 1 - np.floor(np.log10(scale)))


def step_of(values) -> float:
    """The step of the written entries of ``values`` (:func:`_decimals`), for comparisons."""
    return 10.0 ** -_decimals(values)


def _number(value: float, decimals: int) -> str:
    value = float(value) if decimals > 0 else round(float(value), decimals)  # a step of 10 or more
    text = f"{value:.{max(decimals, 1)}f}".rstrip("0")
    text = text + "0" if text.endswith(".") else text
    return "0.0" if float(text) == 0 else text  # no "-0.0"


def _array(values, decimals: int) -> str:
    values = np.asarray(values, dtype=float)
    if values.ndim == 0:
        return _number(values, decimals)
    if values.ndim == 1:
        return "{" + ", ".join(_number(v, decimals) for v in values) + "}"
    return "{" + ", ".join(_array(row, decimals) for row in values) + "}"


def design_entries(result: Design) -> list[tuple[str, str, np.ndarray, str]]:
    """The constants of the ``Design`` package: (name, declaration, unrounded value, description)."""
    x, y = result.mrac["x"], result.mrac["y"]
    entries = [
        ("Real A[8, 8]", result.A, "State matrix of the linear model (from the Rig FMU's Jacobian)"),
        ("Real B[8, 2]", result.B, "Input matrix of the linear model, inputs Vx, Vy [V]"),
        ("Real C[4, 8]", result.C, "Measurement matrix: psi, x, theta, y"),
        ("Real K[2, 8]", result.K, "LQR gain"),
        ("Real L[8, 4]", result.L, "Observer gain (LQR on the dual problem)"),
        ("Real Am[4, 4]", x.Am, f"ITAE reference model, wn = {x.wn:g} rad/s"),
        ("Real p4[4]", x.P[:, 3], "Last column of P (P Am + Am' P = -diag(q))"),
        ("Real gamma", x.gamma, "Adaptation gain"),
        ("Real Tinv_x[4, 4]", np.linalg.inv(x.T), "Inverse transform of the xz plane: z_p = Tinv_x [psi, psi_dot, x, x_dot]"),
        ("Real K0_x[4]", x.K0[0], "Initial MRAC gain of the xz plane"),
        ("Real Tinv_y[4, 4]", np.linalg.inv(y.T), "Inverse transform of the yz plane: z_p = Tinv_y [theta, theta_dot, y, y_dot]"),
        ("Real K0_y[4]", y.K0[0], "Initial MRAC gain of the yz plane"),
    ]
    return [(declaration.split()[1].split("[")[0], declaration, np.asarray(value, dtype=float), description)
            for declaration, value, description in entries]


_CONSTANT = re.compile(r"^  constant Real (\w+)(?:\[[^\]]*\])? = (.*)$", re.M)


def read_design_numbers(text: str) -> dict[str, np.ndarray]:
    """The constants of a written ``Design.mo`` text, name -> array (what the file says)."""
    values = {}
    for match in _CONSTANT.finditer(text):
        literal = match.group(2).replace("{", "[").replace("}", "]")
        values[match.group(1)] = np.asarray(ast.literal_eval(literal), dtype=float)
    return values


def same_design(text: str, result: Design) -> bool:
    """True when a written ``Design.mo`` text (its package, after the header) is ``result`` as
    this writer writes it, but for numbers that differ by at most one rounding step.

    The comparison that decides whether ``write_design`` rewrites the file: the same
    constants, each entry a multiple of its step (:func:`step_of`: as this writer writes
    them) and within one step of the new unrounded value.
    An entry of the file is the unrounded value of the machine that wrote it, rounded:
    half a step from it, plus that machine's noise; so a value that lies on a rounding
    boundary, and rounds one way here and the other way there, leaves the file as it is.
    """
    if _without_numbers(text[text.find("within "):]) != _without_numbers(design_package_text(result)):
        return False  # another text around the numbers (declarations, descriptions, weights)
    written = read_design_numbers(text)
    entries = design_entries(result)
    if list(written) != [name for name, *_ in entries]:
        return False
    for name, _, value, _ in entries:
        old, step = written[name], step_of(value)
        if old.shape != value.shape or not (np.abs(old - value) <= step).all():
            return False
        if not (np.abs(old / step - np.round(old / step)) < 1e-3).all():  # on this writer's grid: not an older format
            return False
    return True


def design_package_text(result: Design) -> str:
    """Modelica source of the ``Design`` package for ``result`` (every array to the step of :func:`_decimals`)."""
    lines = []
    for _, declaration, value, description in design_entries(result):
        text = _array(value, _decimals(value))
        lines.append(f'  constant {declaration} = {text}\n    "{description}";')
    weights = "; ".join(f"{section}: {values}" for section, values in result.weights.items())
    return f"""within InvertedPendulum3D.Controllers;
package Design "Numbers of the controller design (generated by ip3d design --write-modelica; do not edit)"
{chr(10).join(lines)}
  annotation(Documentation(info="<html>
<p>Generated by <code>ip3d design --write-modelica</code> (<code>cosim/design/modelica_design.py</code>;
<code>make fmus</code> runs it): the Rig model linearized at the upright equilibrium, with the
weights {weights.replace('"', "'")}. Change the weights in
<code>cosim/design/design_defaults.toml</code> and run it again; do not edit this file.</p>
</html>"));
end Design;
"""


def _without_numbers(text: str) -> str:
    return _CONSTANT.sub(lambda m: m.group(0)[:m.start(2) - m.start(0)], text)


def write_design(package_dir: Path, out_dir: Path, echo=print, config: Path | None = None) -> bool:
    """The design stage: design from the package's own Rig model, write ``Controllers/Design.mo``.

    Parameters
    ----------
    package_dir : Path
        The Modelica package (its ``Plant.Rig`` is built into ``out_dir`` and linearized).
    out_dir : Path
        Where the Rig FMU is built (or found up to date).
    config : Path, optional
        Design weights overriding ``cosim/design/design_defaults.toml`` (recorded as an input).

    Returns True when the file changed.
    """
    from ip3d.fmus import frontend
    from ip3d.fmus.build import build_fmu, generated_from_lines, load_catalog

    spec = load_catalog()["Rig"]
    rig = build_fmu(spec, package_dir=package_dir, out_dir=out_dir)
    key = frontend.flat_key(package_dir, spec.model_class, memo_dir=out_dir)
    inputs = [DEFAULTS] + ([Path(config)] if config is not None else [])
    header = "\n".join([f"// GENERATED by `{WRITE_COMMAND}` (cosim/design/modelica_design.py): do not edit.",
                        *generated_from_lines(spec.model_class, key, inputs)])
    result = design_from_fmu(rig.path, load_weights(config))
    text = header + "\n" + design_package_text(result)
    path = Path(package_dir) / DESIGN_FILE
    if path.is_file():
        old = path.read_text()
        if old == text:
            return False
        # same inputs and the same numbers to within a rounding step: another machine's noise
        if old.startswith(header + "\n") and same_design(old, result):
            return False
    path.write_text(text)
    echo(f"  wrote {path} (the controller design changed)")
    return True
