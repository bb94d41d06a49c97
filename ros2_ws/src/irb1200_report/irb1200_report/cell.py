"""The cell and the arm drawn on matplotlib axes: the cell's bodies as polygons (from the
collision scene's objects), their outlines in 2-D, the arm's stick figure, and what a 3-D
viewer shows from the bag's own topics. No ROS here."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from irb1200_description import params as params_mod
from matplotlib.figure import Figure
from matplotlib.patches import Patch

if TYPE_CHECKING:
    from .context import PlotContext
    from .run import Run

@dataclass
class Solid:
    """A convex body as polygons (3-D) whose projection is the hull of their vertices (2-D)."""

    label: str
    faces: np.ndarray  # (faces, 4, 3) quadrilaterals
    colour: str
    alpha: float = 0.45

    @property
    def vertices(self) -> np.ndarray:
        return self.faces.reshape(-1, 3)


def cylinder(base, axis, radius: float, length: float, n: int = 28) -> np.ndarray:
    """(3 n, 4, 3) quadrilaterals only (the caps as fans of degenerate ones: mplot3d pads ragged
    faces), per step around: the side's, the bottom cap's, the top cap's."""
    base, axis = np.asarray(base, float), np.asarray(axis, float) / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    ang = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    ring = radius * (np.outer(np.cos(ang), u) + np.outer(np.sin(ang), v))
    bottom, top = base + ring, base + length * axis + ring
    nxt = np.roll(np.arange(n), -1)
    centre_b, centre_t = np.broadcast_to(base, (n, 3)), np.broadcast_to(base + length * axis, (n, 3))
    faces = np.stack([np.stack([bottom, bottom[nxt], top[nxt], top], axis=1),
                      np.stack([centre_b, bottom, bottom[nxt], bottom[nxt]], axis=1),
                      np.stack([centre_t, top, top[nxt], top[nxt]], axis=1)], axis=1)
    return faces.reshape(3 * n, 4, 3)


def solid_faces(kind: str, T: np.ndarray, size) -> np.ndarray:
    """A cylinder (radius, length: along the pose's z, centred) or a box (sizes along the pose's
    axes, centred) at the 4x4 pose T, as (faces, 4, 3) polygons."""
    if kind == "cylinder":
        radius, length = size
        return cylinder(T[:3, 3] - 0.5 * length * T[:3, 2], T[:3, 2], radius, length)
    half = 0.5 * np.asarray(size, dtype=float)
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=float) * half
    c = corners @ T[:3, :3].T + T[:3, 3]
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return c[np.array(quads)]


def workpiece_on_tool(T: np.ndarray, payload: params_mod.PayloadParams) -> np.ndarray:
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
            cylinder([*p.cell.trays.input[0], p.cell.desk.top_z], [0, 0, 1], 0.5 * p.payload.diameter,
                     p.payload.height),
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


def draw_solid_3d(ax, solid: Solid, **kw):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    coll = Poly3DCollection(solid.faces, facecolors=solid.colour, alpha=solid.alpha, edgecolor="none", **kw)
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


def draw_arm_3d(ax, ctx: PlotContext, i: int, colour: str = "0.15", lw: float = 3.0, workpiece: bool = True,
                label: str | None = None, **kw) -> None:
    """The arm at joint state i: stick figure, tool z axis, and the workpiece when gripped."""
    pts, T = ctx.arm(i), ctx.frames[i, -1]
    ax.plot(*pts.T, "-o", color=colour, lw=lw, ms=4, mfc="white", mec=colour, zorder=5, label=label, **kw)
    ax.quiver(*T[:3, 3], *(0.07 * T[:3, 2]), color="tab:orange", lw=1.8, zorder=6, **kw)
    if workpiece and ctx.holding(int(ctx.run.ticks[i])):
        piece = Solid("workpiece", workpiece_on_tool(T, ctx.params.payload), "tab:green", 0.85)
        draw_solid_3d(ax, piece, zorder=4, **kw)


def draw_alike_panels(fig: Figure, panels: list[tuple[object, object]]):
    """Draw a figure of 3-D panels alike (the same box, limits, view and size in pixels) on
    its Agg canvas, the canvas returned: a panel's still part (the box with its ticks and
    labels, its artists that are not animated) is drawn once for each `key` of the (axes, key)
    `panels`, and pasted on the panels of that key (to the nearest pixel); then each panel's
    animated artists go on top, in their drawing order. Most of a 3-D panel's cost is its
    box's ticks and labels. Whatever else the figure shows (titles, legends) is drawn as usual."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    drawn = {}
    for ax, key in panels:
        if drawn.setdefault(key, ax) is not ax:
            ax.set_axis_off()
            for artist in [*ax.collections, *ax.lines, *ax.patches]:
                artist.set_visible(artist.get_animated())
    canvas.draw()
    still = {key: canvas.copy_from_bbox(ax.bbox) for key, ax in drawn.items()}
    for ax, key in panels:
        if drawn[key] is not ax:
            x1, y1, x2, y2 = still[key].get_extents()  # pixels from the top left
            dx, dy = round(ax.bbox.x0 - drawn[key].bbox.x0), round(ax.bbox.y0 - drawn[key].bbox.y0)
            canvas.restore_region(still[key], bbox=(x1, y1, x2, y2), xy=(x1 + dx, y1 - dy))
    for ax, _ in panels:
        for artist in sorted((a for a in ax.get_children() if a.get_animated()), key=lambda a: a.get_zorder()):
            ax.draw_artist(artist)
    return canvas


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
