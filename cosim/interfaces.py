"""Names of the models' start parameters that the Python side sets, in one place.

A run starts the rig at its initial state and the controller's observer at the first
measurement (rates zero, as the Modelica ``Examples.ClosedLoop*`` bind it): the scenarios
(:mod:`ip3d.cosim.scenario`) and the bridge (:mod:`ip3d.hardware_io.bridge`) take the names from here.
The ``.ssd`` systems of ``cosim/systems`` are hand-written data that bind the same
parameters; ``tests/test_one_source.py`` checks that they use these names, and that the
FMUs declare them.
"""
from __future__ import annotations

__all__ = ["MEASURED_STATES", "RIG_START", "OBSERVER_START", "observer_start"]

# the states a start is given for, in the controllers' measurement order (psi_m, x_m, theta_m, y_m)
MEASURED_STATES = ("psi", "x", "theta", "y")

# state -> the Rig's parameter of its initial value [rad or m]
RIG_START = {"psi": "psi_0", "x": "x_0", "theta": "theta_0", "y": "y_0"}

# state -> the controllers' parameter of the observer's start (LQRController, MRACController) [rad or m]
OBSERVER_START = {"psi": "psi_hat_0", "x": "x_hat_0", "theta": "theta_hat_0", "y": "y_hat_0"}


def observer_start(measurement: dict) -> dict:
    """The controller's observer start parameters for a first ``measurement``.

    Parameters
    ----------
    measurement : dict
        ``{"psi": rad, "x": m, "theta": rad, "y": m}``.

    Returns
    -------
    dict
        ``{"psi_hat_0": ..., "x_hat_0": ..., "theta_hat_0": ..., "y_hat_0": ...}``; the
        rates' starts keep their default, zero.
    """
    return {OBSERVER_START[state]: measurement[state] for state in MEASURED_STATES}
