"""``ip3d plot-log``: a bridge run on one page (angles, cart, voltages, loop timing); with
``--html`` any run's CSV as zoomable plots of every signal (:mod:`ip3d.hardware_io.view.html_report`)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

__all__ = ["plot_log", "run_plot_log", "COLUMNS"]

# the columns plotted (each in the unit the bridge logs it in), and the optional groups:
# plotted when the log has them, and then all of the group
COLUMNS = ("time", "psi_m", "theta_m", "x_m", "y_m", "Vx_cmd", "Vy_cmd", "Vx_applied", "Vy_applied", "period",
           "deadline_miss")
OPTIONAL = (("psi_hat", "theta_hat"), ("sensor_to_command",))
# largest magnitude drawn: matplotlib's margins and ticks overflow (an error) beyond about 1e307
DRAWABLE = 1e300


def plot_log(log: dict, path: Path, title: str = "") -> Path:
    """Plot a log read by :func:`ip3d.hardware_io.log.read_log` to the PNG ``path`` (whole or not
    at all). A log without the columns plotted is refused (:class:`ip3d.hardware_io.log.LogError`);
    a trace without any value says so in its legend, and so do values too large to draw."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ip3d.cosim.files import atomic_write

    from ip3d.hardware_io.log import LogError, require

    optional = [name for group in OPTIONAL if any(name in log for name in group) for name in group]
    require(log, [*COLUMNS, *optional], "plot-log")
    t = log["time"]
    if not np.isfinite(t).any():
        raise LogError(f"{getattr(log, 'path', 'the log')}: no values in column 'time': nothing to plot against")
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    (ax_angle, ax_cart), (ax_volt, ax_time) = axes
    deg = 180 / np.pi
    _trace(ax_angle, t, log["psi_m"], deg, "-", "psi measured")
    _trace(ax_angle, t, log["theta_m"], deg, "-", "theta measured")
    if "psi_hat" in log:
        _trace(ax_angle, t, log["psi_hat"], deg, ":", "psi estimate")
        _trace(ax_angle, t, log["theta_hat"], deg, ":", "theta estimate")
    _trace(ax_cart, t, log["x_m"], 100, "-", "x")
    _trace(ax_cart, t, log["y_m"], 100, "-", "y")
    _trace(ax_volt, t, log["Vx_cmd"], 1, "-", "Vx commanded")
    _trace(ax_volt, t, log["Vy_cmd"], 1, "-", "Vy commanded")
    _trace(ax_volt, t, log["Vx_applied"], 1, ":", "Vx applied (rig)")
    _trace(ax_volt, t, log["Vy_applied"], 1, ":", "Vy applied (rig)")
    _trace(ax_time, t, log["period"], 1e3, ".", "loop period")
    if "sensor_to_command" in log and np.isfinite(log["sensor_to_command"]).any():
        _trace(ax_time, t, log["sensor_to_command"], 1e3, ".", "sensor to command")
    ax_angle.set(xlabel="time [s]", ylabel="tilt [deg]", title="Rod angles")
    ax_cart.set(xlabel="time [s]", ylabel="position [cm]", title="Cart (encoders)")
    ax_volt.set(xlabel="time [s]", ylabel="voltage [V]", title="Drive voltages")
    misses = (f"{np.nansum(log['deadline_miss']):.6g} deadline misses" if np.isfinite(log["deadline_miss"]).any()
              else "deadline misses not logged")
    ax_time.set(xlabel="time [s]", ylabel="[ms]", title=f"Timing ({misses})")
    for ax in axes.flat:
        ax.grid(True)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    try:
        with atomic_write(path, "plot") as partial:
            fig.savefig(partial, format="png", dpi=100)
    finally:
        plt.close(fig)
    return path


def _trace(ax, t, values, scale: float, style: str, label: str) -> None:
    """Plot ``values * scale`` against ``t``; the label says when no value was logged and how
    many values are too large to draw (they would overflow the scaling or the axes)."""
    with np.errstate(over="ignore", invalid="ignore"):
        scaled = values * scale
    drawable = np.isfinite(scaled) & (np.abs(scaled) < DRAWABLE) & np.isfinite(t)
    off_scale = int(np.count_nonzero(np.isfinite(t) & ~np.isnan(values) & ~drawable))
    if not np.isfinite(values).any():
        label += " (no values)"
    elif off_scale:
        label += f" ({off_scale} value{'s' * (off_scale != 1)} too large to draw)"
    ax.plot(np.where(drawable, t, np.nan), np.where(drawable, scaled, np.nan), style,
            **({"ms": 1} if style == "." else {}), label=label)


def run_plot_log(args) -> int:
    """The ``ip3d plot-log LOG [--out PNG]`` command: exit 2 for an unusable log or output,
    1 when the plot cannot be written, 0 when it was."""
    from ip3d.cosim.files import OutputError, check_output, same_file

    from ip3d.hardware_io.log import LogError, read_log

    suffix = ".html" if getattr(args, "html", False) else ".png"
    out = args.out or args.log.with_suffix(suffix)
    if same_file(out, args.log):
        print(f"error: the plot {out} would overwrite the log itself; give --out", file=sys.stderr)
        return 2
    if suffix == ".html":
        return _run_plot_html(args.log, out, bool(args.out))
    try:
        check_output(out, "plot", suffix=".png")
        log = read_log(args.log)
    except (OutputError, LogError) as error:
        print(f"error: {'--out ' if args.out and isinstance(error, OutputError) else ''}{error}", file=sys.stderr)
        return 2
    try:
        plot_log(log, out, str(args.log))
    except LogError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OutputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(f"wrote {out}")
    return 0


def _run_plot_html(log: Path, out: Path, out_given: bool) -> int:
    """``ip3d plot-log LOG --html``: every column of a results CSV (a bridge log, a
    simulation's) in one HTML file; exit statuses as :func:`run_plot_log`."""
    from ip3d.cosim.files import OutputError, check_output
    from ip3d.cosim.results import ResultsError, read_results

    from ip3d.hardware_io.view.html_report import write_html

    try:
        check_output(out, "HTML plot", suffix=".html")
        table = read_results(log, what="a run's CSV (a bridge log or a simulation's)")
    except (OutputError, ResultsError) as error:
        print(f"error: {'--out ' if out_given and isinstance(error, OutputError) else ''}{error}", file=sys.stderr)
        return 2
    if not len(table.columns["time"]):
        print(f"error: {log}: no rows (only its header): nothing to plot", file=sys.stderr)
        return 2
    try:
        thinned = write_html(table.columns, table.units, out, str(log))
    except OutputError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(f"wrote {out}" + (f" (min and max of every {thinned} samples)" if thinned > 1 else ""))
    return 0
