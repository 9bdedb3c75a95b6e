"""``ip3d plot-log --html``: a run (a bridge log or a simulation's CSV) as one self-contained
HTML file with a zoomable plot of every signal, for sharing a run.

The file holds the data, the page's script and the vendored uPlot (its license inside):
it opens in a browser without a network and without ip3d. Drag across a plot to zoom the
time axis of all of them, double-click to zoom out.
"""
from __future__ import annotations

import html
import json
import math

import numpy as np

__all__ = ["write_html", "MAX_POINTS"]

MAX_POINTS = 100_000  # samples a signal keeps whole; a longer run keeps each bucket's minimum and maximum


def _thinned(table_columns: dict) -> tuple[dict, int]:
    """The columns as they are, or (longer than :data:`MAX_POINTS`) each bucket of ``k``
    samples as its minimum and maximum (two points, at the bucket's first and last time),
    so that no peak disappears; returns the columns and ``k`` (1: whole)."""
    n = len(table_columns["time"])
    if n <= MAX_POINTS:
        return table_columns, 1
    k = math.ceil(2 * n / MAX_POINTS)
    buckets = n // k
    out = {}
    t = table_columns["time"][:buckets * k].reshape(buckets, k)
    out["time"] = np.stack([t[:, 0], t[:, -1]], axis=1).ravel()
    for name, values in table_columns.items():
        if name == "time":
            continue
        v = values[:buckets * k].reshape(buckets, k)
        with np.errstate(invalid="ignore"), _quiet():
            out[name] = np.stack([np.nanmin(v, axis=1), np.nanmax(v, axis=1)], axis=1).ravel()
    return out, k


class _quiet:
    """Silences numpy's warning for an all-NaN bucket (its min and max are NaN, drawn as a gap)."""

    def __enter__(self):
        import warnings

        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._catch.__exit__(*exc)


def _json_column(values: np.ndarray) -> list:
    return [v if math.isfinite(v) else None for v in np.asarray(values, dtype=float).tolist()]


def _script_safe(text: str) -> str:
    """Text that cannot end the <script> element it is put in."""
    return text.replace("</", "<\\/")


def write_html(columns: dict, units: dict, path, title: str) -> int:
    """Write the HTML file ``path`` (whole or not at all, :func:`ip3d.cosim.files.atomic_write`)
    with one plot per column of ``columns`` (name -> array, ``time`` [s] first) in its unit
    of ``units``; returns the thinning factor (1: every sample is in the file)."""
    from ip3d.cosim.files import atomic_write

    from ip3d.hardware_io.view.server import resource

    shown, k = _thinned(columns)
    signals = [name for name in shown if name != "time"]
    data = {"title": title, "time": _json_column(shown["time"]),
            "signals": [{"name": n, "unit": units.get(n, ""), "values": _json_column(shown[n])} for n in signals]}
    note = ("every sample" if k == 1 else
            f"{len(columns['time'])} samples, shown as the minimum and maximum of every {k} (a long run)")
    page = PAGE.format(title=html.escape(title), note=html.escape(note),
                       uplot_css=resource("vendor/uplot/dist/uPlot.min.css").decode(),
                       uplot_license=html.escape(resource("vendor/uplot/LICENSE").decode()).replace("--", "- -"),
                       uplot_js=_script_safe(resource("vendor/uplot/dist/uPlot.iife.min.js").decode()),
                       data=_script_safe(json.dumps(data, allow_nan=False)),
                       script=_script_safe(resource("page/report.js").decode()))
    with atomic_write(path, "HTML plot") as partial:
        partial.write_text(page, encoding="utf-8")
    return k


PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<!-- uPlot, https://github.com/leeoniya/uPlot, under its license:
{uplot_license}
-->
<style>{uplot_css}</style>
<style>
body {{ font-family: sans-serif; margin: 0.5em 1em; }}
h1 {{ font-size: 1.2em; }}
p {{ font-size: 0.85em; color: #555; }}
</style>
</head>
<body>
<h1>{title}</h1>
<p>{note}; drag across a plot to zoom the time of all, double-click to zoom out. Made by ip3d plot-log --html.</p>
<div id="plots"></div>
<script>{uplot_js}</script>
<script>const RUN = {data};</script>
<script>{script}</script>
</body>
</html>
"""
