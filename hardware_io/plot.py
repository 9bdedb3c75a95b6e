"""``ip3d plot-log``: a bridge run on one page (angles, cart, voltages, loop timing)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_log"]


def plot_log(log: dict, path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = log["time"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    (ax_angle, ax_cart), (ax_volt, ax_time) = axes
    ax_angle.plot(t, np.degrees(log["psi_m"]), label="psi measured")
    ax_angle.plot(t, np.degrees(log["theta_m"]), label="theta measured")
    if "psi_hat" in log:
        ax_angle.plot(t, np.degrees(log["psi_hat"]), ":", label="psi estimate")
        ax_angle.plot(t, np.degrees(log["theta_hat"]), ":", label="theta estimate")
    ax_cart.plot(t, log["x_m"] * 100, label="x")
    ax_cart.plot(t, log["y_m"] * 100, label="y")
    ax_volt.plot(t, log["Vx_cmd"], label="Vx commanded")
    ax_volt.plot(t, log["Vy_cmd"], label="Vy commanded")
    ax_volt.plot(t, log["Vx_applied"], ":", label="Vx applied (rig)")
    ax_volt.plot(t, log["Vy_applied"], ":", label="Vy applied (rig)")
    ax_time.plot(t, log["period"] * 1e3, ".", ms=1, label="loop period")
    if np.isfinite(log.get("sensor_to_command", np.array([np.nan]))).any():
        ax_time.plot(t, log["sensor_to_command"] * 1e3, ".", ms=1, label="sensor to command")
    ax_angle.set(xlabel="time [s]", ylabel="tilt [deg]", title="Rod angles")
    ax_cart.set(xlabel="time [s]", ylabel="position [cm]", title="Cart (encoders)")
    ax_volt.set(xlabel="time [s]", ylabel="voltage [V]", title="Drive voltages")
    ax_time.set(xlabel="time [s]", ylabel="[ms]", title=f"Timing ({int(np.nansum(log['deadline_miss']))} deadline misses)")
    for ax in axes.flat:
        ax.grid(True)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
