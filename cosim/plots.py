"""Plots of co-simulated runs, controllers overlaid."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["plot_runs", "comparison_title"]


def _scenario_text(scenario) -> str:
    """What a scenario does: its start and its setpoint steps, e.g. ``start psi 3, theta 3 deg,
    x 5, y 5 cm; x_ref 5 cm at 4 s``."""
    initial = scenario.initial
    start = (f"start psi {math.degrees(initial['psi']):g}, theta {math.degrees(initial['theta']):g} deg, "
             f"x {initial['x'] * 100:g}, y {initial['y'] * 100:g} cm")
    steps = [f"{name} {value * 100:g} cm at {time:g} s" for time, values in scenario.setpoints
             for name, value in values.items()]
    return "; ".join([start, *steps])


def comparison_title(scenarios: dict, outcomes: dict | None = None) -> str:
    """The title of the comparison plot: the scenarios compared and what they do.

    Parameters
    ----------
    scenarios : dict
        Label -> :class:`ip3d.cosim.scenario.Scenario` of each run plotted.
    outcomes : dict, optional
        Label -> outcome; one that is not ``ok`` is named after the label.

    Returns
    -------
    str
        Two lines: the labels with their scenario files (``LQR (lqr.toml) and MRAC
        (mrac.toml, fell): co-simulated FMUs``), then the start and setpoint steps, once
        when the scenarios share them, else per label.
    """
    outcomes = outcomes or {}
    names = []
    for label, scenario in scenarios.items():
        notes = [Path(scenario.path).name] + ([outcomes[label]] if outcomes.get(label, "ok") != "ok" else [])
        names.append(f"{label} ({', '.join(notes)})")
    texts = {label: _scenario_text(scenario) for label, scenario in scenarios.items()}
    if len(set(texts.values())) == 1:
        what = next(iter(texts.values()))
    else:
        what = " | ".join(f"{label}: {text}" for label, text in texts.items())
    return f"{' and '.join(names)}: co-simulated FMUs\n{what}"


def plot_runs(runs: dict, path: Path, title: str) -> Path:
    """Angles, cart positions (with setpoints), voltages and the top view of sphere and cart.

    ``runs`` maps a label to a :class:`ip3d.cosim.master.Result` of a scenario; ``title`` names
    them (:func:`comparison_title`).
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
