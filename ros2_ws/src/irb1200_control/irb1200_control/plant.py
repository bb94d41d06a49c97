"""The plant: 6-DOF rigid-body dynamics of the IRB 1200 with per-joint command interfaces.

Pure numpy/Pinocchio, no ROS. Each joint takes one command per tick, on the interface the
command names (ros2_control style):
- position: the joint follows the command exactly (speed-limited),
- velocity: q_{n+1} = q_n + v dt,
- effort:   torque; accelerations from the dynamics with the other joints' motion prescribed
            (M_ee qdd_e = tau_e - h_e - M_ek qdd_k), semi-implicit Euler over `substeps`.
Joint limits stop a joint (velocity zeroed), speeds and torques saturate; each tick reports
which limits were hit, and, with a collision `guard` (irb1200_description.scene.Guard), the
pair of bodies the tick brought into an unplanned contact. `effort` in the state is the
torque each joint actually exerts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import mul, sub

import numpy as np
import pinocchio as pin
from irb1200_description.load import Load
from irb1200_description.model import PAYLOAD_JOINT, Robot
from irb1200_description.scene import Guard, Scene, settled_grip_pose

POSITION, VELOCITY, EFFORT = 0, 1, 2
INTERFACES = ("position", "velocity", "effort")
NONE, SEVERAL = -1, -2  # a joint's interface while a command is decoded: none found yet, more than one


class CommandError(ValueError):
    """A command that must not reach the integrator."""


@dataclass
class Command:
    """One tick's command: per joint an interface and its value."""

    interface: np.ndarray  # (n,) int: POSITION | VELOCITY | EFFORT
    value: np.ndarray  # (n,) float

    @classmethod
    def from_arrays(cls, n: int, position, velocity, effort) -> Command:
        """Decode JointState-style arrays: each may be empty (unused) or length n; for every
        joint exactly one of the three holds a finite number (NaN marks "not this interface").
        Plain Python: a JointState's arrays arrive as array.array, and numpy's per-call cost
        is more than the checks of six joints."""
        arrays = (position, velocity, effort)
        for name, arr in zip(INTERFACES, arrays, strict=True):
            if len(arr) == 0:
                continue
            if len(arr) != n:
                raise CommandError(f"{name} has {len(arr)} values for {n} joints")
            if any(map(math.isinf, arr)):
                raise CommandError(f"{name} holds an infinite value")
        interface, value = [NONE] * n, [0.0] * n
        for row, arr in enumerate(arrays):
            for j, x in enumerate(arr):
                if x == x:  # finite (infinities are refused above); NaN: not this interface
                    interface[j] = row if interface[j] == NONE else SEVERAL
                    value[j] = x
        if min(interface, default=0) < 0:
            j = next(j for j, kind in enumerate(interface) if kind < 0)
            what = "no finite value" if interface[j] == NONE else "values on several interfaces"
            raise CommandError(f"joint {j + 1} has {what}")
        return cls(np.array(interface), np.array(value, dtype=float))

    def to_arrays(self) -> tuple[list[float], list[float], list[float]]:
        """The JointState arrays (position, velocity, effort) that from_arrays decodes as this
        command: per joint its interface's array holds the value, the others NaN."""
        pairs = list(zip(self.interface.tolist(), self.value.tolist(), strict=True))
        return tuple([x if kind == row else math.nan for kind, x in pairs] for row in _KINDS)


@dataclass
class StepReport:
    limited: list[str] = field(default_factory=list)  # limits hit during the tick
    collision: tuple[str, str] | None = None  # the pair that touched, if the guard saw one


class Plant:
    def __init__(self, robot: Robot, dt: float, substeps: int = 1):
        if substeps < 1:
            raise ValueError("substeps must be >= 1")
        self.robot = robot
        r = robot.params.robot
        self.n = robot.n
        self.dt = dt
        self.substeps = substeps
        self.q_min, self.q_max = r.q_min, r.q_max
        self.v_max, self.tau_max = r.v_max, r.tau_max
        self._q_min, self._q_max = r.q_min.tolist(), r.q_max.tolist()
        self._v_max, self._tau_max = r.v_max.tolist(), r.tau_max.tolist()
        self.q = np.zeros(self.n)
        self.v = np.zeros(self.n)
        self.tau = robot.gravload(self.q)  # at rest the servos hold gravity
        self.tick = 0
        self.contact: PulleyContact | None = None  # set to simulate the belt contact
        self.guard: Guard | None = None  # set to watch for collisions
        self.holding = False  # the contact acts on the workpiece only while it is gripped
        self.sensed = None  # (tick, holding, contact force) of the last F/T reading
        self._patterns: dict[tuple[int, ...], tuple[list[bool], list[int]]] = {}

    def reset(self, q: np.ndarray) -> None:
        self.q = np.array(q, dtype=float)
        self.v = np.zeros(self.n)
        self.tau = self.robot.gravload(self.q)
        self.tick = 0
        self.sensed = None
        if self.guard is not None:
            self.guard.reset(self.q, self.holding)

    def set_holding(self, holding: bool, grip_poses=None) -> None:
        """The gripper's state changed (grip_poses: where tool0 would grip each free part)."""
        self.holding = holding
        if self.guard is not None:
            self.guard.reset(self.q, holding, grip_poses)

    @property
    def time(self) -> float:
        return self.tick * self.dt

    def contact_force(self, q: np.ndarray, v: np.ndarray):
        if self.contact is None:
            return None
        if not self.holding:
            self.contact.clear()
            return None
        return self.contact.update(q, v)

    def sense_contact(self) -> np.ndarray:
        """The contact wrench at the current state (tool axes, about tool0): the F/T reading.
        The step from this state starts from the same contact force, so it is kept for it."""
        self.sensed = (self.tick, self.holding, self.contact_force(self.q, self.v))
        return self.contact.wrench_tool

    def hold(self) -> None:
        """Brake: joints stop where they are; time goes on."""
        self.v[:] = 0.0
        self.tau = self.robot.gravload(self.q)
        self.tick += 1

    def step(self, cmd: Command) -> StepReport:
        """Integrate one tick under `cmd`; the state is untouched if the command is bad.
        The per-joint logic runs on Python floats (cheaper than numpy for six joints); the
        dynamics on Pinocchio."""
        n, dt = self.n, self.dt
        interface, value = cmd.interface.tolist(), cmd.value.tolist()
        if len(interface) != n or len(value) != n or not all(map(math.isfinite, value)):
            raise CommandError("command must hold one finite value per joint")
        effort, kin = self._pattern(interface)
        q0, v0 = self.q.tolist(), self.v.tolist()
        v_max, tau_max = self._v_max, self._tau_max
        # kinematic joints: the velocity they will have over this tick
        v_kin, tau_cmd, over, sat, limited = [0.0] * n, [0.0] * n, [], [], []
        for j, kind in enumerate(interface):
            x = value[j]
            if kind == EFFORT:
                if abs(x) > tau_max[j]:
                    x = math.copysign(tau_max[j], x)
                    sat.append(j)
                tau_cmd[j] = x
                continue
            vk = (x - q0[j]) / dt if kind == POSITION else x
            if abs(vk) > v_max[j]:
                vk = math.copysign(v_max[j], vk)
                over.append(j)
            v_kin[j] = vk
        if over:
            limited.append(_limit("speed", over))
        if sat:
            limited.append(_limit(TORQUE_LIMIT, sat))
        h = dt / self.substeps
        # kinematic joints move at v_kin through the tick (so a position command is met
        # exactly); the dynamic joints feel the tick-average acceleration of that change
        qdd_kin = [0.0 if e else (vk - v) / dt for e, vk, v in zip(effort, v_kin, v0, strict=True)]
        qs, vs = q0, v0
        q, v = self.q, self.v  # the state as Pinocchio takes it
        tau_sum = None
        for substep in range(self.substeps):
            if substep:
                q, v = np.array(qs), np.array(vs)
            fresh = substep > 0 or self.sensed is None or self.sensed[:2] != (self.tick, self.holding)
            fext = self.contact_force(q, v) if fresh else self.sensed[2]
            qdd, tau_act = self.robot.accel_prescribed(q, v, tau_cmd, qdd_kin, effort, fext)
            tau_sum = tau_act if tau_sum is None else tau_sum + tau_act
            vs = [x + a * h for x, a in zip(vs, qdd.tolist(), strict=True)]
            for j in kin:
                vs[j] = v_kin[j]
            qs = [x + y * h for x, y in zip(qs, vs, strict=True)]
        self.tau = tau_sum / self.substeps if self.substeps > 1 else tau_sum
        # speed and joint limits on the dynamic joints
        fast, out = [], []
        q_min, q_max = self._q_min, self._q_max
        for j in range(n):
            if effort[j] and abs(vs[j]) > v_max[j]:
                vs[j] = math.copysign(v_max[j], vs[j])
                fast.append(j)
            if not q_min[j] <= qs[j] <= q_max[j]:
                qs[j] = min(max(qs[j], q_min[j]), q_max[j])
                vs[j] = 0.0
                out.append(j)
        if fast:
            limited.append(_limit("speed", fast))
        if out:
            limited.append(_limit("position", out))
        collision = self.guard.step(q0, qs) if self.guard is not None else None
        self.q, self.v = np.array(qs), np.array(vs)
        self.tick += 1
        return StepReport(limited, collision)

    def _pattern(self, interface: list[int]) -> tuple[list[bool], list[int]]:
        """Per joint whether it is torque-driven, and the kinematic joints, of an interface
        list (cached: a law drives the same joints tick after tick)."""
        key = tuple(interface)
        pattern = self._patterns.get(key)
        if pattern is None:
            if not all(kind in _KINDS for kind in interface):
                raise CommandError(f"command interfaces must be {POSITION}, {VELOCITY} or {EFFORT}, got {interface}")
            effort = [kind == EFFORT for kind in interface]
            pattern = self._patterns[key] = (effort, [j for j, e in enumerate(effort) if not e])
        return pattern


_KINDS = (POSITION, VELOCITY, EFFORT)
TORQUE_LIMIT = "torque"  # a StepReport's (and /plant/status's limits) name for a torque-saturated joint


def _limit(kind: str, joints: list[int]) -> str:
    """A StepReport entry: the limit and the joints (1-based) that hit it."""
    return kind + ":" + ",".join(str(j + 1) for j in joints)


class Gripper:
    """Closes on the part whose top face the tool is within `reach` of, else on air.

    The parts stand in the input tray until gripped; released, a part stays where it was let go.
    """

    def __init__(self, robot: Robot, payload: float | Load, reach: float = 0.002, parts: int | None = None,
                 part_masses=()):
        """payload: every part's load data, or its mass (the configured cylinder's shape);
        parts: how many stand in the input tray (the config's count unless given);
        part_masses: the first parts' own masses, each the configured cylinder, 0 for the payload."""
        if not isinstance(payload, Load):
            if not np.isfinite(payload) or payload <= 0:
                raise ValueError(f"payload_mass must be a positive number of kg, got {payload}")
            payload = robot.params.payload.load(payload)
        self.robot = robot
        self.grip_poses = Scene.start_grip_poses(robot.params, parts)  # of the free parts, tool0 on their tops
        self.loads = [payload.checked()] * len(self.grip_poses)
        for k, mass in enumerate(part_masses):
            if not (np.isfinite(mass) and mass >= 0.0):
                raise ValueError(f"part {k + 1}'s mass must be a positive number of kg (or 0), got {mass}")
            if mass and k >= len(self.loads):
                raise ValueError(f"a mass for part {k + 1}, and only {len(self.loads)} parts in the tray")
            if mass:
                self.loads[k] = robot.params.payload.load(mass)
        self.reach = reach
        self.closed = False
        self.held: int | None = None  # the part in the gripper (its place in the parts' list)

    @property
    def holding(self) -> bool:
        return self.held is not None

    def free_grip_poses(self) -> list[np.ndarray]:
        """Where tool0 would grip each part not in the gripper."""
        return [T for k, T in enumerate(self.grip_poses) if k != self.held]

    def command(self, close: bool, tool_pose: np.ndarray) -> None:
        if close and not self.closed:
            self.closed = True
            gaps = [np.linalg.norm(tool_pose[:3, 3] - T[:3, 3]) for T in self.grip_poses]
            if gaps and min(gaps) <= self.reach:
                self.held = int(np.argmin(gaps))
                self.robot.attach_load(self.loads[self.held])
        elif not close and self.closed:
            if self.held is not None:
                self.grip_poses[self.held] = settled_grip_pose(self.robot.params, tool_pose)
                self.robot.detach_payload()
            self.closed = False
            self.held = None


def pulley_offset(point, centre, axis) -> tuple[float, tuple[float, float, float], float]:
    """A point against the pulley's axis (centre, unit axis; 3-sequences of floats): how far
    along the axis from the centre, the radial vector out to it and its length."""
    (px, py, pz), (ax, ay, az) = centre, axis
    rx, ry, rz = point[0] - px, point[1] - py, point[2] - pz
    along = rx * ax + ry * ay + rz * az
    rx, ry, rz = rx - along * ax, ry - along * ay, rz - along * az
    return along, (rx, ry, rz), math.sqrt(rx * rx + ry * ry + rz * rz)


class PulleyContact:
    """The gripped workpiece (a cylinder on the tool z axis) against the sanding-belt pulley
    (a cylinder along world x): line contact between parallel cylinders, judged at the
    workpiece centre. Normal force k delta + c delta_dot for penetration delta > 0 (never
    pulling), belt friction mu F_n against the sliding velocity (regularized below 1 mm/s so
    it does not chatter at rest). Far from the pulley the kinematics is skipped while the
    joints' travel since the last evaluation, times each joint's lever, cannot have closed
    the gap then measured (as the collision guard does): the same answer, none."""

    SLIP_VELOCITY = 1e-3  # m/s
    GAP_MARGIN = 1e-9  # m: more than the rounding of the kinematics

    def __init__(self, robot: Robot):
        self.robot = robot
        p = robot.params
        pulley = p.cell.pulley
        self.centre = pulley.centre
        self.axis = pulley.axis / np.linalg.norm(pulley.axis)
        self._centre, self._axis = self.centre.tolist(), self.axis.tolist()
        self.half_width = 0.5 * pulley.width
        self.reach = pulley.radius + 0.5 * p.payload.diameter  # axis-to-axis distance at touch
        self.radius = pulley.radius
        self.k = pulley.contact_stiffness
        self.c = pulley.contact_damping
        self.mu = pulley.friction
        self.com_in_tool = p.payload.com_in_tool
        self.half_height = 0.5 * p.payload.height
        centre_in_link6 = robot.tool_in_link6.act(np.asarray(self.com_in_tool, dtype=float))
        self.levers = robot.levers(PAYLOAD_JOINT, float(np.linalg.norm(centre_in_link6)))
        self.far: tuple[list[float], float] | None = None  # (q, gap to the contact region) of the last evaluation
        self.normal_force = 0.0
        self.wrench_tool = np.zeros(6)  # [force; torque] on the workpiece, tool axes, about tool0
        # the external forces Pinocchio takes, one per joint: only body 6's is ever set
        self.fext = pin.StdVec_Force()
        for _ in range(robot.model.njoints):
            self.fext.append(pin.Force.Zero())

    def clear(self) -> None:
        self.normal_force = 0.0
        self.wrench_tool[:] = 0.0

    def update(self, q: np.ndarray, v: np.ndarray) -> object | None:
        """Contact force on body 6 at the state (q, v); None when not touching. Also sets
        normal_force and wrench_tool. The geometry runs on Python floats (numpy's per-call
        cost on 3-vectors is more than the arithmetic); the frames on Pinocchio."""
        self.clear()
        q_now = q.tolist()
        if self.far is not None:
            q_far, gap = self.far
            if sum(map(mul, self.levers, map(abs, map(sub, q_now, q_far)))) < gap:
                return None
        model, data, frame = self.robot.model, self.robot.data, self.robot.tool_id
        pin.forwardKinematics(model, data, q, v)
        tool = pin.updateFramePlacement(model, data, frame)
        cx, cy, cz = tool.act(self.com_in_tool).tolist()
        (px, py, pz), (ax, ay, az) = self._centre, self._axis
        along, (rx, ry, rz), dist = pulley_offset((cx, cy, cz), self._centre, self._axis)
        overlap = self.half_width + self.half_height - abs(along)
        delta = self.reach - dist
        # the centre's distance from the region where it touches (1-Lipschitz in its position)
        gap = max(-delta, -overlap) - self.GAP_MARGIN
        self.far = (q_now, gap) if gap > 0.0 else None
        if delta <= 0.0 or overlap <= 0.0 or dist < 1e-9:
            return None
        nx, ny, nz = rx / dist, ry / dist, rz / dist  # from the pulley axis out to the workpiece
        twist = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        (vx, vy, vz), (wx, wy, wz) = twist.linear.tolist(), twist.angular.tolist()
        tx, ty, tz = tool.translation.tolist()
        # the workpiece centre's velocity: v + w x (c - t)
        dx, dy, dz = cx - tx, cy - ty, cz - tz
        v_normal = (vx + wy * dz - wz * dy) * nx + (vy + wz * dx - wx * dz) * ny + (vz + wx * dy - wy * dx) * nz
        f_n = max(0.0, self.k * delta - self.c * v_normal)
        # the contact point on the pulley surface, and its velocity as a point of the workpiece
        sx, sy, sz = px + along * ax + self.radius * nx, py + along * ay + self.radius * ny, pz + along * az + (
            self.radius * nz)
        dx, dy, dz = sx - tx, sy - ty, sz - tz
        ux, uy, uz = vx + wy * dz - wz * dy, vy + wz * dx - wx * dz, vz + wx * dy - wy * dx
        u_n = ux * nx + uy * ny + uz * nz
        ux, uy, uz = ux - u_n * nx, uy - u_n * ny, uz - u_n * nz  # slip
        friction = -self.mu * f_n / max(math.sqrt(ux * ux + uy * uy + uz * uz), self.SLIP_VELOCITY)
        fx, fy, fz = f_n * nx + friction * ux, f_n * ny + friction * uy, f_n * nz + friction * uz
        # the force at the contact point as a wrench about the world origin, then in the tool's
        # and joint 6's frames (Pinocchio wants the latter, about the joint's origin)
        world = pin.Force(np.array([fx, fy, fz]), np.array([sy * fz - sz * fy, sz * fx - sx * fz, sx * fy - sy * fx]))
        self.normal_force = f_n
        self.wrench_tool[:] = tool.actInv(world).vector
        self.fext[6] = data.oMi[6].actInv(world)
        return self.fext
