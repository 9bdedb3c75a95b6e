"""LQR and MRAC closed loops from the same start, side by side (monolithic closed-loop FMUs).

Until the co-simulation master exists this runs ``ClosedLoopLQR.fmu`` and
``ClosedLoopMRAC.fmu`` (Rig and controller compiled together, ideal measurements).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .metrics import response_summary
from .results import write_csv, write_json

__all__ = ["simulate_closed_loop", "plot_comparison", "run", "CONTROLLERS"]

CONTROLLERS = {"LQR": "ClosedLoopLQR", "MRAC": "ClosedLoopMRAC"}
SIGNALS = ["psi", "x", "theta", "y", "Vx", "Vy"]


def simulate_closed_loop(fmu: Path, duration: float = 5.0, step: float = 1e-3, start_values: dict | None = None):
    """Simulate a closed-loop FMU (Co-Simulation, 1 ms output) from its default start.

    Returns a numpy structured array with ``time`` and :data:`SIGNALS` (SI units).
    """
    from fmpy import simulate_fmu

    return simulate_fmu(str(fmu), stop_time=duration, output_interval=step, start_values=start_values or {},
                        output=SIGNALS)


def plot_comparison(results: dict, path: Path) -> Path:
    """Angles, cart positions, voltages and the top view, controllers overlaid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    (ax_angle, ax_cart), (ax_volt, ax_top) = axes
    for label, r in results.items():
        t = r["time"]
        line, = ax_angle.plot(t, np.degrees(r["psi"]), label=f"{label} psi")
        ax_angle.plot(t, np.degrees(r["theta"]), "--", color=line.get_color(), label=f"{label} theta")
        ax_cart.plot(t, r["x"] * 100, color=line.get_color(), label=f"{label} x")
        ax_cart.plot(t, r["y"] * 100, "--", color=line.get_color(), label=f"{label} y")
        ax_volt.plot(t, r["Vx"], color=line.get_color(), label=f"{label} Vx")
        ax_volt.plot(t, r["Vy"], "--", color=line.get_color(), label=f"{label} Vy")
        ax_top.plot(r["x"] * 100, r["y"] * 100, color=line.get_color(), label=f"{label} cart")
    ax_angle.set(xlabel="time [s]", ylabel="tilt [deg]", title="Rod angles")
    ax_cart.set(xlabel="time [s]", ylabel="position [cm]", title="Cart positions")
    ax_volt.set(xlabel="time [s]", ylabel="voltage [V]", title="Drive voltages")
    ax_top.set(xlabel="x [cm]", ylabel="y [cm]", title="Top view of the cart path", aspect="equal")
    for ax in axes.flat:
        ax.grid(True)
        ax.legend(fontsize=8)
    fig.suptitle("LQR and MRAC from psi = theta = 3 deg, cart at (5 cm, 5 cm)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(fmus: dict, out_dir: Path, echo=print) -> dict:
    """Simulate both loops, write CSVs, a JSON summary, the plot; print the table."""
    from fmpy import read_model_description

    results, summary = {}, {}
    for label, name in CONTROLLERS.items():
        path = fmus[name]
        r = simulate_closed_loop(path)
        results[label] = r
        units = {v.name: v.unit or "" for v in read_model_description(str(path)).modelVariables}
        write_csv(out_dir / f"closed_loop_{label.lower()}.csv", {n: r[n] for n in ["time", *SIGNALS]},
                  {"time": "s", **units})
        summary[label] = response_summary(r)
    write_json(out_dir / "closed_loop.json", {"start": "psi_0 = theta_0 = 3 deg, x_0 = y_0 = 5 cm, setpoint 0",
                                              "controllers": summary})
    plot_comparison(results, out_dir / "closed_loop.png")
    rows = [("peak tilt [deg]", "peak_tilt_deg", "{:.2f}"), ("2% settling, tilt [s]", "settling_time_tilt_s", "{:.2f}"),
            ("2% settling, cart [s]", "settling_time_cart_s", "{:.2f}"), ("peak |V| [V]", "peak_voltage_V", "{:.2f}"),
            ("final cart offset [mm]", "final_cart_offset_mm", "{:.3f}")]
    echo(f"  {'':<24}" + "".join(f"{label:>10}" for label in CONTROLLERS))
    for title, key, fmt in rows:
        echo(f"  {title:<24}" + "".join(f"{fmt.format(summary[label][key]):>10}" for label in CONTROLLERS))
    echo(f"  wrote {out_dir / 'closed_loop.png'}, closed_loop.json and a CSV per controller")
    return summary
