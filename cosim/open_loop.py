"""The open-loop fall of the rod: the Rig FMU from a small tilt with zero voltage."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ip3d.cosim.results import write_csv, write_json

__all__ = ["simulate_open_loop", "plot_open_loop"]

OUTPUTS = ["psi", "psi_dot", "x", "x_dot", "theta", "theta_dot", "y", "y_dot", "X_B", "Y_B", "Z_B"]


def simulate_open_loop(fmu: Path, psi_0: float = np.radians(2.0), theta_0: float = np.radians(1.0),
                       duration: float = 1.0, step: float = 1e-3, fmi_type: str = "CoSimulation"):
    """Simulate the rig released from a tilt, voltages at zero.

    Parameters
    ----------
    fmu : path
        The Rig FMU.
    psi_0, theta_0 : float
        Initial tilt [rad].
    duration, step : float
        Stop time and output interval [s].

    Returns
    -------
    numpy structured array
        ``time`` and the Rig's outputs, SI units.
    """
    from fmpy import simulate_fmu

    return simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=duration, output_interval=step,
                        start_values={"psi_0": psi_0, "theta_0": theta_0}, output=OUTPUTS)


def plot_open_loop(result, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_angles, ax_top) = plt.subplots(1, 2, figsize=(11, 4.2))
    t = result["time"]
    ax_angles.plot(t, np.degrees(result["psi"]), label="psi")
    ax_angles.plot(t, np.degrees(result["theta"]), label="theta")
    ax_angles.set(xlabel="time [s]", ylabel="tilt [deg]", title="Open-loop fall of the rod (V = 0)")
    ax_angles.grid(True)
    ax_angles.legend()
    ax_top.plot(result["X_B"] * 100, result["Y_B"] * 100, label="sphere")
    ax_top.plot(result["x"] * 100, result["y"] * 100, "k+", label="cart")
    ax_top.set(xlabel="x [cm]", ylabel="y [cm]", title="Top view", aspect="equal")
    ax_top.grid(True)
    ax_top.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(fmu: Path, out_dir: Path, echo=print) -> dict:
    """Simulate, write CSV, JSON summary and plot under ``out_dir``; return the summary."""
    from fmpy import read_model_description

    result = simulate_open_loop(fmu)
    units = {v.name: v.unit or "" for v in read_model_description(str(fmu)).modelVariables}
    columns = {"time": result["time"], **{n: result[n] for n in OUTPUTS}}
    write_csv(out_dir / "open_loop.csv", columns, {"time": "s", **units})
    fallen = np.abs(np.degrees(result["psi"])) > 45
    summary = {
        "scenario": "open-loop fall from psi_0 = 2 deg, theta_0 = 1 deg, V = 0",
        "duration_s": float(result["time"][-1]),
        "time_to_45_deg_s": float(result["time"][np.argmax(fallen)]) if fallen.any() else None,
        "final_psi_deg": float(np.degrees(result["psi"][-1])),
        "final_theta_deg": float(np.degrees(result["theta"][-1])),
    }
    write_json(out_dir / "open_loop.json", summary)
    plot_open_loop(result, out_dir / "open_loop.png")
    echo(f"  open-loop fall: psi reaches 45 deg after {summary['time_to_45_deg_s']} s")
    echo(f"  wrote {out_dir / 'open_loop.csv'}, open_loop.json, open_loop.png")
    return summary
