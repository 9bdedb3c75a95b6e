"""Cost of FMI calls made from Python through FMPy.

Every measurement starts from a fresh, initialized instance (set up outside the clock),
times a plain loop of calls with ``time.perf_counter`` (garbage collection off, as
``timeit`` does) and is repeated; callers take the best repeat.
"""
from __future__ import annotations

import gc
import time
from ctypes import POINTER, c_double
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Unpacked", "unpack", "value_references", "time_do_steps", "time_cosim_loop",
           "time_derivatives"]


@dataclass
class Unpacked:
    """An extracted FMU: where it lies and what its modelDescription.xml says."""

    directory: Path
    guid: str
    model_identifier: str
    states: list[str]
    vr: dict[str, int]
    outputs: list[str]

    @property
    def n_states(self) -> int:
        """Number of continuous states."""
        return len(self.states)

    @property
    def library(self) -> Path:
        """The linux64 shared library of the FMU."""
        return self.directory / "binaries" / "linux64" / f"{self.model_identifier}.so"


def unpack(fmu: Path, directory: Path) -> Unpacked:
    """Extract an FMU into ``directory`` and read its model description.

    Parameters
    ----------
    fmu : Path
        The ``.fmu`` file.
    directory : Path
        Where to extract it (created if missing).

    Returns
    -------
    Unpacked
    """
    from fmpy import extract, read_model_description

    description = read_model_description(str(fmu))
    extract(str(fmu), str(directory))
    return Unpacked(
        directory=Path(directory),
        guid=description.guid,
        model_identifier=description.coSimulation.modelIdentifier,
        states=[d.variable.derivative.name for d in description.derivatives],
        vr={v.name: v.valueReference for v in description.modelVariables},
        outputs=[v.name for v in description.modelVariables if v.causality == "output"],
    )


def value_references(fmu: Unpacked, values: dict[str, float]) -> tuple[list[int], list[float]]:
    """The value references and values of a name -> value mapping, for ``setReal``."""
    return [fmu.vr[name] for name in values], [float(v) for v in values.values()]


def _start(fmu: Unpacked, kind: str, start_values: dict[str, float]):
    """A fresh instance, parameters set, initialized with the FMU's default tolerance.

    Model Exchange instances are left in continuous-time mode.
    """
    from fmpy.fmi2 import FMU2Model, FMU2Slave

    cls = FMU2Slave if kind == "cs" else FMU2Model
    instance = cls(guid=fmu.guid, unzipDirectory=str(fmu.directory),
                   modelIdentifier=fmu.model_identifier, instanceName="bench")
    instance.instantiate()
    instance.setupExperiment()  # tolerance undefined: the FMU's default applies
    if start_values:
        instance.setReal(*value_references(fmu, start_values))
    instance.enterInitializationMode()
    instance.exitInitializationMode()
    if kind == "me":
        while instance.newDiscreteStates()[0]:
            pass
        instance.enterContinuousTimeMode()
    return instance


def _timed(loop) -> float:
    """Run ``loop()`` with garbage collection off; its wall time [s]."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        started = time.perf_counter()
        loop()
        return time.perf_counter() - started
    finally:
        if enabled:
            gc.enable()


def time_do_steps(fmu: Unpacked, n_steps: int, step: float, repeats: int,
                  start_values: dict[str, float], read: list[str]) -> tuple[list[float], list[float]]:
    """Time ``n_steps`` calls of ``fmi2DoStep`` (Co-Simulation), nothing else in the loop.

    Parameters
    ----------
    fmu : Unpacked
    n_steps : int
        DoSteps per repeat, from t = 0.
    step : float
        Communication step [s].
    repeats : int
        Number of repeats, each on a fresh instance.
    start_values : dict
        Parameters set before initialization (e.g. ``psi_0``, ``solver.fixed_step``).
    read : list of str
        Variables read after the last repeat, to compare with the C driver.

    Returns
    -------
    seconds_per_step : list of float
        One entry per repeat.
    final : list of float
        The values of ``read`` after the last repeat.
    """
    per_step, final = [], []
    for _ in range(repeats):
        slave = _start(fmu, "cs", start_values)
        do_step = slave.doStep

        def loop():
            t = 0.0
            for _ in range(n_steps):
                do_step(t, step)
                t += step

        per_step.append(_timed(loop) / n_steps)
        final = list(slave.getReal([fmu.vr[name] for name in read]))
        slave.terminate()
        slave.freeInstance()
    return per_step, final


def time_cosim_loop(fmu: Unpacked, n_steps: int, step: float, repeats: int,
                    start_values: dict[str, float], inputs: dict[str, float]) -> list[float]:
    """Time a co-simulation master's step: set the inputs, ``fmi2DoStep``, get the outputs.

    Parameters
    ----------
    fmu : Unpacked
    n_steps, step, repeats, start_values
        As for ``time_do_steps``.
    inputs : dict
        Input name -> value, set before every step (constant, so the trajectory is that of
        ``time_do_steps`` when the values equal the inputs' start values).

    Returns
    -------
    list of float
        Wall seconds per step, one entry per repeat.
    """
    input_vr, input_values = value_references(fmu, inputs)
    output_vr = [fmu.vr[name] for name in fmu.outputs]
    per_step = []
    for _ in range(repeats):
        slave = _start(fmu, "cs", start_values)
        do_step, set_real, get_real = slave.doStep, slave.setReal, slave.getReal

        def loop():
            t = 0.0
            for _ in range(n_steps):
                set_real(input_vr, input_values)
                do_step(t, step)
                get_real(output_vr)
                t += step

        per_step.append(_timed(loop) / n_steps)
        slave.terminate()
        slave.freeInstance()
    return per_step


def time_derivatives(fmu: Unpacked, n_evals: int, repeats: int,
                     start_values: dict[str, float]) -> tuple[list[float], list[float]]:
    """Time ``fmi2SetContinuousStates`` + ``fmi2GetDerivatives`` (Model Exchange).

    The states are those after initialization, set again before every evaluation (the
    FMU recomputes the derivatives after every ``fmi2SetContinuousStates``).

    Parameters
    ----------
    fmu : Unpacked
    n_evals : int
        Evaluations per repeat.
    repeats : int
        Number of repeats, each on a fresh instance.
    start_values : dict
        Parameters set before initialization.

    Returns
    -------
    seconds_per_eval : list of float
        One entry per repeat.
    derivatives : list of float
        The derivatives of the last evaluation, to compare with the C driver.
    """
    nx = fmu.n_states
    x, dx = np.zeros(nx), np.zeros(nx)
    px, pdx = x.ctypes.data_as(POINTER(c_double)), dx.ctypes.data_as(POINTER(c_double))
    per_eval = []
    for _ in range(repeats):
        model = _start(fmu, "me", start_values)
        model.getContinuousStates(px, nx)
        set_states, get_derivatives = model.setContinuousStates, model.getDerivatives

        def loop():
            for _ in range(n_evals):
                set_states(px, nx)
                get_derivatives(pdx, nx)

        per_eval.append(_timed(loop) / n_evals)
        model.terminate()
        model.freeInstance()
    return per_eval, dx.tolist()
