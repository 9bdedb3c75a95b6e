"""Plots of a sweep's results (``ip3d sweep-plot``): one PNG per study.

2-D grids: maps of ``balanced`` and of the 2 % settling time of the tilt per controller,
side by side (the region of attraction); 1-D grids: figures against the parameter, a line
per controller; random samples: distributions of the peak tilt and a sensitivity ranking
of the sampled parameters (|Spearman rank correlation| with the peak tilt).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ip3d.cosim.sweeps.file import SweepError

__all__ = ["read_results", "write_plots"]

CURVES = [("balanced", "balanced (1 = stayed up to the end)"), ("peak_tilt_deg", "peak tilt [deg]"),
          ("settling_time_tilt_s", "2% settling, tilt [s]"), ("rms_effort_V", "RMS effort [V]")]


def read_results(path: Path) -> tuple[list[dict], list[dict], list[str]]:
    """Rows, studies and controllers of a sweep's Parquet file."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as error:  # pyarrow raises ArrowInvalid, OSError
        raise SweepError(f"{path}: not a readable Parquet file ({error})") from None
    metadata = table.schema.metadata or {}
    if b"ip3d.studies" not in metadata:
        raise SweepError(f"{path}: not the results of ip3d sweep (no 'ip3d.studies' in its metadata)")
    return (table.to_pylist(), json.loads(metadata[b"ip3d.studies"]), json.loads(metadata[b"ip3d.controllers"]))


def _values(rows: list[dict], key: str) -> np.ndarray:
    return np.array([np.nan if row.get(key) is None else float(row[key]) for row in rows])


def _map(ax, rows, study, metric, title, cmap, vmin=None, vmax=None):
    x_axis, y_axis = study["grid"]
    xs, ys = x_axis["values"], y_axis["values"]
    grid = np.full((len(ys), len(xs)), np.nan)
    for row in rows:
        value = row.get(metric)
        if value is not None:
            grid[ys.index(row[y_axis["name"]]), xs.index(row[x_axis["name"]])] = float(value)
    colours = __import__("matplotlib").colormaps[cmap].copy()
    colours.set_bad("0.8")
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap=colours, vmin=vmin, vmax=vmax)
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs], fontsize=7,
                  rotation=45)
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys], fontsize=7)
    ax.set_xlabel(x_axis["name"])
    ax.set_ylabel(y_axis["name"])
    ax.set_title(title, fontsize=9)
    return image


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import spearmanr

    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return float("nan")
    return float(spearmanr(a[ok], b[ok]).statistic)


def _plot_study(rows, study, controllers, path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {c: [r for r in rows if r["controller"] == c] for c in controllers}
    name = study["name"]
    if study["kind"] == "grid" and len(study["grid"]) == 2:
        fig, axes = plt.subplots(2, len(controllers), figsize=(4.2 * len(controllers), 7), squeeze=False)
        longest = max([v for r in rows if (v := r.get("settling_time_tilt_s")) is not None], default=1.0)
        for k, c in enumerate(controllers):
            _map(axes[0, k], by[c], study, "balanced", f"{c}: balanced (yellow), fell (purple)", "viridis", 0, 1)
            image = _map(axes[1, k], [r for r in by[c] if r["balanced"]], study, "settling_time_tilt_s",
                         f"{c}: 2% settling of the tilt [s]\n(grey: fell, or not settled)", "magma_r", 0, longest)
            fig.colorbar(image, ax=axes[1, k], shrink=0.8)
    elif study["kind"] == "grid" and len(study["grid"]) == 1:
        axis = study["grid"][0]
        fig, axes = plt.subplots(len(CURVES), 1, figsize=(6.5, 2.2 * len(CURVES)), sharex=True, squeeze=False)
        for (metric, label), ax in zip(CURVES, axes[:, 0]):
            for c in controllers:
                order = sorted(by[c], key=lambda r: r[axis["name"]])
                ax.plot([r[axis["name"]] for r in order], _values(order, metric), "o-", label=c)
            ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
        axes[0, 0].legend()
        axes[-1, 0].set_xlabel(axis["name"])
    elif study["random"]:
        sampled = [a["name"] for a in study["random"]]
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        peaks = _values(rows, "peak_tilt_deg")
        peaks = peaks[np.isfinite(peaks)]
        bins = np.linspace(peaks.min(), peaks.max() + 1e-9, 30) if len(peaks) else 10
        for c in controllers:
            balanced = np.mean([bool(r["balanced"]) for r in by[c]]) if by[c] else float("nan")
            axes[0].hist(_values(by[c], "peak_tilt_deg"), bins=bins, alpha=0.5,
                         label=f"{c} ({balanced:.0%} balanced)")
        axes[0].set_xlabel("peak tilt [deg]")
        axes[0].set_ylabel("runs")
        axes[0].legend()
        width = 0.8 / max(len(controllers), 1)
        for k, c in enumerate(controllers):
            rho = [abs(_spearman(_values(by[c], a), _values(by[c], "peak_tilt_deg"))) for a in sampled]
            axes[1].barh(np.arange(len(sampled)) + k * width, rho, height=width, label=c)
        axes[1].set_yticks(np.arange(len(sampled)) + width * (len(controllers) - 1) / 2, sampled, fontsize=8)
        axes[1].set_xlabel("|Spearman rank correlation| with the peak tilt")
        axes[1].set_xlim(0, 1)
        axes[1].legend()
    else:
        return None  # a single run or a grid of more than two axes: no plot of its own
    fig.suptitle(f"{path.stem.split('-')[0]}: study {name}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_plots(results: Path) -> list[Path]:
    """Write ``<results without .parquet>-<study>.png`` for every study that has a plot."""
    results = Path(results)
    rows, studies, controllers = read_results(results)
    written = []
    for study in studies:
        mine = [r for r in rows if r["study"] == study["name"]]
        if mine:
            path = _plot_study(mine, study, controllers, results.with_name(f"{results.stem}-{study['name']}.png"))
            if path is not None:
                written.append(path)
    return written
