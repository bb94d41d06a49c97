"""The report's figures (PNG, and the GIF of `animation`) from a mission run: what each draws
from the run is in `context`, the cell and the arm are drawn by `cell`. No ROS here.

Matplotlib's object API on the Agg canvas (no pyplot, no global backend switch), so this
module is safe to import anywhere and its figures to draw from any thread; `drawing` saves
them in processes forked from the one that calls it (one call at a time).

Each figure is a function `f(ctx: PlotContext) -> list[Plot]` listed in FIGURES;
`drawing.write_plots` runs them and saves what they return, the files in FIGURES' order. A figure
that has nothing to show for a run (no payload estimate, no segment of its task) returns no
plot. Adding a figure means writing one more such function and appending it to FIGURES (and
to OF_METRICS if it reads `ctx.metrics`: the others are drawn while the metrics are
computed). A Plot draws its figure only when saved, in whichever process saves it.

The figures have a fixed layout (margins in inches), not a layout engine: that measures every
text of a figure before it is drawn, which costs as much as drawing it. Lines of more samples
than pixels are drawn through the extremes of each half pixel column only (`decimated`): the
same picture.

Every PNG carries its title, caption and task in its own metadata (the PNG text chunks
"Title", "Description" and "Task"), so `page` captions and places any figure in the directory
without knowing it; `labels.figure_text()` reads them back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from irb1200_description.load import COM_KEYS, INERTIA_KEYS
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LightSource
from matplotlib.figure import Figure
from matplotlib.image import imsave
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .animation import write_animation
from .cell import (
    Cell,
    axes_3d,
    draw_alike_panels,
    draw_arm_3d,
    draw_cell_2d,
    draw_cell_3d,
    draw_solid_3d,
    has_view,
    setup_3d,
    view_solids,
)
from .context import IDLE_COLOUR, PlotContext, TaskRun, key_poses, task_label, task_pieces
from .labels import ANIMATION
from .metrics import last_estimate, payload_estimate, polish_series

if TYPE_CHECKING:  # run imports ROS message code; the figures only need its data classes' shape
    from .run import Run

JOINTS = (2, 3, 5)  # the joints the report's Fig. 6/10/13 compare (1-based)
DPI = 110
PNG_COMPRESSION = 1  # zlib's fastest: a little larger files, a fraction of the encoding time


LAW_NAMES = {"torque": "computed-torque", "rate": "joint rate", "angle": "joint angle",
             "hybrid": "hybrid position/force"}


# -- data ------------------------------------------------------------------------------
@dataclass
class Plot:
    """One figure to save: file name (in the output directory), title and caption, the task
    whose section of the page shows it ("": the whole mission's), and what draws it, when it
    is saved (in whichever process saves it)."""

    name: str
    title: str
    caption: str
    draw: Callable[[], Figure] | None = None  # a PNG's figure; None when `write` saves the file itself (the GIF)
    write: Callable[[Path], None] | None = None
    task: str = ""
    drawn: bool = False  # `draw` leaves the picture on the figure's canvas (`draw_alike_panels`): saved as it is

    @cached_property
    def figure(self) -> Figure | None:
        return self.draw() if self.draw is not None else None


def _fmt(x: float) -> str:
    return f"{x:.3g}" if abs(x) >= 1e-4 else "0"


def _degrees_text(q: np.ndarray) -> str:
    return ", ".join(f"{v:.0f}" for v in np.round(np.degrees(q)) + 0.0)  # + 0.0: no "-0"


def frame(fig: Figure, left: float, right: float, bottom: float, top: float, wgap: float = 0.0, hgap: float = 0.0,
          nrows: int = 1, ncols: int = 1) -> dict:
    """gridspec keywords leaving these margins around the axes and gaps between them (inches)."""
    width, height = fig.get_size_inches()
    axes_width = (width - left - right - (ncols - 1) * wgap) / ncols
    axes_height = (height - bottom - top - (nrows - 1) * hgap) / nrows
    return {"left": left / width, "right": 1.0 - right / width, "bottom": bottom / height, "top": 1.0 - top / height,
            "wspace": wgap / axes_width, "hspace": hgap / axes_height}


def pixel_columns(ax) -> int:
    """The axes' width in pixels."""
    return max(1, math.ceil(ax.get_position().width * ax.get_figure().get_figwidth() * DPI))


def decimated(x: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples of a line over increasing x that show, in `columns` columns across x's span
    (as narrow as a pixel or narrower): each column's first, lowest, highest and last, in order.
    Drawn through them, the line covers the pixels it covers drawn through every sample."""
    x, y = np.asarray(x), np.asarray(y)
    if len(x) <= 4 * columns or x[-1] <= x[0]:
        return x, y
    column = np.minimum(((x - x[0]) * (columns / (x[-1] - x[0]))).astype(int), columns - 1)
    starts = np.flatnonzero(np.r_[True, np.diff(column) != 0])
    ends = np.r_[starts[1:], len(x)] - 1
    by_value = np.lexsort((y, column))  # each column's samples, lowest first
    keep = np.unique(np.concatenate([starts, ends, by_value[starts], by_value[ends]]))
    return x[keep], y[keep]


def plot_line(ax, x, y, *args, **kw):
    """ax.plot of a line over increasing x, decimated to half pixel columns of the axes (its
    limits may still change, so the columns do not fall on the pixels' edges)."""
    return ax.plot(*decimated(x, y, 2 * pixel_columns(ax)), *args, **kw)


# -- figures -----------------------------------------------------------------------------
def fig_tracking(ctx: PlotContext) -> list[Plot]:
    """Per task: reference (dashed) vs actual (solid) joints 2, 3, 5, and the tracking error."""
    run = ctx.run
    plots = []
    for number, task in enumerate(ctx.tasks, start=1):
        several = len(task.segments) > 1
        laws = ", ".join(LAW_NAMES.get(law, law) for law in task.laws) or "unknown law"
        parts = " + ".join(s.label.split("/", 1)[-1] for s in task.segments) if several else ""
        title = f"{task.title}{f' ({parts})' if parts else ''}: reference vs actual joints 2, 3, 5 — {laws} control"
        caption = (
            f"{task.title}, sim time {task.start * run.dt:.3f}–{task.end * run.dt:.3f} s ({laws} control). Top: "
            f"reference (dashed) and actual (solid) angles of joints 2, 3 and 5 (deg); bottom: tracking error, "
            f"actual − reference (deg)." + (" Dotted lines separate the task's segments." if several else "")
        )
        plots.append(Plot(f"{number:02d}_tracking_{task.name}.png", title, caption,
                          lambda task=task, title=title: _draw_tracking(run, task, title), task=task.name))
    return plots


# per process and layout (whether the task has several segments): the tracking figure, drawn
# again for each task, its axes emptied of the last task's artists (its axes, ticks and
# canvas are the costly part to make; the same picture as a new figure's)
_tracking_figures: dict[bool, tuple[Figure, np.ndarray]] = {}


def _tracking_figure(several: bool) -> tuple[Figure, np.ndarray]:
    if several in _tracking_figures:
        fig, axes = _tracking_figures[several]
        for legend in list(fig.legends):
            legend.remove()
        for ax in axes.flat:
            for artist in [*ax.lines, *ax.texts]:
                artist.remove()
            ax.relim()
            ax.set_autoscaley_on(True)
            ax.set_title("")
        return fig, axes
    fig = Figure(figsize=(13, 7.0), dpi=DPI)
    axes = fig.subplots(2, len(JOINTS), sharex=True, gridspec_kw=frame(
        fig, 0.85, 0.12, 0.95, 0.85 if several else 0.7, wgap=1.05, hgap=0.42, nrows=2, ncols=len(JOINTS)))
    _tracking_figures[several] = fig, axes
    return fig, axes


def _draw_tracking(run: Run, task: TaskRun, title: str) -> Figure:
    several = len(task.segments) > 1
    fig, axes = _tracking_figure(several)
    ticks, q = run.states_between(task.start, task.end)
    t = ticks * run.dt
    for col, j in enumerate(JOINTS):
        ax, ax_e = axes[0, col], axes[1, col]
        plot_line(ax, t, np.degrees(q[:, j - 1]), color="tab:blue", lw=2.4, label="actual")
        errors = []
        for k, seg in enumerate(task.segments):
            ts = (seg.start + np.arange(len(seg.q))) * run.dt
            plot_line(ax, ts, np.degrees(seg.q[:, j - 1]), "--", color="black", lw=1.2,
                      label="reference" if k == 0 else None)
            st, sq = run.states_between(seg.start, seg.end)
            err = np.degrees(sq[:, j - 1] - seg.q[st - seg.start, j - 1])
            plot_line(ax_e, st * run.dt, err, color="tab:red", lw=1.0,
                      label="tracking error (actual − reference)" if k == 0 else None)
            errors.append((st * run.dt, err))
        t_err = np.concatenate([e[0] for e in errors]) if errors else np.zeros(0)
        err = np.concatenate([e[1] for e in errors]) if errors else np.zeros(0)
        ax_e.axhline(0.0, color="0.5", lw=0.6)
        if len(err):
            worst = int(np.abs(err).argmax())
            if abs(err[worst]) >= 1e-4:  # marked (a one-sample spike would hide at a segment's edge)
                ax_e.plot(t_err[worst], err[worst], "o", ms=6, mfc="none", mec="black", mew=1.2,
                          label="largest |error|")
            ax_e.set_title(f"tracking error: max |e| = {_fmt(abs(err[worst]))}°, "
                           f"RMS = {_fmt(np.sqrt((err**2).mean()))}°", fontsize=9)
            span = max(abs(float(err[worst])), 1e-3)
            ax_e.set_ylim(-1.35 * span, 1.35 * span)
        for a in (ax, ax_e):
            a.grid(True, alpha=0.3)
            for seg in task.segments[1:]:
                a.axvline(seg.start * run.dt, color="0.4", ls=":", lw=1.0)
        if several:
            for seg in task.segments:
                mid = 0.5 * (seg.start + seg.end) * run.dt
                ax.text(mid, 1.01, seg.label.split("/", 1)[-1], transform=ax.get_xaxis_transform(),
                        ha="center", va="bottom", fontsize=8, color="0.3")
        ax.set_title(f"joint {j}", pad=16 if several else 6)
        ax.set_ylabel(f"θ{j} (deg)")
        ax_e.set_ylabel(f"error θ{j} (deg)")
        ax_e.set_xlabel("sim time (s)")
        margin = 0.01 * (task.end - task.start) * run.dt
        ax.set_xlim(task.start * run.dt - margin, task.end * run.dt + margin)
    handles = {}
    for a in axes.flat:
        for h, label in zip(*a.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, h)
    fig.legend(handles=list(handles.values()), loc="lower center", ncol=4, fontsize=9)
    fig.suptitle(title, fontsize=12)
    return fig


def fig_polish(ctx: PlotContext) -> list[Plot]:
    """Normal contact force and arc angle along the polishing sweep."""
    if ctx.segment("polish/sweep") is None:  # what polish_series follows
        return []
    target = ctx.params.tasks.polish.force
    title = "Polishing: normal force and arc angle"

    def draw() -> Figure:
        series = polish_series(ctx.run)
        t, f, angle = series["t"], series["force"], series["angle_deg"]
        fig = Figure(figsize=(10, 6.4), dpi=DPI)
        ax_f, ax_a = fig.subplots(2, 1, sharex=True, gridspec_kw=frame(fig, 0.8, 0.15, 0.6, 0.45, hgap=0.15, nrows=2))
        plot_line(ax_f, t, f, color="tab:red", lw=1.2, label="normal contact force (F/T sensor)")
        ax_f.axhline(target, color="0.3", ls="--", lw=1, label=f"target {target:.1f} N")
        pm = ctx.metrics.get("polish", {})
        if pm.get("contact"):
            t0 = pm["first_contact_s"]
            ax_f.axvspan(t0 + 0.3, t[-1] - series["ramp"], color="tab:green", alpha=0.08,
                         label=f"judged window: RMS error {pm['force_rms_error_n']:.3f} N, "
                               f"min {pm['force_min_n']:.2f} N, peak {pm['force_peak_n']:.2f} N")
            ax_f.axvline(t0, color="tab:green", lw=1, ls=":", label=f"first contact at {t0:.3f} s")
        ax_f.set_ylabel("normal force (N)")
        ax_f.set_ylim(-0.3, max(1.25 * target, float(f.max()) * 1.1))
        ax_f.grid(True, alpha=0.3)
        ax_f.legend(loc="lower center", fontsize=8)
        plot_line(ax_a, t, angle, color="tab:blue", lw=1.5, label="workpiece centre angle around the pulley axis")
        for a in (-45.0, 45.0):
            ax_a.axhline(a, color="0.3", ls="--", lw=1)
        ax_a.set_ylabel("arc angle (deg)")
        ax_a.set_xlabel("time since the sweep started (s)")
        ax_a.set_ylim(-55, 55)
        ax_a.grid(True, alpha=0.3)
        ax_a.legend(loc="upper right", fontsize=8)
        fig.suptitle(title, fontsize=12)
        return fig

    caption = (
        "Hybrid position/force control on the sanding-belt pulley: the workpiece approaches, touches, the force "
        f"ramps to {target:.0f} N and holds while the workpiece centre slides from 0 to -45 deg, to +45 deg and "
        "back, then ramps down. Force from the recorded F/T readings along the contact normal."
    )
    return [Plot("06_polish_force.png", title, caption, draw, task="polish")]


def estimating_task(ctx: PlotContext) -> str:
    """The task whose status carried the load's estimate (its section shows the load's figures)."""
    found = last_estimate(ctx.run.statuses)
    return found["task"] if found else ""


def fig_payload(ctx: PlotContext) -> list[Plot]:
    """The identified payload mass with its 2σ interval (and the true mass when given)."""
    est = payload_estimate(ctx.run.statuses)
    if est is None:
        return []
    m, s = est
    s2 = 2.0 * s if math.isfinite(s) else 0.0
    true_mass = ctx.true_mass
    if true_mass is not None:
        note = f"true mass (given): {true_mass:.4f} kg"
    else:
        note = "the true mass is not recorded in the bag"
    title = "Payload identification: estimated workpiece mass"

    def draw() -> Figure:
        fig = Figure(figsize=(10, 4.8), dpi=DPI)
        ax_abs, ax_zoom = fig.subplots(1, 2, width_ratios=(1, 1.4),
                                       gridspec_kw=frame(fig, 0.85, 0.15, 0.45, 0.75, wgap=0.95, ncols=2))
        names, values, colours = ["estimate ± 2σ"], [m], ["tab:purple"]
        if true_mass is not None:
            names.append("true (given)")
            values.append(true_mass)
            colours.append("tab:green")
        x = np.arange(len(values))
        ax_abs.bar(x, values, color=colours, alpha=0.8, width=0.55)
        ax_abs.errorbar([0], [m], yerr=[s2], fmt="none", ecolor="black", capsize=10, lw=1.5)
        top = max([*values, m + s2])
        for i, v in enumerate(values):
            ax_abs.text(i, 0.5 * v, f"{v:.4f} kg", ha="center", va="center", fontsize=10, color="white",
                        fontweight="bold")
        ax_abs.set_xticks(x, names)
        ax_abs.set_xlim(-0.7, len(values) - 0.3)
        ax_abs.set_ylim(0.0, 1.15 * top if top > 0 else 1.0)
        ax_abs.set_ylabel("payload mass (kg)")
        ax_abs.set_title("from 0 kg")
        ax_abs.grid(True, axis="y", alpha=0.3)

        ax_zoom.errorbar([0], [m], yerr=[s2], fmt="o", color="tab:purple", ecolor="tab:purple", capsize=12, ms=8,
                         lw=2, label=f"estimate ± 2σ: {m:.4f} ± {s2:.4f} kg")
        if math.isfinite(s):
            ax_zoom.errorbar([0], [m], yerr=[s], fmt="none", ecolor="black", capsize=6, lw=1,
                             label=f"± 1σ (standard error {s:.4f} kg)")
        half = max(2.5 * s2, 1e-3 * max(abs(m), 1.0))
        if true_mass is not None:
            ax_zoom.axhline(true_mass, color="tab:green", lw=1.5, ls="--", label=f"true mass {true_mass:.4f} kg")
            half = max(half, 1.4 * abs(true_mass - m))
        else:
            ax_zoom.text(0.5, 0.04, note, transform=ax_zoom.transAxes, ha="center", fontsize=9, style="italic",
                         color="0.35")
        ax_zoom.set_ylim(m - half, m + half)
        ax_zoom.set_xlim(-1, 1)
        ax_zoom.set_xticks([])
        ax_zoom.ticklabel_format(axis="y", useOffset=False)
        ax_zoom.set_ylabel("payload mass (kg)")
        ax_zoom.set_title("zoomed in on the estimate")
        ax_zoom.grid(True, axis="y", alpha=0.3)
        ax_zoom.legend(loc="upper right", fontsize=8)
        fig.suptitle(title, fontsize=12)
        return fig

    caption = (
        f"Workpiece mass identified from the encoder angles of the excitation motion: {m:.4f} kg ± {s2:.4f} kg "
        f"(2σ; standard error {s:.4f} kg). Left: to scale from 0 kg; right: zoomed in. {note[0].upper()}{note[1:]}."
    )
    return [Plot("10_payload_estimate.png", title, caption, draw, task=estimating_task(ctx))]


def fig_load(ctx: PlotContext) -> list[Plot]:
    """The identified load data (mass, COM, inertia) with 2-sigma bars, beside the truth when given."""
    load = ctx.metrics.get("load")
    if not load:
        return []
    found, truth = load["identified"], load.get("truth")
    title = "Load identification: mass, centre of mass and inertia"

    def draw() -> Figure:
        groups = [
            ("mass (kg)", ["mass"], 1.0),
            ("COM in tool0 (mm)", list(COM_KEYS), 1000.0),
            ("inertia about the COM (g m²)", list(INERTIA_KEYS), 1000.0),
        ]
        fig = Figure(figsize=(13, 4.6), dpi=DPI)
        axes = fig.subplots(1, 3, width_ratios=(1, 2.2, 4),
                            gridspec_kw=frame(fig, 0.75, 0.15, 0.45, 0.45, wgap=0.85, ncols=3))
        for ax, (label, keys, scale) in zip(axes, groups, strict=True):
            x = np.arange(len(keys))
            values = np.array([found[k] for k in keys]) * scale
            sigma2 = 2.0 * np.array([found.get(k + "_std", 0.0) for k in keys]) * scale
            ax.bar(x - 0.2, values, width=0.4, color="tab:purple", alpha=0.85, label="identified ± 2σ")
            ax.errorbar(x - 0.2, values, yerr=sigma2, fmt="none", ecolor="black", capsize=5, lw=1.2)
            if truth:
                ax.bar(x + 0.2, np.array([truth[k] for k in keys]) * scale, width=0.4, color="tab:green",
                       alpha=0.85, label="true (given to the plant only)")
            ax.set_xticks(x, keys)
            ax.set_ylabel(label)
            ax.axhline(0.0, color="0.3", lw=0.8)
            ax.grid(True, axis="y", alpha=0.3)
        axes[0].legend(loc="lower center", fontsize=8)
        fig.suptitle(title, fontsize=12)
        return fig

    if truth:
        com = ", ".join(f"{e:+.3f}" for e in load["com_error_mm"])
        moments = ", ".join(f"{e:+.1f}" for e in load["moment_error_pct"])
        against = (f" Against the truth: mass {load['mass_error_pct']:+.3f} %, COM ({com}) mm, principal moments "
                   f"({moments}) %.")
    else:
        against = " The true load is not recorded in the bag."
    caption = (
        "All ten inertial parameters of the gripped workpiece, identified from the 0.1° encoder angles and the "
        "applied torques of the identification motion (all six joints under computed torque, two joint-6 "
        f"configurations; regressor condition number {load.get('condition')}), in tool0: COM, and inertia about "
        f"the COM in tool0 axes.{against}"
    )
    return [Plot("10_load_identification.png", title, caption, draw, task=estimating_task(ctx))]


def fig_tool_path(ctx: PlotContext) -> list[Plot]:
    """Tool (DH frame 6) path in the cell, coloured by task: 3-D, top and side views."""
    if len(ctx.run.ticks) == 0:
        return []
    title = "Tool path in the cell (forward kinematics of the actual joints)"

    def draw() -> Figure:
        cell = Cell.from_params(ctx.params)
        xyz = ctx.tool
        lo, hi = cell.bounds(xyz, np.zeros((1, 3)))
        fig = Figure(figsize=(14, 7.5), dpi=DPI)
        grid = fig.add_gridspec(2, 2, width_ratios=(1.3, 1), **frame(fig, 0.1, 0.2, 1.15, 0.5, wgap=0.6, hgap=0.8,
                                                                       nrows=2, ncols=2))
        ax3 = axes_3d(fig, grid[:, 0])
        ax_top, ax_side = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
        handles = draw_cell_3d(ax3, cell)
        for ax, dims in ((ax_top, (0, 1)), (ax_side, (0, 2))):
            draw_cell_2d(ax, cell, dims)
        seen = set()
        for name, sel in task_pieces(ctx):
            colour = ctx.colours.get(name, IDLE_COLOUR)
            (line,) = ax3.plot(*xyz[sel].T, color=colour, lw=2.2, label=task_label(name), zorder=4)
            for ax, dims in ((ax_top, (0, 1)), (ax_side, (0, 2))):
                ax.plot(xyz[sel, dims[0]], xyz[sel, dims[1]], color=colour, lw=2.0, zorder=4)
            if name not in seen:
                seen.add(name)
                handles.append(line)
        start = {"marker": "o", "ms": 12, "mfc": "none", "mec": "black", "mew": 2, "ls": "none", "zorder": 6}
        end = {"marker": "x", "ms": 9, "color": "black", "mew": 2.5, "ls": "none", "zorder": 7}
        for ax, dims in ((ax3, (0, 1, 2)), (ax_top, (0, 1)), (ax_side, (0, 2))):
            ax.plot(*xyz[0, list(dims)][:, None], **start)
            ax.plot(*xyz[-1, list(dims)][:, None], **end)
        handles += [Line2D([], [], label="start", **start), Line2D([], [], label="end", **end)]
        setup_3d(ax3, lo, hi, zoom=1.1)
        ax3.set_title("3-D view")
        for ax, dims, name in ((ax_top, (0, 1), "top view (x–y)"), (ax_side, (0, 2), "side view (x–z)")):
            ax.set_aspect("equal")
            ax.set_xlim(lo[dims[0]] - 0.04, hi[dims[0]] + 0.04)
            ax.set_ylim((lo[dims[1]] - 0.04) if dims[1] != 2 else 0.0, hi[dims[1]] + 0.04)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("yz"[dims[1] - 1] + " (m)")
            ax.set_title(name)
            ax.grid(True, alpha=0.3)
        fig.legend(handles=handles, loc="lower center", ncol=min(6, len(handles)), fontsize=9)
        fig.suptitle(title, fontsize=12)
        return fig

    caption = (
        "Path of the tool frame (DH frame 6) computed by forward kinematics from the recorded joint angles, "
        "coloured by task; circle: start, cross: end. The workpiece is drawn where it stands on the desk "
        "before the pick; the red line is the laser beam."
    )
    return [Plot("11_tool_path.png", title, caption, draw)]


def fig_poses(ctx: PlotContext) -> list[Plot]:
    """The arm as a stick figure (DH frame origins) in the cell at the key poses, and all together."""
    poses = key_poses(ctx)
    if not poses:
        return []
    title = "The arm in the cell at the mission's key poses"

    def draw() -> Figure:
        cell = Cell.from_params(ctx.params)
        index = [ctx.index_at(tick) for _, tick in poses]
        lo, hi = cell.bounds(*[ctx.arm(i) for i in index])
        panels = len(poses) + (len(poses) > 1)
        ncol = min(3 if panels <= 6 else 4, panels)
        nrow = math.ceil(panels / ncol)
        fig = Figure(figsize=(4.8 * ncol, 4.9 * nrow + 0.7), dpi=DPI)
        grid = fig.add_gridspec(nrow, ncol, **frame(fig, 0.05, 0.05, 0.75, 0.8, hgap=0.7, nrows=nrow, ncols=ncol))
        handles, panels = [], []  # panels: (axes, whether the workpiece stands on the desk)
        for k, ((name, tick), i) in enumerate(zip(poses, index, strict=True)):
            ax = axes_3d(fig, grid[k // ncol, k % ncol])
            handles = draw_cell_3d(ax, cell, workpiece=not ctx.holding(tick))
            panels.append((ax, not ctx.holding(tick)))
            draw_arm_3d(ax, ctx, i, animated=True)
            setup_3d(ax, lo, hi, zoom=0.92)
            ax.set_title(f"{k + 1}. {name}, t = {tick * ctx.run.dt:.3f} s\nq = [{_degrees_text(ctx.run.q[i])}]°",
                         fontsize=10)
        if len(poses) > 1:
            k = len(poses)
            ax = axes_3d(fig, grid[k // ncol, k % ncol])
            draw_cell_3d(ax, cell)
            panels.append((ax, True))
            shades = [matplotlib_colour(k, len(poses)) for k in range(len(poses))]
            arms = []
            for k, ((name, _), i) in enumerate(zip(poses, index, strict=True)):
                same = next((m for m in range(k) if np.allclose(ctx.run.q[index[m]], ctx.run.q[i], atol=1e-3)), None)
                label = f"{k + 1}. {name}" + (f" (= {same + 1}.)" if same is not None else "")
                draw_arm_3d(ax, ctx, i, colour=shades[k], lw=2.2, workpiece=False, label=label, animated=True)
                arms.append(ax.get_lines()[-1])
            setup_3d(ax, lo, hi, zoom=0.92)
            ax.set_title("all key poses", fontsize=10)
            ax.legend(handles=arms, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
        handles += [
            Line2D([], [], color="0.15", marker="o", mfc="white", lw=3, label="arm (base and DH frame origins)"),
            Line2D([], [], color="tab:orange", lw=1.8, label="tool z axis"),
            Patch(facecolor="tab:green", alpha=0.85, label="workpiece"),
        ]
        handles = [h for h in handles if h.get_label() != cell.workpiece.label]
        fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=9)
        fig.suptitle(title, fontsize=12)
        draw_alike_panels(fig, panels)
        return fig

    caption = (
        "Stick figure of the arm (the base and DH frame origins 1–6 from the recorded joint angles) at "
        + ", ".join(name for name, _ in poses)
        + "; the orange arrow is the tool z axis, the green cylinder the workpiece (on the tool from the grip on)."
        + (" The last panel overlays all of them." if len(poses) > 1 else "")
    )
    return [Plot("12_key_poses.png", title, caption, draw, drawn=True)]


def matplotlib_colour(k: int, n: int) -> tuple:
    from matplotlib import colormaps

    return colormaps["viridis"](0.9 * k / max(n - 1, 1))


LIGHT = LightSource(azdeg=315, altdeg=35)


def fig_view_3d(ctx: PlotContext) -> list[Plot]:
    """The 3-D view a ROS user gets, rendered from the bag's /robot_description, /tf_static,
    /tf and /cell/markers alone (not from the joint angles) at the mission's key poses."""
    poses = key_poses(ctx)
    if not poses or not has_view(ctx.run):
        return []
    title = "The 3-D view from the bag's own frames"

    def draw() -> Figure:
        views = [(name, tick, view_solids(ctx.run, tick)) for name, tick in poses]
        pts = np.vstack([s.vertices for _, _, (solids, _, _) in views for s in solids])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        ncol = min(3, len(views))
        nrow = math.ceil(len(views) / ncol)
        fig = Figure(figsize=(4.8 * ncol, 4.9 * nrow + 0.4), dpi=DPI)
        grid = fig.add_gridspec(nrow, ncol, **frame(fig, 0.05, 0.05, 0.05, 0.8, hgap=0.7, nrows=nrow, ncols=ncol))
        panels = []
        for k, (name, tick, (solids, beams, at)) in enumerate(views):
            ax = axes_3d(fig, grid[k // ncol, k % ncol])
            panels.append((ax, None))  # every panel's bodies are its own: only the box is alike
            for solid in solids:
                draw_solid_3d(ax, solid, shade=True, lightsource=LIGHT, animated=True)  # shaded: a white arm on white
            for beam in beams:
                ax.plot(*beam.T, color="red", lw=2.0, animated=True)
            setup_3d(ax, lo, hi, zoom=0.92)
            ax.set_title(f"{k + 1}. {name}, t = {tick * ctx.run.dt:.3f} s\n(/tf of t = {at * ctx.run.dt:.3f} s)",
                         fontsize=10)
        fig.suptitle(title, fontsize=12)
        draw_alike_panels(fig, panels)
        return fig

    caption = (
        "What RViz or Foxglove shows from this bag: the URDF's visual primitives from /robot_description, "
        "placed by /tf_static and the /tf message at or just before each key pose (50 Hz of sim time and "
        "every stop), and the cell from /cell/markers (the workpiece on the desk, then in tool0)."
    )
    return [Plot("13_view_3d.png", title, caption, draw, drawn=True)]


def fig_animation(ctx: PlotContext) -> list[Plot]:
    """A small GIF of the whole mission (stick figure, workpiece and the tool trace)."""
    if not ctx.animate or len(ctx.run.ticks) < 2:
        return []
    return [Plot(*ANIMATION, write=lambda path: write_animation(ctx, path))]


FIGURES: list[Callable[[PlotContext], list[Plot]]] = [fig_tracking, fig_polish, fig_payload, fig_load, fig_tool_path,
                                                      fig_poses, fig_view_3d, fig_animation]
OF_METRICS = (fig_polish, fig_load)  # what they show is the metrics': drawn once those are computed


def save(plot: Plot, out_dir: Path) -> Path:
    path = out_dir / plot.name
    if plot.figure is not None:
        if not plot.drawn:  # on the figure's Agg canvas if it has one already (a figure drawn again)
            canvas = plot.figure.canvas
            (canvas if isinstance(canvas, FigureCanvasAgg) else FigureCanvasAgg(plot.figure)).draw()
        # what savefig writes of the drawn canvas
        imsave(path, plot.figure.canvas.buffer_rgba(), format="png", origin="upper", dpi=DPI,
               metadata={"Title": plot.title, "Description": plot.caption, "Task": plot.task},
               pil_kwargs={"compress_level": PNG_COMPRESSION})
    elif plot.write is not None:
        plot.write(path)
    return path


def phase_plots(ctx: PlotContext, of_metrics: bool) -> list[tuple[tuple[int, int], Plot]]:
    """The plots of the figures drawn from the run alone, or of those that show the metrics
    (OF_METRICS), each with its place in report order."""
    return [((k, j), plot) for k, make in enumerate(FIGURES) if (make in OF_METRICS) == of_metrics
            for j, plot in enumerate(make(ctx))]
