"""The cell's collision scene (no ROS): the arm, the cell's objects and the workpiece.

One place builds it, from the parameter file: the arm's links as the primitives of
`robot.geometry` (the URDF's <collision> elements come from the same list), the robot base,
the desk (a block from the floor to its top), the sanding-belt pulley and its belt, the
laser head, and the workpiece, which stands on the desk until gripped and then rides on
tool0. The planner, the plant and the report all use it, through Pinocchio's collision
module (coal).

A pair of bodies is checked unless it cannot move relative to itself or is adjacent in
the chain (a link and its parent touch at their joint by design); the gripped workpiece
counts as part of link_6. `allowed` names the contacts a task plans, as pairs of names
(e.g. ("workpiece", "pulley") while polishing): every other contact is a collision.

Paths are checked by conservative advancement: each pair's distance is a budget, and the
joints' travel times a fixed lever per joint (the farthest the body's points can be from
that joint's axis) bounds how far the pair can close, so the next configuration checked is
the first one that could touch. Nothing between two checks can be missed, however thin.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from operator import mul, sub

import coal
import numpy as np
import pinocchio as pin

from .frames import quaternion, quaternion_matrix
from .kinematics import dh_fixed
from .model import PAYLOAD_JOINT, Robot
from .params import frame_along

WORKPIECE = "workpiece"
STATIC = 0  # Pinocchio's universe joint: the cell, the base, a workpiece on the desk


class Collision(Exception):
    """Two bodies that would touch where nothing plans a contact."""

    def __init__(self, pair: tuple[str, str], where: str):
        self.pair = pair
        super().__init__(f"{pair[0]} and {pair[1]} would collide {where}")


@dataclass
class PathCheck:
    clearance: float  # m: the smallest distance seen between checked bodies (inf if none)
    closest: tuple[str, str] | None  # the pair at that distance
    checks: int  # configurations evaluated


@dataclass
class View:
    """The pairs checked in one state: a GeometryData with only those pairs active, and the
    largest lever over them per joint (m/rad: how far any of them can close per radian)."""

    pairs: list[tuple[int, int]]
    lever: np.ndarray
    data: pin.GeometryData


def pair_name(pair: tuple[str, str]) -> str:
    return "\u2013".join(pair)


def _shape(kind: str, size) -> coal.CollisionGeometry:
    if kind == "cylinder":
        return coal.Cylinder(size[0], size[1])
    return coal.Box(*size)


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.array(T[:3, :3]), np.array(T[:3, 3]))


class Scene:
    def __init__(self, robot: Robot):
        self.robot = robot
        p = robot.params
        self.model = robot.model
        self.data = robot.model.createData()  # its own: never disturbs the robot's
        self.geom = pin.GeometryModel()
        self.names: list[str] = []
        self.body: list[int] = []  # the joint each geometry rides on (0: static)
        self.link: list[int | None] = []  # its link's place in the chain (0: base_link), None off the arm
        self.reach: list[float] = []  # bound on its points' distance from that joint's origin
        r = p.robot
        links = ["base_link"] + [f"link_{i + 1}" for i in range(r.n)]
        for joint, link in enumerate(links):
            i = joint - 1  # DH frame i, where the primitives are given, in the joint's (URDF link) frame
            X = np.eye(4) if joint == 0 else dh_fixed(r.alpha[i], r.a[i], r.d[i], r.offset[i])
            for prim in r.geometry.get(link, ()):
                self._add(prim.name, joint, X @ prim.pose, prim.kind, prim.size, prim.bounding_radius(), joint)
        for name, T, kind, size in cell_objects(p):
            self._add(name, STATIC, T, kind, size, math.inf)
        # the workpieces: one geometry on tool0 (link_6) for the gripped one, and one static
        # geometry per free part (more are added as parts are set)
        pl = p.payload
        self.part_shape = (0.5 * pl.diameter, pl.height)
        self.workpiece_in_tool = in_tool = workpiece_in_tool(p)
        tool = robot.tool_in_link6.homogeneous
        wp_bound = float(np.linalg.norm(tool[:3, 3])) + math.hypot(*self.part_shape)
        self.held_index = self._add(WORKPIECE, PAYLOAD_JOINT, tool @ in_tool, "cylinder", self.part_shape, wp_bound,
                                    PAYLOAD_JOINT)
        self.free_indices: list[int] = []
        self.pairs: dict[tuple[bool, int], list[tuple[int, int]]] = {}  # by (held, free parts)
        self.levers: dict[tuple[bool, int], np.ndarray] = {}
        self._views: dict = {}
        self.rest_tolerance = p.cell.collision.rest_tolerance
        self.path_tolerance = p.cell.collision.path_tolerance
        self.set_parts(self.start_grip_poses(p))

    def _add(self, name, joint, T, kind, size, reach, link=None) -> int:
        obj = pin.GeometryObject(f"{name}#{len(self.names)}", joint, _se3(T), _shape(kind, size))
        index = self.geom.addGeometryObject(obj)
        self.names.append(name)
        self.body.append(joint)
        self.link.append(link)
        self.reach.append(reach)
        return index

    @staticmethod
    def slot_grip_pose(p, xy) -> np.ndarray:
        """Where tool0 meets an upright part standing at (x, y) on the desk (its top face, z down)."""
        T = np.diag([1.0, -1.0, -1.0, 1.0])
        T[:3, 3] = (xy[0], xy[1], p.cell.desk.top_z + p.payload.height)
        return T

    @staticmethod
    def start_grip_poses(p, parts: int | None = None) -> list[np.ndarray]:
        """The parts in the input tray at start (the config's count unless `parts`), in its first slots."""
        parts = p.cell.trays.parts if parts is None else parts
        slots = p.cell.trays.input
        if not 0 <= parts <= len(slots):
            raise ValueError(f"{parts} parts do not fit the input tray's {len(slots)} slots")
        return [Scene.slot_grip_pose(p, xy) for xy in slots[:parts]]

    def set_parts(self, grip_poses) -> None:
        """Put the free parts where tool0 would grip them (where they stand, or were let go)."""
        while len(self.free_indices) < len(grip_poses):
            self.free_indices.append(self._add(WORKPIECE, STATIC, np.eye(4), "cylinder", self.part_shape, math.inf))
            self._views.clear()  # their GeometryData no longer fits the model
        self.free_parts = len(grip_poses)
        # the placements are read from the model on every update: the data needs no rebuild
        for index, T in zip(self.free_indices, grip_poses, strict=False):
            self.geom.geometryObjects[index].placement = _se3(np.asarray(T, dtype=float) @ self.workpiece_in_tool)

    def _state(self, held: bool) -> tuple[bool, int]:
        """The pairs' key of the scene as it stands: whether a part is held, how many are free."""
        key = (held, self.free_parts)
        if key not in self.pairs:
            self.pairs[key] = self._pairs(held, self.free_parts)
            self.levers[key] = self._levers(self.pairs[key])
        return key

    def _pairs(self, held: bool, free_parts: int) -> list[tuple[int, int]]:
        skip = set(self.free_indices[free_parts:])
        if not held:
            skip.add(self.held_index)
        out = []
        for a in range(len(self.names)):
            for b in range(a + 1, len(self.names)):
                if a in skip or b in skip:
                    continue
                la, lb = self.link[a], self.link[b]
                if self.body[a] == self.body[b] or (la is not None and lb is not None and abs(la - lb) == 1):
                    continue  # cannot move apart, or adjacent in the chain
                if not self.geom.existCollisionPair(pin.CollisionPair(a, b)):
                    self.geom.addCollisionPair(pin.CollisionPair(a, b))
                    self._views.clear()
                out.append((a, b))
        return out

    def _levers(self, pairs) -> np.ndarray:
        """Per pair and joint: how far the pair can close per radian of that joint (m/rad).
        Joints below the lower body move both rigidly; joint j moves the upper body's points
        at most (chain length from joint j to its body + its reach) per radian."""
        out = np.zeros((len(pairs), self.robot.n))
        for row, (a, b) in enumerate(pairs):
            if self.body[a] > self.body[b]:
                a, b = b, a
            low, high = self.body[a], self.body[b]
            out[row, low:high] = self.robot.levers(high, self.reach[b])[low:high]
        return out

    # -- queries ---------------------------------------------------------------------
    def names_of(self, pair: tuple[int, int]) -> tuple[str, str]:
        return self.names[pair[0]], self.names[pair[1]]

    def view(self, held: bool, allowed=(), resting=frozenset()) -> View:
        """The pairs checked in this state, minus the allowed contacts and the resting ones
        (pair indices, watched one by one); made once per state."""
        allowed = frozenset(frozenset(pair) for pair in allowed)
        state = self._state(held)
        key = (state, allowed, resting)
        if key not in self._views:
            pairs = self.pairs[state]
            rows = [
                k
                for k, pair in enumerate(pairs)
                if frozenset(self.names_of(pair)) not in allowed and self.pair_index(pair) not in resting
            ]
            data = pin.GeometryData(self.geom)
            data.deactivateAllCollisionPairs()
            for k in rows:
                data.activateCollisionPair(self.pair_index(pairs[k]))
            for req in data.distanceRequests:
                req.enable_signed_distance = True
            lever = self.levers[state][rows].max(axis=0) if rows else np.zeros(self.robot.n)
            self._views[key] = View([pairs[k] for k in rows], lever, data)
        return self._views[key]

    def pair_index(self, pair: tuple[int, int]) -> int:
        return self.geom.findCollisionPair(pin.CollisionPair(*pair))

    def closest(self, q, view: View) -> tuple[float, tuple[str, str] | None, int]:
        """The smallest signed distance (m, negative when penetrating) over the view's pairs
        at joints q, that pair's names and its index."""
        data = view.data
        pin.updateGeometryPlacements(self.model, self.data, self.geom, data, np.asarray(q, dtype=float))
        if not view.pairs:
            return math.inf, None, -1
        k = pin.computeDistances(self.geom, data)
        return data.distanceResults[k].min_distance, self.pair_names(k), k

    def pair_names(self, index: int) -> tuple[str, str]:
        pair = self.geom.collisionPairs[index]
        return self.names[pair.first], self.names[pair.second]

    def pair_distance(self, view: View, index: int) -> float:
        """One pair's signed distance at the placements `closest` last computed for the view."""
        return pin.computeDistance(self.geom, view.data, index).min_distance

    def touching(self, q, held: bool, allowed=()) -> dict[int, float]:
        """The contacts a state starts in: pairs (indices) within `rest_tolerance` at q (a
        workpiece gripped on the desk stands on it, give or take the grip's own error), each
        with the depth it may not go below: its own, or contact, less `rest_tolerance`."""
        view = self.view(held, allowed)
        self.closest(q, view)
        out = {}
        for pair in view.pairs:
            index = self.pair_index(pair)
            d = self.pair_distance(view, index)
            if d <= self.rest_tolerance:
                out[index] = min(d, 0.0) - self.rest_tolerance
        return out

    def watch_resting(self, view: View, resting: dict[int, float]) -> int | None:
        """After `closest` on the view: drop the resting pairs that have separated (beyond
        `rest_tolerance`); the index of one pressed deeper than allowed, if any."""
        for index, floor in list(resting.items()):
            d = self.pair_distance(view, index)
            if d > self.rest_tolerance:
                del resting[index]  # separated: from here on an ordinary pair
            elif d < floor:
                return index
        return None

    def check_path(self, qs: np.ndarray, dt: float, held: bool, allowed=()) -> PathCheck:
        """Check the joint path qs (N x 6, piecewise linear between samples dt apart).
        A pair touching at the start (the workpiece still on the desk after the grip) may stay
        in that contact, no deeper than `rest_tolerance` beyond it, until it separates; any
        other contact raises Collision with the pair and the time along the path."""
        qs = np.asarray(qs, dtype=float)
        resting = self.touching(qs[0], held, allowed)
        travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(qs, axis=0)) @ self.view(held, allowed).lever)])
        last = len(qs) - 1
        s = 0.0  # path parameter in samples
        best, closest, checks = math.inf, None, 0
        while True:
            view = self.view(held, allowed, frozenset(resting))
            k = int(s)
            frac = s - k
            q = qs[k] if frac == 0.0 or k == last else qs[k] + frac * (qs[k + 1] - qs[k])
            d, pair, _ = self.closest(q, view)
            checks += 1
            pressed = self.watch_resting(view, resting)
            if pressed is not None:
                raise Collision(self.pair_names(pressed), f"{s * dt:.3f} s along (pressing deeper)")
            if d <= self.path_tolerance:
                raise Collision(pair, f"{s * dt:.3f} s along")
            if d < best:
                best, closest = d, pair
            if s >= last:
                return PathCheck(best, closest, checks)
            if resting:
                s = float(k + 1)  # a resting contact: every sample until it separates
                continue
            # the first parameter at which any pair could have closed the smallest distance
            here = travel[k] + frac * (travel[min(k + 1, last)] - travel[k])
            j = int(np.searchsorted(travel, here + d, side="left"))
            if j > last:
                s = float(last)
                continue
            lo, hi = travel[j - 1], travel[j]
            s = max(s, (j - 1) + (here + d - lo) / (hi - lo))


    def trace(self, qs: np.ndarray, held: bool, allowed=(), below: float = math.inf) -> PathCheck:
        """The smallest clearance over the samples of a joint path (the states a run recorded)
        outside the allowed and the resting contacts, and its pair (the first sample's, at a
        tie); <= 0 is a contact (for a resting contact pressed deeper than allowed: by how much).
        Only a clearance under `below` counts: (inf, None) if no sample comes under it.

        The same as measuring every sample, without: while a contact rests every sample is
        measured; after that, between two measured samples the joints' travel (weighted by the
        levers, as in `check_path`) bounds how far any pair can close, and the samples it proves
        stay path_tolerance above the smallest clearance found (far beyond the distance
        queries' precision) are skipped, the stretches that could come lowest searched first.
        To the bit for distance queries that start afresh; Pinocchio starts each pair's GJK
        from its previous answer, so that a distance differs by up to ~1 µm with the samples
        measured before it."""
        qs = np.asarray(qs, dtype=float)
        resting = self.touching(qs[0], held, allowed)
        found: list[tuple[float, int, tuple[str, str] | None]] = []  # (clearance, sample, pair) measured
        k = 0
        while resting and k < len(qs):
            view = self.view(held, allowed, frozenset(resting))
            d, pair, _ = self.closest(qs[k], view)
            floors = dict(resting)
            pressed = self.watch_resting(view, resting)
            if pressed is not None:
                d, pair = self.pair_distance(view, pressed) - floors[pressed], self.pair_names(pressed)
            found.append((d, k, pair))
            k += 1
        view = self.view(held, allowed)
        if k < len(qs) and view.pairs:
            found += self._lowest(qs, k, view, min([below, *(d for d, _, _ in found)]))
        counted = [f for f in found if f[0] < below]
        if not counted:
            return PathCheck(math.inf, None, len(found))
        d, _, pair = min(counted, key=lambda f: f[:2])
        return PathCheck(d, pair, len(found))

    def _lowest(self, qs: np.ndarray, first: int, view: View, best: float) -> list:
        """(clearance, sample, pair) of the samples from `first` on that branch and bound measures
        to find every one within path_tolerance of the smallest clearance (or of `best`)."""
        travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(qs[first:], axis=0)) @ view.lever)])
        found, clearance = [], {}

        def measure(i: int) -> float:
            d, pair, _ = self.closest(qs[first + i], view)
            found.append((d, first + i, pair))
            clearance[i] = d
            return d

        stretches: list[tuple[float, int, int]] = []  # (lowest any sample between could be, ends)

        def between(a: int, b: int) -> None:
            # every sample m between is no lower than both clearance[a] - (travel[m] - travel[a])
            # and clearance[b] - (travel[b] - travel[m]): no lower than their mean
            if b - a > 1:
                heapq.heappush(stretches, (0.5 * (clearance[a] + clearance[b] - (travel[b] - travel[a])), a, b))

        last = len(travel) - 1
        best = min(best, measure(0), measure(last) if last else math.inf)
        between(0, last)
        while stretches:
            lowest, a, b = heapq.heappop(stretches)
            if lowest > best + self.path_tolerance:
                break
            mid = (a + b) // 2
            best = min(best, measure(mid))
            between(a, mid)
            between(mid, b)
        return found


class Guard:
    """The plant's run-time watch: every integrated state, with a check only when the joints'
    travel since the last one (weighted by each joint's lever) could have closed the smallest
    distance then measured. Exact whatever the speeds: a contact is seen at the first tick
    that makes it. A gripped workpiece may touch the pulley (the belt contact is simulated);
    a free one may touch the gripper (that is how it is gripped). A pair found touching, at a
    grip or a release or in a collision, rests (see Scene.touching) until it separates: so
    the arm can lift the workpiece off the desk it stood on, or back out of what it hit."""

    ALLOWED = {False: (("gripper", WORKPIECE),), True: ((WORKPIECE, "pulley"),)}

    def __init__(self, scene: Scene):
        self.scene = scene
        self.held = False
        self.resting: dict[int, float] = {}  # pair index -> the depth it may not go below
        self.weights = [0.0] * scene.robot.n
        self.travel = 0.0  # sum of weight * |dq| since the last check: a check is due at 1
        self.checks = 0
        self.clearance = math.inf

    def reset(self, q, held: bool, grip_poses=None) -> None:
        """A new state of the gripper (and where the free parts are): what touches now rests."""
        self.held = held
        if grip_poses is not None:
            self.scene.set_parts(grip_poses)
        self.resting = self.scene.touching(q, held, self.ALLOWED[held])
        self.travel = 1.0  # check at the next tick

    def step(self, q0: list[float], q1: list[float]) -> tuple[str, str] | None:
        """After a tick from q0 to q1 (Python floats): the pair in collision, or None."""
        travel = self.travel + sum(map(mul, self.weights, map(abs, map(sub, q1, q0))))
        if travel < 1.0:
            self.travel = travel
            return None
        return self.check(q1)

    def check(self, q) -> tuple[str, str] | None:
        scene = self.scene
        view = scene.view(self.held, self.ALLOWED[self.held], frozenset(self.resting))
        d, pair, closest = scene.closest(q, view)
        self.checks += 1
        pressed = scene.watch_resting(view, self.resting)
        if pressed is not None:
            self.travel = 1.0
            return scene.pair_names(pressed)
        self.clearance = d
        if d <= 0.0:
            # from here this contact may only be left: the arm brakes in it, then backs out
            self.resting[closest] = d - scene.rest_tolerance
            self.travel = 1.0
            return pair
        if self.resting:
            self.travel = 1.0  # a resting contact is watched every tick
        else:
            self.weights = (view.lever / d).tolist()
            self.travel = 0.0
        return None


TRAY_MARK = 0.002  # m: the trays' marks on the desk top are this thin (they carry nothing: no collision body)


def tray_marks(p) -> list[tuple[str, np.ndarray, tuple[float, float, float]]]:
    """(colour name, world pose, box size) of each slot's mark on the desk top: a square a
    part's diameter and a centimetre wide, the trays' in `tray`, the reject slot's in `reject`."""
    side = p.payload.diameter + 0.01
    top = p.cell.desk.top_z
    trays = p.cell.trays
    out = []
    for colour, slots in (("tray", trays.input), ("tray", trays.output), ("reject", [trays.reject])):
        for x, y in slots:
            T = np.eye(4)
            T[:3, 3] = (x, y, top + 0.5 * TRAY_MARK)
            out.append((colour, T, (side, side, TRAY_MARK)))
    return out


def part_tilt(T: np.ndarray) -> float:
    """How far a part gripped at T leans from upright (tool z from straight down), rad."""
    return math.acos(min(1.0, max(-1.0, -float(T[2, 2]))))


def part_height(p, T: np.ndarray) -> float:
    """How high above the desk top the base of a part gripped at T is, m."""
    return float(T[2, 3]) - p.payload.height - p.cell.desk.top_z


def settled_grip_pose(p, T: np.ndarray) -> np.ndarray:
    """Where a part let go with tool0 at T comes to rest (the grip pose it is found at): over
    the desk, upright within the grip's angle and its base at most `place_drop` (and the
    grip's position tolerance) above the desk top, it drops onto the desk; else it stays."""
    desk = p.cell.desk
    height = part_height(p, T)
    over = np.all(np.abs(T[:2, 3] - desk.centre_xy) <= 0.5 * desk.size)
    out = np.array(T, dtype=float)
    tol = p.tasks.grip_tolerance
    upright = part_tilt(T) <= math.radians(tol.angle_deg)
    if over and upright and 0.0 <= height <= p.tasks.cycle.place_drop + tol.position:
        out[2, 3] -= height
    return out


HELD = "held"


def parts_text(p, grip_poses) -> str:
    """The parts as /plant/status gives them: each part's centre pose in the world (x y z qx
    qy qz qw), or "held" for the part in the gripper (a grip pose of None), "; " between."""
    in_tool = workpiece_in_tool(p)
    return "; ".join(HELD if T is None else " ".join(f"{x:.6f}" for x in (*(T @ in_tool)[:3, 3],
                                                                          *quaternion(T[:3, :3])))
                     for T in grip_poses)


def parse_parts_text(p, text: str) -> list[np.ndarray | None]:
    """`parts_text` read back: per part, the tool0 pose that grips it (None: held); ValueError
    naming an entry that is no pose."""
    tool_in_part = np.linalg.inv(workpiece_in_tool(p))
    out = []
    for entry in filter(None, (e.strip() for e in text.split(";"))):
        if entry == HELD:
            out.append(None)
            continue
        try:
            x, y, z, qx, qy, qz, qw = (float(v) for v in entry.split())
        except ValueError:
            raise ValueError(f"part {entry!r} is not x y z qx qy qz qw") from None
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quaternion_matrix((qx, qy, qz, qw)), (x, y, z)
        out.append(T @ tool_in_part)
    return out


def workpiece_in_tool(p) -> np.ndarray:
    """The workpiece cylinder's pose in tool0: tool0 sits on its top face, its axis on tool z."""
    T = np.eye(4)
    T[2, 3] = 0.5 * p.payload.height
    return T


def cell_objects(p) -> list[tuple[str, np.ndarray, str, tuple]]:
    """(name, world pose, kind, size) of the cell's fixed objects, from the parameter file."""
    out = []
    desk, pulley, laser = p.cell.desk, p.cell.pulley, p.cell.laser
    sx, sy = (float(x) for x in desk.size)
    cx, cy = desk.centre_xy
    top = desk.top_z
    T = np.eye(4)
    T[:3, 3] = (cx, cy, 0.5 * top)
    out.append(("desk", T, "box", (sx, sy, top)))
    centre = pulley.centre
    axis = pulley.axis / np.linalg.norm(pulley.axis)
    out.append(("pulley", frame_along(axis, centre), "cylinder", (pulley.radius, pulley.width)))
    belt_dir = pulley.belt_direction / np.linalg.norm(pulley.belt_direction)
    length = pulley.belt_length
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = axis, belt_dir, np.cross(axis, belt_dir)
    T[:3, 3] = centre + 0.5 * length * belt_dir
    out.append(("belt", T, "box", (pulley.width, length, 2.0 * pulley.radius)))
    aperture = laser.position
    beam = laser.direction / np.linalg.norm(laser.direction)
    along, w, h = (float(x) for x in laser.body_size)
    T = frame_along(-beam, aperture - 0.5 * along * beam)
    out.append(("laser", T, "box", (w, h, along)))
    return out
