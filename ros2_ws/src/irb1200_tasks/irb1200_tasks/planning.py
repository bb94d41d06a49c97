"""Task planning (no ROS): joint references for every task from the current joints.

Every plan is checked before it is used: joint limits, and speeds below `speed_margin` of
the limits. An unreachable pose or a plan that breaks a limit raises PlanError. Collisions
are checked where the segments are made (tasks.Context.move), against `scene`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from irb1200_description import trajectory as tr
from irb1200_description.kinematics import IKError, rotation_error
from irb1200_description.load import Load
from irb1200_description.model import Robot
from irb1200_description.scene import Scene


class PlanError(ValueError):
    """A task that cannot be planned from here (unreachable, limits)."""


@dataclass(frozen=True, eq=False)
class Fastest:
    """A free-space segment's timing, given where a duration would be: time-optimal
    (irb1200_description.time_optimal) under the joints' speed and acceleration limits at
    `speed_scale` and the torques with `load` (what the arm carries; None: nothing)."""

    speed_scale: float
    load: Load | None = None

    def _key(self) -> tuple:
        return self.speed_scale, None if self.load is None else self.load.vector().tobytes()

    # equal and hashed by value (a Load holds arrays): a plan is cached by its arguments
    def __eq__(self, other) -> bool:
        return isinstance(other, Fastest) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


def translate_tool(T: np.ndarray, dz: float) -> np.ndarray:
    """T * Trans_z(dz): move along the tool's own z axis."""
    out = T.copy()
    out[:3, 3] += dz * T[:3, 2]
    return out


class Planner:
    def __init__(self, robot: Robot):
        self.robot = robot
        self.scene = Scene(robot)
        p = robot.params
        self.rate = p.tasks.rate
        self.duration = p.tasks.segment_duration
        self.settle = p.tasks.settle_time
        self.margin = p.tasks.speed_margin
        self.r = p.robot
        self.poses = {name: p.pose(name + "_pose") for name in ("pick", "laser", "polish")}
        self.stroke = p.tasks.laser_stroke
        self.excite = p.tasks.excitation
        self.identify = p.tasks.identification
        self._timing = None

    # -- checks --------------------------------------------------------------------
    def check(self, traj: tr.JointTrajectory, what: str) -> tr.JointTrajectory:
        if not np.all(np.isfinite(traj.q)):
            raise PlanError(f"{what}: plan is not finite")
        low = traj.q < self.r.q_min - 1e-9
        high = traj.q > self.r.q_max + 1e-9
        if low.any() or high.any():
            j = int(np.flatnonzero((low | high).any(axis=0))[0])
            raise PlanError(f"{what}: joint {j + 1} would leave its limits")
        speed = np.abs(traj.qd).max(axis=0) / self.r.v_max
        if speed.max() > self.margin:
            j = int(np.argmax(speed))
            raise PlanError(f"{what}: joint {j + 1} would need {100 * speed[j]:.0f}% of its speed limit")
        return traj

    def pose_error(self, q: np.ndarray, T: np.ndarray) -> tuple[float, float]:
        """Tool position (m) and orientation (rad) error at joints q."""
        E = self.robot.kin.fkine(q)
        return float(np.linalg.norm(E[:3, 3] - T[:3, 3])), rotation_error(E[:3, :3], T[:3, :3])

    # -- primitives ----------------------------------------------------------------
    def hold(self, q: np.ndarray, duration: float) -> tr.JointTrajectory:
        t = tr.sample_times(duration, self.rate)
        zeros = np.zeros((len(t), len(q)))
        return tr.JointTrajectory(t, np.tile(q, (len(t), 1)), zeros, zeros.copy())

    def cartesian(self, q0: np.ndarray, T_goal: np.ndarray, duration: float | Fastest, what: str
                  ) -> tr.JointTrajectory:
        """ctraj from the tool pose at q0 to T_goal, followed in joint space; Fastest: the same
        path (sampled over a segment's default duration) timed time-optimally."""
        fastest = isinstance(duration, Fastest)
        try:
            self.robot.ikine(T_goal, q0)  # reject an unreachable goal before the path
            path = tr.ctraj(self.robot.kin.fkine(q0), T_goal, self.duration if fastest else duration, self.rate)
            traj = tr.cartesian_to_joint(self.robot, path, q0)
        except IKError as err:
            raise PlanError(f"{what}: {err}") from err
        if fastest:
            traj = self.timed(what, self.timing.path, traj.q, duration)
        return self.check(traj, what)

    def joint(self, q0: np.ndarray, q1: np.ndarray, duration: float | Fastest | None, what: str
              ) -> tr.JointTrajectory:
        """jtraj, stretched if needed so the quintic's peak speed (1.875 x mean) fits the
        limits; Fastest: the straight joint-space line timed time-optimally."""
        if isinstance(duration, Fastest):
            return self.check(self.timed(what, self.timing.joint, [q0, q1], duration), what)
        needed = float(np.max(1.875 * np.abs(np.asarray(q1) - q0) / (self.margin * self.r.v_max)))
        T = max(duration or self.duration, math.ceil(needed * 10) / 10)
        return self.check(tr.jtraj(q0, q1, T, self.rate), what)

    @property
    def timing(self):
        """The time-optimal parameterization (time_optimal.Toppra), made when first needed:
        toppra and SciPy take a second to import, which a graph that never asks for a Fastest
        timing (the one-part mission, the report) should not wait for."""
        if self._timing is None:
            from irb1200_description.time_optimal import Toppra

            self._timing = Toppra(self.robot)
        return self._timing

    @staticmethod
    def timed(what: str, method, q, fastest: Fastest) -> tr.JointTrajectory:
        try:
            return method(q, fastest.load, fastest.speed_scale)
        except ValueError as err:
            raise PlanError(f"{what}: {err}") from err

    # -- tasks ---------------------------------------------------------------------
    def pick(self, q: np.ndarray, duration: float | None = None, target: np.ndarray | None = None
             ) -> tr.JointTrajectory:
        """A straight line to where tool0 grips the part (`target`; the config's pick pose unless given)."""
        target = self.poses["pick"] if target is None else target
        traj = self.cartesian(q, target, duration or self.duration, "pick")
        return traj.then(self.hold(traj.q[-1], self.settle))

    def above(self, q: np.ndarray, target: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        """A joint path to tool0 `clear_height` straight above `target` (a grip pose on a slot),
        at the IK solution nearest q: where a part is picked from or set down."""
        T = np.array(target, dtype=float)
        T[2, 3] += self.robot.params.tasks.cycle.clear_height
        try:
            q1 = self.robot.ikine(T, q)
        except IKError as err:
            raise PlanError(f"above a slot: {err}") from err
        return self.joint(q, q1, duration, "above a slot")

    def put_down(self, q: np.ndarray, target: np.ndarray, duration: float | Fastest | None = None
                 ) -> tr.JointTrajectory:
        """Straight down to `target` (where tool0 lets a part go), then settle."""
        traj = self.cartesian(q, target, duration or self.duration, "place")
        return traj.then(self.hold(traj.q[-1], self.settle))

    def lift(self, q: np.ndarray, height: float | None = None, duration: float | Fastest | None = None
             ) -> tr.JointTrajectory:
        """Straight up off the desk after the grip (by the pick's lift height and in its time
        unless given), so that nothing later drags the workpiece."""
        cfg = self.robot.params.tasks.pick_lift
        T = self.robot.kin.fkine(q)
        T[2, 3] += cfg.height if height is None else height
        traj = self.cartesian(q, T, duration or (cfg.duration if height is None else self.duration), "pick lift")
        return traj.then(self.hold(traj.q[-1], self.settle))

    def laser_approach(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        """To a pose out along the beam, turned as at the laser, then straight in against the
        beam (turning the workpiece near the laser head would sweep it through the head)."""
        p = self.robot.params
        beam = p.cell.laser.direction
        out = self.poses["laser"].copy()
        out[:3, 3] += p.tasks.laser_standoff * beam / np.linalg.norm(beam)
        traj = self.cartesian(q, out, duration or self.duration, "laser approach")
        traj = traj.then(self.cartesian(traj.q[-1], self.poses["laser"], duration or self.duration, "laser approach"))
        return traj.then(self.hold(traj.q[-1], self.settle))

    def laser_strokes(self, q: np.ndarray, duration: float | None = None) -> list[tr.JointTrajectory]:
        """Along tool -z by the stroke and back, joint 6 turning a full turn and back.

        The turn's direction comes from joint 6's range: +2 pi where it fits, else -2 pi."""
        duration = duration or self.duration
        T_start = self.robot.kin.fkine(q)
        T_end = translate_tool(T_start, -self.stroke)
        out_path = self.cartesian(q, T_end, duration, "laser stroke")
        back_path = self.cartesian(out_path.q[-1], T_start, duration, "laser stroke back")
        s, sd, sdd = tr.trapezoidal(duration, out_path.t)
        for turn in (2 * math.pi, -2 * math.pi):
            q6 = out_path.q[:, 5] + turn * s
            if q6.min() >= self.r.q_min[5] and q6.max() <= self.r.q_max[5]:
                break
        else:
            raise PlanError("laser stroke: joint 6 has no room for a full turn either way")
        strokes = []
        for traj, sign in ((out_path, 1.0), (back_path, -1.0)):
            # back: the turn unwinds along the same time law (s runs 0 -> 1 again)
            offset = turn * (s if sign > 0 else 1.0 - s)
            traj.q[:, 5] += offset
            traj.qd[:, 5] += sign * turn * sd
            traj.qdd[:, 5] += sign * turn * sdd
            strokes.append(self.check(traj, "laser stroke"))
        return strokes

    def excitation(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        """Identification motion: joints 2, 3 and 5 swing A sin^2(pi k t / T) with k = 1, 2, 3
        (rest to rest, distinct frequencies so the samples span the payload's effect); the
        configured signs lift the workpiece off the desk."""
        T = duration or self.excite.duration
        t = tr.sample_times(T, self.rate)
        traj = self.hold(q, T)
        for excited in self.excite.joints:
            j, amplitude, w = excited.joint - 1, excited.amplitude, np.pi * excited.half_periods / T
            traj.q[:, j] += amplitude * np.sin(w * t) ** 2
            traj.qd[:, j] = amplitude * w * np.sin(2 * w * t)
            traj.qdd[:, j] = 2 * amplitude * w * w * np.cos(2 * w * t)
        return self.check(traj, "payload excitation")

    def identification_pose(self, q: np.ndarray, duration: float | Fastest | None = None, turned: bool = False
                            ) -> tr.JointTrajectory:
        """From q to the load identification's pose (config `identification.pose_deg`); `turned`:
        with joint 6 turned as the identification leaves it."""
        cfg = self.identify
        pose = np.radians(cfg.pose_deg)
        if turned:
            pose[5] += math.radians(cfg.turn.angle_deg)
        return self.joint(q, pose, duration or cfg.approach_time, "identification pose")

    def identification(self, q: np.ndarray) -> tuple[tr.JointTrajectory, float]:
        """The full load identification's motion from q and its condition number. Every joint
        moves by two terms a sin^3(pi k t / T) (periodic excitation that starts and ends at rest
        with zero acceleration, so a smoothed derivative has no corner to miss), in two
        configurations of joint 6 (q6, then q6 + turn, as ABB's LoadIdentify turns axis 6).
        Among `candidates` seeded random choices of amplitudes and half-period counts within the
        limits, the one whose stacked payload regressor (10 columns, each scaled to unit norm)
        has the smallest condition number: the parameters are then identified with the least
        amplification of the noise."""
        cfg = self.identify
        T = cfg.duration
        amplitudes = cfg.amplitudes
        harmonics = list(cfg.harmonics)
        turn = math.radians(cfg.turn.angle_deg)
        rng = np.random.default_rng(cfg.seed)
        best: tuple[float, tr.JointTrajectory] | None = None
        for _ in range(cfg.candidates):
            counts = [rng.choice(np.arange(1, k + 1), 2, replace=False) for k in harmonics]
            amps = [a * rng.uniform(-1.0, 1.0, 2) for a in amplitudes]
            turned = q.copy()
            turned[5] += turn
            try:
                traj = self.check(
                    self.excitation_terms(q, T, amps, counts)
                    .then(tr.jtraj(q, turned, cfg.turn.duration, self.rate))
                    .then(self.excitation_terms(turned, T, amps, counts)),
                    "load identification",
                )
            except PlanError:
                continue  # this draw leaves a limit: the next one
            cond = self.regressor_condition(traj)
            if best is None or cond < best[0]:
                best = (cond, traj)
        if best is None:
            raise PlanError("load identification: no candidate motion stays within the limits")
        return best[1], best[0]

    def excitation_terms(self, q: np.ndarray, T: float, amplitudes, counts) -> tr.JointTrajectory:
        """q plus, per joint, the terms a sin^3(pi k t / T) with their analytic derivatives."""
        t = tr.sample_times(T, self.rate)
        traj = self.hold(q, T)
        for j, (amps, ks) in enumerate(zip(amplitudes, counts, strict=True)):
            for a, k in zip(amps, ks, strict=True):
                w = math.pi * float(k) / T
                s, c = np.sin(w * t), np.cos(w * t)
                traj.q[:, j] += a * s**3
                traj.qd[:, j] += 3.0 * a * w * s * s * c
                traj.qdd[:, j] += 3.0 * a * w * w * s * (2.0 * c * c - s * s)
        return traj

    def regressor_condition(self, traj: tr.JointTrajectory, every: int = 20) -> float:
        """Condition number of the payload regressor stacked over every `every`th sample, its
        columns scaled to unit norm (the parameters' units then do not matter)."""
        rows = [self.robot.payload_regressor(traj.q[k], traj.qd[k], traj.qdd[k]) for k in range(0, len(traj), every)]
        A = np.vstack(rows)
        norms = np.linalg.norm(A, axis=0)
        if (norms == 0.0).any():
            return math.inf
        return float(np.linalg.cond(A / norms))

    # -- polishing -----------------------------------------------------------------
    def polish_geometry(self):
        """The tool pose whose workpiece centre sits at angle theta on a circle of radius r
        around the pulley axis (theta = 0 is g_polish's contact direction), orientation fixed."""
        p = self.robot.params
        T_polish = self.poses["polish"]
        R = T_polish[:3, :3]
        com = p.payload.com_in_tool
        centre = p.cell.pulley.centre
        axis = p.cell.pulley.axis
        axis = axis / np.linalg.norm(axis)
        rel = T_polish[:3, 3] + R @ com - centre
        u0 = rel - (rel @ axis) * axis
        u0 /= np.linalg.norm(u0)
        w0 = np.cross(axis, u0)
        along = centre + (rel @ axis) * axis

        def pose(theta: float, r: float) -> np.ndarray:
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = along + r * (np.cos(theta) * u0 + np.sin(theta) * w0) - R @ com
            return T

        def normal(theta: float) -> np.ndarray:
            return np.cos(theta) * u0 + np.sin(theta) * w0

        return pose, normal, u0, w0, along

    def polish_reach(self) -> float:
        """Centre-to-axis distance at which the workpiece touches the pulley."""
        p = self.robot.params
        return p.cell.pulley.radius + 0.5 * p.payload.diameter

    def polish_radius(self) -> float:
        """Centre-to-axis distance under the polishing force: touching distance minus F / k."""
        p = self.robot.params
        return self.polish_reach() - p.tasks.polish.force / p.cell.pulley.contact_stiffness

    def polish_approach(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        pose, *_ = self.polish_geometry()
        cfg = self.robot.params.tasks.polish
        T = pose(0.0, self.polish_reach() + cfg.standoff)
        # a straight line from the laser would cut through the pulley: come in from the side,
        # along the pulley axis, the workpiece clear of the pulley's width until the last leg
        axis = self.robot.params.cell.pulley.axis
        aside = T.copy()
        aside[:3, 3] -= cfg.side_entry * axis / np.linalg.norm(axis)
        # first straight down (or up) to the pulley's height, turning nothing: from the laser,
        # turning the workpiece at the laser's height would swing it through the laser head
        level = self.robot.kin.fkine(q)
        legs = [aside, T]
        if abs(level[2, 3] - aside[2, 3]) > 1e-6:
            level[2, 3] = aside[2, 3]
            legs.insert(0, level)
        traj = self.cartesian(q, legs[0], duration or self.duration, "polish approach")
        for leg in legs[1:]:
            traj = traj.then(self.cartesian(traj.q[-1], leg, duration or self.duration, "polish approach"))
        return traj.then(self.hold(traj.q[-1], self.settle))

    def polish_sweep(self, q: np.ndarray) -> tr.JointTrajectory:
        """Hold (the controller approaches and presses), then the workpiece centre slides on the
        circle 0 -> -arc -> +arc -> 0 (quintic in angle), then hold while the force ramps down."""
        pose, normal, u0, w0, _ = self.polish_geometry()
        cfg = self.robot.params.tasks.polish
        r = self.polish_radius()
        arc = np.radians(cfg.arc_deg)
        # the reference glides from the standoff onto the circle, where the force control
        # will put the workpiece (the law does not track the normal; the wrist does)
        q_on = self.robot.ikine(pose(0.0, r), q)
        out = tr.jtraj(q, q_on, cfg.approach_time, self.rate)
        angles = (0.0, -arc, arc, 0.0)
        for (a0, a1), T in zip(zip(angles[:-1], angles[1:], strict=True), cfg.sweep_durations, strict=True):
            t = tr.sample_times(float(T), self.rate)
            s, sd, sdd = tr.quintic(float(T), t)
            theta, thd, thdd = a0 + (a1 - a0) * s, (a1 - a0) * sd, (a1 - a0) * sdd
            poses = np.array([pose(th, r) for th in theta])
            tangent = np.array([-np.sin(th) * u0 + np.cos(th) * w0 for th in theta])
            radial = np.array([normal(th) for th in theta])
            lin_v = r * thd[:, None] * tangent
            lin_a = r * (thdd[:, None] * tangent - (thd**2)[:, None] * radial)
            zeros = np.zeros_like(lin_v)
            path = tr.CartesianPath(t, poses, np.hstack([lin_v, zeros]), np.hstack([lin_a, zeros]))
            try:
                seg = tr.cartesian_to_joint(self.robot, path, q_on)
            except IKError as err:
                raise PlanError(f"polish sweep: {err}") from err
            out = out.then(seg)
            q_on = seg.q[-1]
        # the tail: the force ramps down; over its last `release_time` the reference leaves the
        # belt along the normal to the standoff, so the next segment starts clear of it
        release = cfg.release_time
        out = out.then(self.hold(q_on, cfg.tail_time - release))
        T_off = pose(0.0, self.polish_reach() + cfg.standoff)
        path = tr.ctraj(self.robot.kin.fkine(q_on), T_off, release, self.rate)
        try:
            out = out.then(tr.cartesian_to_joint(self.robot, path, q_on))
        except IKError as err:
            raise PlanError(f"polish sweep: {err}") from err
        return self.check(out, "polish sweep")

    def polish_retract(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        """Away from the belt along the contact normal, then out along the pulley axis the way
        the approach came in, rising by `exit_rise` (the wrist is wound up here: the way home
        unwinds it, and needs the room)."""
        pose, normal, *_ = self.polish_geometry()
        cfg = self.robot.params.tasks.polish
        T = self.robot.kin.fkine(q)
        T[:3, 3] += cfg.retract * normal(0.0)
        traj = self.cartesian(q, T, duration or self.duration, "polish retract")
        axis = self.robot.params.cell.pulley.axis
        T[:3, 3] -= cfg.side_entry * axis / np.linalg.norm(axis)
        T[2, 3] += cfg.exit_rise
        return traj.then(self.cartesian(traj.q[-1], T, duration or self.duration, "polish retract"))

    def home(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        return self.joint(q, np.zeros_like(q), duration, "home")

    def move_joints(self, q: np.ndarray, joints, duration: float | None = None) -> tr.JointTrajectory:
        return self.joint(q, np.asarray(joints, dtype=float), duration, "move")

    def move_pose(self, q: np.ndarray, pose, path: str, duration: float | None = None) -> tr.JointTrajectory:
        """tool0 to pose = (position, quaternion x y z w) in the base frame: a joint path to the
        IK solution nearest q, or a straight line (ctraj)."""
        position, (x, y, z, w) = pose
        T = np.eye(4)
        T[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
        T[:3, 3] = position
        if path == "line":
            return self.cartesian(q, T, duration or self.duration, "move")
        try:
            q1 = self.robot.ikine(T, q)
        except IKError as err:
            raise PlanError(f"move: {err}") from err
        return self.joint(q, q1, duration, "move")
