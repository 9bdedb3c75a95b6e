"""Plots of co-simulated runs, controllers overlaid."""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_runs"]


def plot_runs(runs: dict, path: Path, title: str) -> Path:
    """Angles, cart positions (with setpoints), voltages and the top view of sphere and cart.

    ``runs`` maps a label to a :class:`cosim.master.Result` of a scenario.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    (ax_angle, ax_cart), (ax_volt, ax_top) = axes
    for label, r in runs.items():
        t = r.time
        line, = ax_angle.plot(t, np.degrees(r["rig.psi"]), label=f"{label} psi")
        color = line.get_color()
        ax_angle.plot(t, np.degrees(r["rig.theta"]), "--", color=color, label=f"{label} theta")
        ax_cart.plot(t, r["rig.x"] * 100, color=color, label=f"{label} x")
        ax_cart.plot(t, r["rig.y"] * 100, "--", color=color, label=f"{label} y")
        ax_volt.plot(t, r["controller.Vx"], color=color, label=f"{label} Vx")
        ax_volt.plot(t, r["controller.Vy"], "--", color=color, label=f"{label} Vy")
        ax_top.plot(r["rig.X_B"] * 100, r["rig.Y_B"] * 100, color=color, lw=0.8, label=f"{label} sphere")
        ax_top.plot(r["rig.x"] * 100, r["rig.y"] * 100, ":", color=color, label=f"{label} cart")
    first = next(iter(runs.values()))
    if "setpoints.x_ref" in first.columns:
        ax_cart.plot(first.time, first["setpoints.x_ref"] * 100, "k-", lw=0.7, label="x_ref")
        ax_cart.plot(first.time, first["setpoints.y_ref"] * 100, "k--", lw=0.7, label="y_ref")
    ax_angle.set(xlabel="time [s]", ylabel="tilt [deg]", title="Rod angles")
    ax_cart.set(xlabel="time [s]", ylabel="position [cm]", title="Cart positions")
    ax_volt.set(xlabel="time [s]", ylabel="voltage [V]", title="Drive voltages")
    ax_top.set(xlabel="x [cm]", ylabel="y [cm]", title="Top view: sphere and cart paths", aspect="equal")
    for ax in axes.flat:
        ax.grid(True)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
