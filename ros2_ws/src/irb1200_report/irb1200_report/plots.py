"""The report's figures (PNG, and a small GIF) from a mission run. No ROS here.

Matplotlib's object API on the Agg canvas (no pyplot, no global backend switch), so this
module is safe to import anywhere and its figures to draw from any thread; `write_plots`
forks its pool from the process that calls it (one call at a time).

Each figure is a function `f(ctx: PlotContext) -> list[Plot]` listed in FIGURES;
`write_plots` runs them in order and saves what they return. A figure that has nothing to
show for a run (no payload estimate, no segment of its task) returns no plot. Adding a
figure means writing one more such function and appending it to FIGURES. A Plot draws its
figure only when saved, so that `write_plots` saves them in a pool of processes.

The figures have a fixed layout (margins in inches), not a layout engine: that measures every
text of a figure before it is drawn, which costs as much as drawing it. Lines of more samples
than pixels are drawn through the extremes of each half pixel column only (`decimated`): the
same picture.

Every PNG carries its title and caption in its own metadata (the PNG text chunks "Title"
and "Description"), so `page` captions any figure in the directory without knowing
it; `caption()` reads them back.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from irb1200_description import params as params_mod
from irb1200_description.kinematics import Kinematics
from irb1200_description.load import COM_KEYS, INERTIA_KEYS
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LightSource
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .metrics import payload_estimate, polish_series

if TYPE_CHECKING:  # run imports ROS message code; plots only needs its data classes' shape
    from .run import Run, Segment

JOINTS = (2, 3, 5)  # the joints the report's Fig. 6/10/13 compare (1-based)
DPI = 110
WORKERS = 2  # processes saving the figures
PNG_COMPRESSION = 1  # zlib's fastest: a little larger files, a fraction of the encoding time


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
    return [Plot("10_load_identification.png", title, caption, draw)]


GIF_FRAMES = 100
GIF_SECONDS = 8.0  # playing time of the animation

TASK_TITLES = {
    "pick": "Pick",
    "estimate_payload": "Payload identification",
    "identify_load": "Load identification",
    "laser": "Laser rust removal",
    "home": "Home",
    "polish": "Polishing",
}
# task colours stay clear of the cell's (green workpiece, red laser, yellow desk, brown pulley)
TASK_COLOURS = {
    "pick": "tab:blue",
    "estimate_payload": "tab:purple",
    "identify_load": "tab:purple",
    "laser": "tab:orange",
    "home": "tab:cyan",
    "polish": "tab:pink",
}
SPARE_COLOURS = ("tab:olive", "navy", "darkmagenta", "tab:gray", "black")
IDLE_COLOUR = "0.6"
# file, title, caption of the GIF (which has no metadata to carry them)
ANIMATION = (
    "14_mission.gif",
    "Mission animation",
    "The whole mission replayed: the arm as a stick figure, the workpiece, and the tool path so far, coloured by task.",
)
LAW_NAMES = {"torque": "computed-torque", "rate": "joint rate", "angle": "joint angle",
             "hybrid": "hybrid position/force"}


# -- data ------------------------------------------------------------------------------
@dataclass
class Plot:
    """One figure to save: file name (in the output directory), title and caption, and what
    draws it, when it is saved (in whichever process saves it)."""

    name: str
    title: str
    caption: str
    draw: Callable[[], Figure] | None = None  # a PNG's figure; None when `write` saves the file itself (the GIF)
    write: Callable[[Path], None] | None = None

    @cached_property
    def figure(self) -> Figure | None:
        return self.draw() if self.draw is not None else None


@dataclass
class TaskRun:
    """The consecutive reference segments of one task ("laser/approach", "laser/stroke", ...)."""

    name: str
    segments: list[Segment]

    @property
    def start(self) -> int:
        return self.segments[0].start

    @property
    def end(self) -> int:
        return self.segments[-1].end

    @property
    def title(self) -> str:
        return TASK_TITLES.get(self.name, self.name.replace("_", " ").capitalize())

    @property
    def laws(self) -> list[str]:
        return list(dict.fromkeys(s.law for s in self.segments if s.law))


def task_of(label: str) -> str:
    return label.split("/", 1)[0]


def group_tasks(segments: list[Segment]) -> list[TaskRun]:
    """Segments grouped into runs of the same task, in mission order."""
    out: list[TaskRun] = []
    for seg in segments:
        name = task_of(seg.label)
        if out and out[-1].name == name:
            out[-1].segments.append(seg)
        else:
            out.append(TaskRun(name, [seg]))
    return out


@dataclass
class PlotContext:
    run: Run
    metrics: dict
    true_mass: float | None = None
    animate: bool = True
    params: params_mod.Params = field(default_factory=params_mod.load)

    @cached_property
    def kin(self) -> Kinematics:
        return Kinematics(self.params.robot)

    @cached_property
    def tasks(self) -> list[TaskRun]:
        return group_tasks(self.run.segments)

    @cached_property
    def colours(self) -> dict[str, str]:
        out, spare = {}, iter(SPARE_COLOURS * 4)
        for task in self.tasks:
            if task.name not in out:
                out[task.name] = TASK_COLOURS.get(task.name) or next(spare)
        return out

    @cached_property
    def frames(self) -> np.ndarray:
        """(T, 6, 4, 4) world poses of DH frames 1..6 at every joint state."""
        return fkine_all_batch(self.kin, self.run.q)

    @cached_property
    def tool(self) -> np.ndarray:
        """(T, 3) tool position of every joint state."""
        return self.frames[:, -1, :3, 3]

    def arm(self, i: int) -> np.ndarray:
        """(7, 3) stick figure at joint state i: the base and the DH frame origins 1..6."""
        return np.vstack([np.zeros(3), self.frames[i, :, :3, 3]])

    @cached_property
    def task_index(self) -> np.ndarray:
        """Index into `tasks` of the task each joint state belongs to: the last one started
        by then (a hold after a task's last segment is still that task); -1 before the first."""
        starts = np.array([task.start for task in self.tasks], dtype=int)
        return np.searchsorted(starts, self.run.ticks, side="right") - 1

    def index_at(self, tick: int) -> int:
        """Index of the joint state at (or just after) a tick."""
        return int(np.clip(np.searchsorted(self.run.ticks, tick), 0, len(self.run.ticks) - 1))

    def holding(self, tick: int) -> bool:
        return self.run.grip_tick is not None and tick >= self.run.grip_tick

    def segment(self, label: str) -> Segment | None:
        return next((s for s in self.run.segments if s.label == label), None)


# -- cell geometry -----------------------------------------------------------------------
@dataclass
class Solid:
    """A convex body as polygons (3-D) whose projection is the hull of their vertices (2-D)."""

    label: str
    faces: list[np.ndarray]
    colour: str
    alpha: float = 0.45

    @property
    def vertices(self) -> np.ndarray:
        return np.vstack(self.faces)


def cylinder(base, axis, radius: float, length: float, n: int = 28) -> list[np.ndarray]:
    base, axis = np.asarray(base, float), np.asarray(axis, float) / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    ang = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    ring = radius * (np.outer(np.cos(ang), u) + np.outer(np.sin(ang), v))
    bottom, top = base + ring, base + length * axis + ring
    faces = []
    for i in range(n):  # quadrilaterals only (the caps as fans of degenerate ones): mplot3d pads ragged faces
        j = (i + 1) % n
        faces += [np.array([bottom[i], bottom[j], top[j], top[i]]),
                  np.array([base, bottom[i], bottom[j], bottom[j]]),
                  np.array([base + length * axis, top[i], top[j], top[j]])]
    return faces


def solid_faces(kind: str, T: np.ndarray, size) -> list[np.ndarray]:
    """A cylinder (radius, length: along the pose's z, centred) or a box (sizes along the pose's
    axes, centred) at the 4x4 pose T, as polygons."""
    if kind == "cylinder":
        radius, length = size
        return cylinder(T[:3, 3] - 0.5 * length * T[:3, 2], T[:3, 2], radius, length)
    half = 0.5 * np.asarray(size, dtype=float)
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=float) * half
    c = corners @ T[:3, :3].T + T[:3, 3]
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [c[list(q)] for q in quads]


def workpiece_on_tool(T: np.ndarray, payload: params_mod.PayloadParams) -> list[np.ndarray]:
    """The gripped workpiece: its axis on tool z, from the tool origin out to its height."""
    return cylinder(T[:3, 3], T[:3, 2], 0.5 * payload.diameter, payload.height)


@dataclass
class Cell:
    solids: list[Solid]
    beam: np.ndarray  # (2, 3) laser beam start/end
    workpiece: Solid  # upright on the desk, where the mission finds it

    @classmethod
    def from_params(cls, p: params_mod.Params) -> Cell:
        """The collision scene's cell objects (irb1200_description.scene.cell_objects) and the
        robot base from the arm's geometry: what the planner checks is what is drawn."""
        from irb1200_description.scene import cell_objects

        looks = {"desk": ("desk", "gold", 0.35), "pulley": ("pulley (sanding belt)", "sienna", 0.45),
                 "belt": ("belt", "peru", 0.35), "laser": ("laser", "crimson", 0.8)}
        solids = []
        for name, T, kind, size in cell_objects(p):
            label, colour, alpha = looks.get(name, (name, "0.5", 0.4))
            solids.append(Solid(label, solid_faces(kind, T, size), colour, alpha))
        for prim in p.robot.geometry.get("base_link", ()):
            solids.append(Solid("robot base", solid_faces(prim.kind, prim.pose, prim.size), "0.45", 0.5))
        laser = p.cell.laser.position
        beam_dir = p.cell.laser.direction
        beam_dir = beam_dir / np.linalg.norm(beam_dir)
        workpiece = Solid(
            "workpiece (on the desk)",
            cylinder(p.cell.workpiece_base, [0, 0, 1], 0.5 * p.payload.diameter, p.payload.height),
            "tab:green",
            0.8,
        )
        return cls(solids, np.array([laser, laser + 0.25 * beam_dir]), workpiece)

    def bounds(self, *points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = np.vstack([s.vertices for s in self.solids] + [self.workpiece.vertices, self.beam, *points])
        return pts.min(axis=0), pts.max(axis=0)


def hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise."""
    pts = sorted(set(map(tuple, np.round(points, 9))))
    if len(pts) < 3:
        return np.array(pts)

    def turn(o, a, b) -> float:  # z of (a - o) x (b - o): > 0 for a left turn
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out: list = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(reversed(pts)))


def draw_solid_3d(ax, solid: Solid, faces: list[np.ndarray] | None = None, **kw):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    coll = Poly3DCollection(faces if faces is not None else solid.faces, facecolors=solid.colour, alpha=solid.alpha,
                            edgecolor="none", **kw)
    ax.add_collection3d(coll, autolim=False)  # the limits are set from the cell and the data
    return coll


def draw_cell_3d(ax, cell: Cell, workpiece: bool = True) -> list:
    """The cell's bodies and beam (under everything drawn later); returns legend handles."""
    handles = []
    for solid in cell.solids + ([cell.workpiece] if workpiece else []):
        draw_solid_3d(ax, solid, zorder=1)
        handles.append(Patch(facecolor=solid.colour, alpha=min(1.0, solid.alpha + 0.2), label=solid.label))
    (beam,) = ax.plot(*cell.beam.T, color="red", lw=2.0, label="laser beam", zorder=2)
    handles.append(beam)
    return handles


def draw_cell_2d(ax, cell: Cell, dims: tuple[int, int], workpiece: bool = True) -> None:
    for solid in cell.solids + ([cell.workpiece] if workpiece else []):
        ax.fill(*hull(solid.vertices[:, list(dims)]).T, color=solid.colour, alpha=solid.alpha, lw=0, zorder=1)
    ax.plot(*cell.beam[:, list(dims)].T, color="red", lw=2.0, zorder=2)


def axes_3d(fig: Figure, *args, **kw):
    """A 3-D axes that draws its artists in the order added (the cell first, paths on top)
    instead of mplot3d's depth sort, which hides lines behind the translucent bodies."""
    return fig.add_subplot(*args, projection="3d", computed_zorder=False, **kw)


def setup_3d(ax, lo: np.ndarray, hi: np.ndarray, elev: float = 24.0, azim: float = -60.0,
             zoom: float = 1.0) -> None:
    pad = 0.03
    lo, hi = lo - pad, hi + pad
    lo[2] = 0.0
    for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi, strict=True):
        setter(a, b)
    ax.set_box_aspect(hi - lo, zoom=zoom)  # equal scale on the three axes
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)", labelpad=2)
    ax.set_ylabel("y (m)", labelpad=2)
    ax.set_zlabel("z (m)", labelpad=2)
    ax.tick_params(labelsize=7, pad=0)


def fkine_all_batch(kin: Kinematics, q: np.ndarray) -> np.ndarray:
    """Kinematics.fkine_all for many joint vectors at once: (N, 6) -> (N, 6, 4, 4)."""
    q = np.asarray(q, dtype=float).reshape(-1, 6)
    T = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    out = np.empty((len(q), 6, 4, 4))
    for i, X in enumerate(kin.fixed):
        c, s = np.cos(q[:, i])[:, None], np.sin(q[:, i])[:, None]
        G = np.broadcast_to(X, (len(q), 4, 4)).copy()  # Rot_z(theta) X, by rows
        G[:, 0] = c * X[0] - s * X[1]
        G[:, 1] = s * X[0] + c * X[1]
        T = T @ G
        out[:, i] = T
    return out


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
                          lambda task=task, title=title: _draw_tracking(run, task, title)))
    return plots


def _draw_tracking(run: Run, task: TaskRun, title: str) -> Figure:
    fig = Figure(figsize=(13, 7.0), dpi=DPI)
    several = len(task.segments) > 1
    axes = fig.subplots(2, len(JOINTS), sharex=True, gridspec_kw=frame(
        fig, 0.85, 0.12, 0.95, 0.85 if several else 0.7, wgap=1.05, hgap=0.42, nrows=2, ncols=len(JOINTS)))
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
    return [Plot("10_payload_estimate.png", title, caption, draw)]


def _task_pieces(ctx: PlotContext) -> list[tuple[str, np.ndarray]]:
    """Contiguous runs of joint states of one task: (task name, or '' before the first; indices)."""
    idx = ctx.task_index
    if len(idx) == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx)) + 1
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(idx)], strict=True):
        name = ctx.tasks[idx[a]].name if idx[a] >= 0 else ""
        out.append((name, np.arange(max(a - 1, 0), b)))  # overlap one sample: the path stays joined
    return out


def _task_label(name: str) -> str:
    return TASK_TITLES.get(name, name) if name else "before the first task"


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
        for name, sel in _task_pieces(ctx):
            colour = ctx.colours.get(name, IDLE_COLOUR)
            (line,) = ax3.plot(*xyz[sel].T, color=colour, lw=2.2, label=_task_label(name), zorder=4)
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


def key_poses(ctx: PlotContext) -> list[tuple[str, int]]:
    """(name, tick) of the mission's key poses that this run reached."""
    run = ctx.run
    if len(run.ticks) == 0:
        return []
    poses = [("start", int(run.ticks[0]))]
    if run.grip_tick is not None:
        poses.append(("grip", run.grip_tick))
    stroke = ctx.segment("laser/stroke")
    if stroke is not None:
        poses.append(("laser stroke start", stroke.start))
        if stroke.end <= run.ticks[-1]:
            poses.append(("laser stroke end", stroke.end))
    sweep = ctx.segment("polish/sweep")
    if sweep is not None:
        poses.append(("polishing sweep start", sweep.start))
    final = [s.get("state") for s in run.statuses if s.get("task") == "mission" and s.get("state") != "running"]
    poses.append(("end of mission" if final and final[-1] == "succeeded" else "end of the recording",
                  int(run.ticks[-1])))
    return sorted(poses, key=lambda pose: pose[1])


def draw_arm_3d(ax, ctx: PlotContext, i: int, colour: str = "0.15", lw: float = 3.0, workpiece: bool = True,
                label: str | None = None) -> None:
    """The arm at joint state i: stick figure, tool z axis, and the workpiece when gripped."""
    pts, T = ctx.arm(i), ctx.frames[i, -1]
    ax.plot(*pts.T, "-o", color=colour, lw=lw, ms=4, mfc="white", mec=colour, zorder=5, label=label)
    ax.quiver(*T[:3, 3], *(0.07 * T[:3, 2]), color="tab:orange", lw=1.8, zorder=6)
    if workpiece and ctx.holding(int(ctx.run.ticks[i])):
        draw_solid_3d(ax, Solid("workpiece", [], "tab:green", 0.85), workpiece_on_tool(T, ctx.params.payload),
                      zorder=4)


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
        handles = []
        for k, ((name, tick), i) in enumerate(zip(poses, index, strict=True)):
            ax = axes_3d(fig, grid[k // ncol, k % ncol])
            handles = draw_cell_3d(ax, cell, workpiece=not ctx.holding(tick))
            draw_arm_3d(ax, ctx, i)
            setup_3d(ax, lo, hi, zoom=0.92)
            ax.set_title(f"{k + 1}. {name}, t = {tick * ctx.run.dt:.3f} s\nq = [{_degrees_text(ctx.run.q[i])}]°",
                         fontsize=10)
        if len(poses) > 1:
            k = len(poses)
            ax = axes_3d(fig, grid[k // ncol, k % ncol])
            draw_cell_3d(ax, cell)
            shades = [matplotlib_colour(k, len(poses)) for k in range(len(poses))]
            arms = []
            for k, ((name, _), i) in enumerate(zip(poses, index, strict=True)):
                same = next((m for m in range(k) if np.allclose(ctx.run.q[index[m]], ctx.run.q[i], atol=1e-3)), None)
                label = f"{k + 1}. {name}" + (f" (= {same + 1}.)" if same is not None else "")
                draw_arm_3d(ax, ctx, i, colour=shades[k], lw=2.2, workpiece=False, label=label)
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
        return fig

    caption = (
        "Stick figure of the arm (the base and DH frame origins 1–6 from the recorded joint angles) at "
        + ", ".join(name for name, _ in poses)
        + "; the orange arrow is the tool z axis, the green cylinder the workpiece (on the tool from the grip on)."
        + (" The last panel overlays all of them." if len(poses) > 1 else "")
    )
    return [Plot("12_key_poses.png", title, caption, draw)]


def matplotlib_colour(k: int, n: int) -> tuple:
    from matplotlib import colormaps

    return colormaps["viridis"](0.9 * k / max(n - 1, 1))


def fig_animation(ctx: PlotContext) -> list[Plot]:
    """A small GIF of the whole mission (stick figure, workpiece and the tool trace)."""
    if not ctx.animate or len(ctx.run.ticks) < 2:
        return []
    return [Plot(*ANIMATION, write=lambda path: write_animation(ctx, path))]


def write_animation(ctx: PlotContext, path: Path, frames: int = GIF_FRAMES) -> None:
    """Render the mission at `frames` joint states evenly spaced over it, each shown for its
    share of the mission's sim time: the static cell is drawn once, each frame only redraws
    the moving artists over it (blitting), then Pillow writes the GIF. The same bag gives the
    same GIF on any machine."""
    from PIL import Image

    run, cell = ctx.run, Cell.from_params(ctx.params)
    chosen = np.unique(np.linspace(0, len(run.ticks) - 1, frames).round().astype(int))
    xyz = ctx.tool
    lo, hi = cell.bounds(xyz, *[ctx.arm(i) for i in chosen[:: max(1, len(chosen) // 20)]])
    fig = Figure(figsize=(5.0, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.04, 0.93, 0.88), projection="3d", computed_zorder=False)
    draw_cell_3d(ax, cell, workpiece=False)
    setup_3d(ax, lo, hi, zoom=0.95)
    ax.tick_params(labelsize=6)
    payload = ctx.params.payload
    piece = draw_solid_3d(ax, Solid("workpiece", [], "tab:green", 0.9), cell.workpiece.faces, animated=True)
    (arm,) = ax.plot([], [], [], "-o", color="0.15", lw=2.5, ms=3, mfc="white", animated=True)
    pieces = _task_pieces(ctx)
    traces = {name: ax.plot([], [], [], color=ctx.colours.get(name, IDLE_COLOUR), lw=1.8, animated=True)[0]
              for name in dict.fromkeys(n for n, _ in pieces)}
    title = fig.text(0.5, 0.965, "", ha="center", va="center", fontsize=10, animated=True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images, shown = [], []
    for i in chosen:
        tick = int(run.ticks[i])
        canvas.restore_region(background)
        for name, line in traces.items():
            sel = np.concatenate([s[s <= i] for n, s in pieces if n == name] or [np.zeros(0, int)])[::4]
            if len(sel):
                line.set_data_3d(*xyz[sel].T)
                ax.draw_artist(line)
        T = ctx.frames[i, -1]
        piece.set_verts(workpiece_on_tool(T, payload) if ctx.holding(tick) else cell.workpiece.faces)
        piece.do_3d_projection()
        ax.draw_artist(piece)
        arm.set_data_3d(*ctx.arm(i).T)
        ax.draw_artist(arm)
        k = ctx.task_index[i]
        title.set_text(f"t = {tick * run.dt:5.2f} s    {ctx.tasks[k].title if k >= 0 else ''}")
        title.set_color(ctx.colours.get(ctx.tasks[k].name, "black") if k >= 0 else "black")
        fig.draw_artist(title)
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
        shown.append(tick)
    # one palette for every frame (from the last one and swatches of the task colours), no
    # dithering: Pillow then stores only what changed from frame to frame
    from matplotlib.colors import to_rgb

    swatches = np.vstack([np.full((8, images[-1].width, 3), np.round(255 * np.array(to_rgb(c))), np.uint8)
                          for c in ctx.colours.values()] or [np.zeros((0, images[-1].width, 3), np.uint8)])
    palette = Image.fromarray(np.vstack([np.asarray(images[-1]), swatches])).quantize(96)
    frames_p = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    span = max(shown[-1] - shown[0], 1)
    duration = [max(20, round(1000 * GIF_SECONDS * (b - a) / span)) for a, b in zip(shown, shown[1:], strict=False)]
    duration.append(1500)  # rest on the final pose before the loop starts over
    frames_p[0].save(path, save_all=True, append_images=frames_p[1:], duration=duration, loop=0, optimize=False)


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
    return [Plot("06_polish_force.png", title, caption, draw)]


LIGHT = LightSource(azdeg=315, altdeg=35)


def has_view(run: Run) -> bool:
    """Whether the bag has the topics a 3-D viewer shows (/robot_description and /tf)."""
    return bool(run.robot_description and run.tf)


def view_solids(run: Run, tick: int) -> tuple[list[Solid], list[np.ndarray], int] | None:
    """What a 3-D viewer shows at a tick, from the bag's own topics only: the URDF's visuals
    (/robot_description) placed by /tf_static and the latest /tf at or before the tick, and
    the latest /cell/markers (markers in a moving frame placed by the same transforms).
    (solids, beam lines, the /tf tick used), or None without those topics."""
    from irb1200_description.frames import FrameTree, compose, parse_visuals, quaternion_matrix

    if not has_view(run):
        return None
    ticks = sorted(run.tf)
    at = ticks[max(0, int(np.searchsorted(ticks, tick, side="right")) - 1)]
    transforms = run.tf_static + run.tf[at]
    root = FrameTree(run.robot_description).root
    frames: dict[str, np.ndarray] = {root: np.eye(4)}

    def frame(name: str) -> np.ndarray:
        if name not in frames:
            frames[name] = compose(transforms, root, name)
        return frames[name]

    solids = [Solid(v.link, solid_faces(v.kind, frame(v.link) @ v.pose, v.size), v.rgba[:3], 0.9 * v.rgba[3])
              for v in parse_visuals(run.robot_description)]
    beams = []
    shown = [m for log_tick, m in run.markers if log_tick <= tick]
    for marker in shown[-1].markers if shown else []:
        c = marker.color
        T = np.eye(4)
        o, pos = marker.pose.orientation, marker.pose.position
        T[:3, :3], T[:3, 3] = quaternion_matrix((o.x, o.y, o.z, o.w)), (pos.x, pos.y, pos.z)
        T = frame(marker.header.frame_id or root) @ T
        if marker.type == marker.CUBE:
            faces = solid_faces("box", T, (marker.scale.x, marker.scale.y, marker.scale.z))
        elif marker.type == marker.CYLINDER:
            faces = solid_faces("cylinder", T, (0.5 * marker.scale.x, marker.scale.z))
        elif marker.type == marker.ARROW and len(marker.points) == 2:
            pts = np.array([[p.x, p.y, p.z] for p in marker.points])
            beams.append(pts @ T[:3, :3].T + T[:3, 3])
            continue
        else:
            continue
        solids.append(Solid(marker.ns, faces, (c.r, c.g, c.b), 0.6 * c.a))
    return solids, beams, at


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
        for k, (name, tick, (solids, beams, at)) in enumerate(views):
            ax = axes_3d(fig, grid[k // ncol, k % ncol])
            for solid in solids:
                draw_solid_3d(ax, solid, shade=True, lightsource=LIGHT)  # shaded: a white arm on white
            for beam in beams:
                ax.plot(*beam.T, color="red", lw=2.0)
            setup_3d(ax, lo, hi, zoom=0.92)
            ax.set_title(f"{k + 1}. {name}, t = {tick * ctx.run.dt:.3f} s\n(/tf of t = {at * ctx.run.dt:.3f} s)",
                         fontsize=10)
        fig.suptitle(title, fontsize=12)
        return fig

    caption = (
        "What RViz or Foxglove shows from this bag: the URDF's visual primitives from /robot_description, "
        "placed by /tf_static and the /tf message at or just before each key pose (50 Hz of sim time and "
        "every stop), and the cell from /cell/markers (the workpiece on the desk, then in tool0)."
    )
    return [Plot("13_view_3d.png", title, caption, draw)]


FIGURES: list[Callable[[PlotContext], list[Plot]]] = [fig_tracking, fig_polish, fig_payload, fig_load, fig_tool_path,
                                                      fig_poses, fig_view_3d, fig_animation]


def save(plot: Plot, out_dir: Path) -> Path:
    path = out_dir / plot.name
    if plot.figure is not None:
        FigureCanvasAgg(plot.figure)
        plot.figure.savefig(path, dpi=DPI, metadata={"Title": plot.title, "Description": plot.caption},
                            pil_kwargs={"compress_level": PNG_COMPRESSION})
    elif plot.write is not None:
        plot.write(path)
    return path


_saving: tuple[list[Plot], Path] = ([], Path())  # what the forked processes of `save_all` save


def _save_one(index: int) -> tuple[int, Path]:
    plots, out_dir = _saving
    return index, save(plots[index], out_dir)


def save_all(plots: list[Plot], out_dir: Path) -> list[Path]:
    """Save the plots in a pool of WORKERS forked processes (which inherit them: nothing is
    pickled but their places in the list), the last first: the costliest (3-D, the GIF) come
    last in report order, and the quick ones then even out the processes' shares. The paths in
    the plots' order."""
    global _saving
    _saving = (plots, out_dir)
    paths: list[Path | None] = [None] * len(plots)
    try:
        with multiprocessing.get_context("fork").Pool(WORKERS) as pool:
            for index, path in pool.imap_unordered(_save_one, reversed(range(len(plots)))):
                paths[index] = path
    finally:
        _saving = ([], Path())
    return paths


def write_plots(run: Run, metrics: dict, out_dir: Path, true_mass: float | None = None,
                animate: bool = True) -> list[Path]:
    """Every figure of FIGURES for this run, saved in out_dir; the files in report order."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ctx = PlotContext(run, metrics, true_mass=true_mass, animate=animate)
    return save_all([plot for make in FIGURES for plot in make(ctx)], out_dir)


def caption(path: Path) -> tuple[str, str]:
    """(title, caption) of a figure: from the PNG's metadata (the GIF's: ANIMATION), else its name."""
    path = Path(path)
    if path.suffix.lower() == ".png":
        try:
            from PIL import Image

            with Image.open(path) as img:
                # the text chunks before the image data (where `save` writes them) need no decoding
                text = img.info if "Title" in img.info else getattr(img, "text", {}) or {}
            if text.get("Title"):
                return text["Title"], text.get("Description", "")
        except OSError:
            pass
    if path.name == ANIMATION[0]:
        return ANIMATION[1:]
    return path.stem.replace("_", " "), ""
