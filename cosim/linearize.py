"""Linearization of a plant FMU through its directional derivatives.

The A and B matrices of the controller design come from here, that is from the Modelica
model through the FMU, never typed in.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["STATE_ORDER", "INPUTS", "linearize_fmu"]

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
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    variables = {v.name: v for v in md.modelVariables}
    state_of = {}
    for unknown in md.outputs:
        if unknown.variable.name in outputs:
            dependencies = unknown.dependencies or []
            if len(dependencies) != 1 or dependencies[0] not in [d.variable.derivative for d in md.derivatives]:
                raise ValueError(f"{path}: output {unknown.variable.name} is not a copy of one state")
            state_of[unknown.variable.name] = dependencies[0]
    missing = [n for n in outputs if n not in state_of] + [n for n in inputs if n not in variables]
    if missing:
        raise ValueError(f"{path}: no such output or input: {', '.join(missing)}")
    derivative_of = {d.variable.derivative.name: d.variable for d in md.derivatives}
    states = [state_of[n] for n in outputs]
    unknowns = [derivative_of[s.name].valueReference for s in states]
    knowns = [s.valueReference for s in states]
    input_refs = [variables[n].valueReference for n in inputs]
    workdir = tempfile.mkdtemp(prefix="ip3d-linearize-")
    try:
        unzipdir = extract(str(path), workdir)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="linearize")
        fmu.instantiate()
        try:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            for name, value in (parameters or {}).items():
                if name not in variables:
                    raise ValueError(f"{path}: no parameter {name!r}")
                fmu.setReal([variables[name].valueReference], [float(value)])
            fmu.exitInitializationMode()
            A = np.column_stack([fmu.getDirectionalDerivative(unknowns, [k], [1.0]) for k in knowns])
            B = np.column_stack([fmu.getDirectionalDerivative(unknowns, [u], [1.0]) for u in input_refs])
            fmu.terminate()
        finally:
            fmu.freeInstance()
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return A, B
