"""Linearization of a plant FMU through its directional derivatives.

The A and B matrices of the controller design come from here, that is from the Modelica
model through the FMU, never typed in. The FMU runs on the one runtime layer of the
project (:class:`ip3d.cosim.blocks.FmuBlock`).
"""
from __future__ import annotations

from pathlib import Path

from ip3d.cosim.blocks import FmuBlock

__all__ = ["STATE_ORDER", "INPUTS", "linearize_fmu"]

# the state vector X of the design (paper section 4), as the plant's output names
STATE_ORDER = ("psi", "psi_dot", "x", "x_dot", "theta", "theta_dot", "y", "y_dot")
INPUTS = ("Vx", "Vy")


def linearize_fmu(path: Path, outputs=STATE_ORDER, inputs=INPUTS, parameters: dict | None = None):
    """A and B of ``X' = A X + B U`` at the FMU's initial point, X in the order of ``outputs``.

    Each name in ``outputs`` must be an output that equals one state (its ModelStructure
    lists exactly one dependency, a state); the Jacobian is read with
    ``fmi2GetDirectionalDerivative`` after initialization with ``parameters``.

    Parameters
    ----------
    path : path
        A plant FMU (e.g. ``build/fmus/Rig.fmu``).
    outputs : sequence of str
        The state order, as output names.
    inputs : sequence of str
        The input order.
    parameters : dict, optional
        Parameter values to set before initialization (the default point is the upright
        equilibrium at rest: all initial values zero).

    Returns
    -------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)

    Raises
    ------
    ValueError
        For an output that is not a copy of one state, a missing output or input, or an
        unknown parameter.
    ip3d.cosim.blocks.BlockError
        When an FMI call fails (with the FMU's message).
    """
    block = FmuBlock("linearize", path, parameters)
    md = block.model_description
    state_of = {}
    for unknown in md.outputs:
        if unknown.variable.name in outputs:
            dependencies = unknown.dependencies or []
            if len(dependencies) != 1 or dependencies[0] not in [d.variable.derivative for d in md.derivatives]:
                raise ValueError(f"{path}: output {unknown.variable.name} is not a copy of one state")
            state_of[unknown.variable.name] = dependencies[0]
    missing = [n for n in outputs if n not in state_of] + [n for n in inputs if n not in block.variables]
    if missing:
        raise ValueError(f"{path}: no such output or input: {', '.join(missing)}")
    derivative_of = {d.variable.derivative.name: d.variable.name for d in md.derivatives}
    states = [state_of[n].name for n in outputs]
    derivatives = [derivative_of[s] for s in states]
    block.start(0.0)
    try:
        return block.jacobian(0.0, derivatives, states), block.jacobian(0.0, derivatives, list(inputs))
    finally:
        block.stop()
