"""A sweep's report: its figures plotted against its axes, on one HTML page. No ROS here.

For every numeric axis with more than one value, each study figure against it, one line per
combination of the other axes' values (the runs that failed left out); a table of every row
below. Matplotlib's object API on the Agg canvas, as figures.py.
"""

from __future__ import annotations

import html
import math
from collections import defaultdict
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# the figures plotted: column -> axis label
PLOTTED = {
    "mass_error_pct": "identified mass error (%)",
    "com_error_mm": "identified COM error (mm)",
    "moment_error_2_pct": "second principal moment error (%)",
    "grip_error_mm": "grip position error (mm)",
    "force_rms_error_n": "polishing force RMS error (N)",
    "force_peak_n": "polishing force peak (N)",
    "clearance_min_mm": "smallest clearance (mm)",
    "real_time_factor": "real-time factor",
    "parts_per_hour": "parts per hour",
    "tracking_max_deg": "largest tracking error, joints 1-3 (deg)",
    "peak_torque_ratio": "largest |τ|/τ_max",
}
MAX_LINES = 8  # more combinations of the other axes than this: points, no lines


def _number(value) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _numeric_axes(axes: list[str], rows: list[dict]) -> list[str]:
    out = []
    for axis in axes:
        values = {row.get(axis) for row in rows}
        if len(values) > 1 and all(_number(v) is not None for v in values):
            out.append(axis)
    return out


def plot_against(axis: str, figure: str, axes: list[str], rows: list[dict], path: Path) -> bool:
    """`figure` against `axis`, a line per combination of the other axes; False if no row has it."""
    others = [a for a in axes if a != axis]
    groups: dict[tuple, list[tuple[float, float]]] = defaultdict(list)
    for row in rows:
        x, y = _number(row.get(axis)), _number(row.get(figure))
        if row.get("state") == "succeeded" and x is not None and y is not None:
            groups[tuple(row.get(a) for a in others)].append((x, y))
    if not groups:
        return False
    fig = Figure(figsize=(6.4, 4.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    lines = len(groups) <= MAX_LINES
    for key, points in sorted(groups.items(), key=lambda item: str(item[0])):
        points.sort()
        label = ", ".join(f"{a}={v}" for a, v in zip(others, key, strict=True)) or None
        ax.plot(*zip(*points, strict=True), marker="o", linestyle="-" if lines else "none",
                label=label if lines else None, markersize=4)
    ax.set_xlabel(axis)
    ax.set_ylabel(PLOTTED[figure])
    if axis.endswith("resolution_deg") or axis.endswith("mass"):
        values = sorted({x for points in groups.values() for x, _ in points})
        if values[0] > 0 and values[-1] / values[0] >= 20:
            ax.set_xscale("log")
    ax.grid(True, alpha=0.3)
    if lines and any(key for key in groups):
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    return True


def write_study(out: Path, axes: list[str], rows: list[dict]) -> Path:
    """DIR/report.html and DIR/plots/<figure>-vs-<axis>.png."""
    plots_dir = out / "plots"
    plots_dir.mkdir(exist_ok=True)
    sections = []
    for axis in _numeric_axes(axes, rows):
        images = []
        for figure in PLOTTED:
            name = f"{figure}-vs-{axis}.png"
            if plot_against(axis, figure, axes, rows, plots_dir / name):
                images.append(f'<img src="plots/{html.escape(name)}" alt="{html.escape(PLOTTED[figure])}">')
        if images:
            sections.append(f"<h2>Against {html.escape(axis)}</h2>\n" + "\n".join(images))
    done = sum(row.get("state") == "succeeded" for row in rows)
    columns = list(rows[0]) if rows else []
    table = ["<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in columns) + "</tr>"]
    for row in rows:
        table.append("<tr>" + "".join(f"<td>{html.escape(str(row.get(c, '')))}</td>" for c in columns) + "</tr>")
    table.append("</table>")
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>IRB 1200 study: {html.escape(out.name)}</title>
<style>body{{font-family:sans-serif;margin:1.5em}} img{{max-width:48%;margin:0.3em}}
table{{border-collapse:collapse;font-size:0.75em}} td,th{{border:1px solid #ccc;padding:2px 4px}}</style>
</head><body>
<h1>IRB 1200 study: {html.escape(out.name)}</h1>
<p>{len(rows)} runs, {done} succeeded, {len(rows) - done} failed. Axes: {html.escape(", ".join(axes))}.
Every row: results.csv.</p>
{"".join(sections)}
<h2>Runs</h2>
{"".join(table)}
</body></html>
"""
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
