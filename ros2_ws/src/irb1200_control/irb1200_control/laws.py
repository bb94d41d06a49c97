"""Joint control laws and the controller core (no ROS).

Laws (docs/design.md §5), chosen per trajectory segment:
- angle:  position command q_d (the report's joint angle control),
- rate:   velocity command v = -k (q - q_d) [+ qd_d if feed-forward is on],
- torque: computed torque tau = M(q)(qdd_d - K_d (qd - qd_d) - K_p (q - q_d)) + C qd + g on the
          first `torque_joints` joints, the rest position-driven; evaluated as one RNEA call
          with the wrist's reference acceleration, so the coupling of the driven joints is in.
- hybrid: position/force control of the workpiece centre against the pulley (report eq. 39 in
          operational-space form). Joints 1-3 by torque, the wrist position-driven on its
          reference (it holds the tool orientation; the tiny wrist inertias make torque
          control there all noise and no benefit). Along the contact normal n (from the
          pulley axis, known from the cell, to the workpiece centre): the distance from the
          axis follows a ramp towards the pulley at `approach_speed` (kp, kd) until the
          measured force passes `contact_threshold`, then force control, f = F_d +
          force_kp e_F + force_ki int e_F (a pull as well as a push: a load the model lacks
          may press harder than F_d), with damping; the reference force ramps from contact
          to `force_reference` over `force_ramp` and back to zero over the segment's last
          `force_ramp`. In the tangent plane: Cartesian computed torque (kp, kd) on the
          reference path; the measured tangential (friction) force is cancelled. Feedback:
          quantized angles and the wrist F/T wrench.
Feedback is the quantized angle only (and the F/T wrench for hybrid); velocity comes from
`state_estimation`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace

import numpy as np
import pinocchio as pin
from irb1200_description import trajectory as tr
from irb1200_description.model import Robot

from .law_names import LAWS
from .plant import EFFORT, POSITION, VELOCITY, Command, pulley_offset
from .state_estimation import make_estimator


@dataclass(frozen=True)
class Gains:
    law: str = "angle"
    rate_gain: float = 60.0  # 1/s
    rate_feedforward: bool = False
    kp: float = 2500.0  # 1/s^2
    kd: float = 100.0  # 1/s (kd^2 = 4 kp: critically damped)
    torque_joints: int = 3
    force_reference: float = 0.0  # N pressing along the contact normal (hybrid law)
    force_ramp: float = 0.2  # s
    force_kp: float = 2.0
    force_ki: float = 30.0  # 1/s
    normal_damping: float = 40.0  # 1/s
    approach_speed: float = 0.005  # m/s
    contact_threshold: float = 0.2  # N

    def validated(self) -> Gains:
        if self.law not in LAWS:
            raise ValueError(f"unknown controller {self.law!r} (one of {', '.join(LAWS)})")
        for name in ("rate_gain", "kp", "kd", "force_ramp", "force_kp", "force_ki", "normal_damping",
                     "approach_speed", "contact_threshold"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 < value < 1e6):
                raise ValueError(f"{name} must be a positive finite number below 1e6, got {value}")
        if not (np.isfinite(self.force_reference) and 0.0 <= self.force_reference <= 100.0):
            raise ValueError(f"force_reference must be in [0, 100] N, got {self.force_reference}")
        if self.torque_joints not in (3, 6):
            raise ValueError(f"torque_joints must be 3 or 6, got {self.torque_joints}")
        return self

    def with_(self, **changes) -> Gains:
        return replace(self, **changes).validated()


def default_gains(params) -> Gains:
    """The joint controller's gains before any is set: the class defaults, pressing with the
    config's polishing force."""
    return Gains(force_reference=params.tasks.polish.force)


GAIN_NAMES = tuple(f.name for f in fields(Gains))  # the controller's parameters
SEGMENT_GAINS = "segment_gains"  # the controller's parameter in which a segment names its own gains


def named_gains(text: str) -> dict:
    """The gains a segment names, from their JSON text (the controller's `segment_gains`):
    an object of gain names and values of the gain's own type; ValueError naming what is not."""
    try:
        named = json.loads(text)
    except ValueError as err:
        raise ValueError(f"{SEGMENT_GAINS} is not JSON: {err}") from None
    if not isinstance(named, dict):
        raise ValueError(f"{SEGMENT_GAINS} must be a JSON object of gains, got {text[:40]!r}")
    kinds = {f.name: type(f.default) for f in fields(Gains)}
    for name, value in named.items():
        kind = kinds.get(name)
        if kind is None:
            raise ValueError(f"{SEGMENT_GAINS}: {name!r} is no gain (gains: {', '.join(GAIN_NAMES)})")
        fits = isinstance(value, kind) or (kind is float and isinstance(value, int))
        if not fits or (kind is not bool and isinstance(value, bool)):
            raise ValueError(f"{SEGMENT_GAINS}: {name} must be of type {kind.__name__}, got {value!r}")
        if kind is float:
            named[name] = float(value)
    return named


@dataclass
class Reference:
    """A joint trajectory segment: samples every dt from tick `start`."""

    start: int
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    gains: Gains

    @property
    def end(self) -> int:
        return self.start + len(self.q) - 1

    def covers(self, tick: int) -> bool:
        return self.start <= tick <= self.end


class JointController:
    """Answers each measured state (tick, quantized q) with a command for that tick."""

    def __init__(self, robot: Robot, dt: float, estimator: str = "observer", bandwidth: float = 150.0):
        self.robot = robot
        self.hybrid = HybridForceLaw(robot, dt)
        self.wrench = np.zeros(6)  # the latest F/T reading: contact wrench in tool axes
        self.n = robot.n
        self.dt = dt
        self.estimator = make_estimator(estimator, self.n, dt, bandwidth)
        self.reference: Reference | None = None
        self.q_pred = np.zeros(self.n)  # prediction for the next tick, from the command sent
        self.v_pred = np.zeros(self.n)
        self.q_prior = np.zeros(self.n)  # that prediction for the current tick, before correction
        self.last_tick: int | None = None
        self.q_hat = np.zeros(self.n)
        self.v_hat = np.zeros(self.n)
        self._interface_arrays: dict[int, np.ndarray] = {}

    def stop(self, stop_time: float, hold_time: float, issued: int | None = None) -> bool:
        """Bring the running reference to rest from the last observed tick on, under the same
        law and gains, so the arm's tracking carries straight on into the deceleration; then
        hold. A stop `issued` at an earlier tick is at rest stop_time after that tick (over 2
        ticks at least). False (and no reference) when nothing was running."""
        ref, tick = self.reference, self.last_tick
        if tick is None or ref is None or not ref.covers(tick):
            self.reference = None
            return False
        if issued is not None:
            stop_time = max(stop_time - (tick - issued) * self.dt, 2 * self.dt)
        i = tick - ref.start
        traj = tr.stop(ref.q[i], ref.qd[i], stop_time, hold_time, 1.0 / self.dt)
        self.reference = Reference(tick, traj.q, traj.qd, traj.qdd, ref.gains)
        return True

    def set_reference(self, ref: Reference) -> None:
        self.hybrid.reset()
        if ref.q.shape[1] != self.n or not (np.isfinite(ref.q).all() and np.isfinite(ref.qd).all()
                                            and np.isfinite(ref.qdd).all()):
            raise ValueError("reference must hold finite positions, velocities and accelerations for every joint")
        self.reference = ref

    def observe(self, tick: int, y: np.ndarray) -> None:
        """Feed the measurement of `tick` (once per tick)."""
        if self.last_tick is not None and tick == self.last_tick:
            return
        continuous = self.last_tick is not None and tick == self.last_tick + 1
        if not continuous:
            # first sample, or ticks this node never heard (the plant braked meanwhile): at rest
            self.estimator.started = False
        self.q_prior[:] = self.q_pred if continuous else y
        self.q_hat, self.v_hat = self.estimator.update(y, self.q_pred, self.v_pred)
        self.last_tick = tick

    def command(self, tick: int) -> Command | None:
        """The command for the observed tick, or None when no reference covers it (hold)."""
        ref = self.reference
        if ref is None or not ref.covers(tick):
            # predict rest: the plant pauses, nothing moves
            self.q_pred[:] = self.q_hat
            self.v_pred[:] = self.v_hat
            return None
        k = tick - ref.start
        q_d, qd_d, qdd_d = ref.q[k], ref.qd[k], ref.qdd[k]
        # a position command is reached at the end of the tick: send the next sample
        q_next = ref.q[min(k + 1, len(ref.q) - 1)]
        g = ref.gains
        q, v, dt = self.q_hat, self.v_hat, self.dt
        # a position-driven joint is where it was last sent (q_prior): its speed is exact
        if g.law == "angle":
            self.q_pred[:] = q_next
            self.v_pred[:] = (q_next - self.q_prior) / dt
            return Command(np.full(self.n, POSITION), q_next.copy())
        if g.law == "rate":
            v_cmd = -g.rate_gain * (q - q_d)
            if g.rate_feedforward:
                v_cmd += qd_d
            self.q_pred[:] = q + v_cmd * dt
            self.v_pred[:] = v_cmd
            return Command(np.full(self.n, VELOCITY), v_cmd)
        if g.law == "hybrid":
            qdd = self.hybrid.acceleration(q, v, ref, k, self.wrench, g)
            return self._effort_command(3, self.hybrid.torque(q, v, qdd).tolist(), qdd.tolist(), q_next.tolist())
        # computed torque on the first m joints, the others position-driven at q_d
        m = g.torque_joints
        kp, kd = g.kp, g.kd
        q_l, v_l = q.tolist(), v.tolist()
        q_d, qd_d, qdd_d = q_d.tolist(), qd_d.tolist(), qdd_d.tolist()
        a = [qdd_d[j] - kd * (v_l[j] - qd_d[j]) - kp * (q_l[j] - q_d[j]) for j in range(m)] + qdd_d[m:]
        # the wrist follows its reference exactly: use it rather than the noisy estimate
        tau = pin.rnea(self.robot.model, self.robot.data, np.array(q_l[:m] + q_d[m:]), np.array(v_l[:m] + qd_d[m:]),
                       np.array(a))
        return self._effort_command(m, tau.tolist(), a, q_next.tolist())

    def _effort_command(self, m: int, tau: list[float], a: list[float], q_next: list[float]) -> Command:
        """Torque tau on the first m joints (accelerating them at a), the others sent to
        q_next; predicts the next tick from it. On Python floats: numpy's per-call cost on
        slices of a 6-vector is more than the arithmetic."""
        dt = self.dt
        q, v, q_prior = self.q_hat.tolist(), self.v_hat.tolist(), self.q_prior.tolist()
        half_dt2 = 0.5 * dt * dt
        self.q_pred[:] = [q[j] + v[j] * dt + half_dt2 * a[j] for j in range(m)] + q_next[m:]
        self.v_pred[:] = [v[j] + a[j] * dt for j in range(m)] + [
            (q_next[j] - q_prior[j]) / dt for j in range(m, self.n)]
        return Command(self._interfaces(m), np.array(tau[:m] + q_next[m:]))

    def _interfaces(self, m: int) -> np.ndarray:
        """EFFORT on the first m joints, POSITION on the others (cached, read-only)."""
        interface = self._interface_arrays.get(m)
        if interface is None:
            interface = self._interface_arrays[m] = np.array([EFFORT] * m + [POSITION] * (self.n - m))
            interface.flags.writeable = False
        return interface


class HybridForceLaw:
    """The hybrid position/force law (see the module doc); state: contact flag, force integral.

    The workpiece centre is a frame of its own on a kinematic copy of the arm's model (the
    payload's inertia does not matter to kinematics): Pinocchio gives its position, velocity,
    Jacobian and classical acceleration directly; the 3-vector arithmetic runs on Python floats."""

    def __init__(self, robot: Robot, dt: float):
        self.robot = robot
        self.dt = dt
        p = robot.params
        self.pulley_centre = p.cell.pulley.centre.tolist()
        axis = p.cell.pulley.axis
        self.pulley_axis = (axis / np.linalg.norm(axis)).tolist()
        # in contact, the normal speed is -dF/dt / contact_stiffness
        self.contact_stiffness = p.cell.pulley.contact_stiffness
        self.model = pin.Model(robot.model)
        tool = self.model.frames[robot.tool_id]
        centre = tool.placement * pin.SE3(np.eye(3), np.asarray(p.payload.com_in_tool, dtype=float))
        self.frame = self.model.addFrame(
            pin.Frame("workpiece_centre", tool.parentJoint, robot.tool_id, centre, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self._zero = np.zeros(robot.n)
        self.reset()

    def reset(self) -> None:
        self.contact_tick: int | None = None
        self.approach_distance: float | None = None  # the ramp's distance from the pulley axis, m
        self.approach_effort = 0.0  # the approach's mean feedback acceleration along the normal, m/s^2
        self.contact_force = 0.0
        self.integral = 0.0
        self.push = 0.0  # the force the robot presses with, N (for the torque)
        self.tangential = np.zeros(3)  # the measured friction it cancels, world axes
        self.normal = np.zeros(3)
        self.J = np.zeros((3, 6))
        self.last_force: float | None = None

    def centre_motion(self, q, v, qdd):
        """Workpiece centre at (q, v, qdd): its placement (pin.SE3), velocity and classical
        acceleration (world axes, 3-vectors); qdd = 0 gives the drift acceleration."""
        model, data, frame = self.model, self.data, self.frame
        pin.forwardKinematics(model, data, q, v, qdd)
        placement = pin.updateFramePlacement(model, data, frame)
        velocity = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
        acceleration = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
        return placement, velocity, acceleration

    def centre_jacobian(self) -> np.ndarray:
        """The centre's Jacobian (3 x 6, world axes) at the q of the last centre_motion."""
        pin.computeJointJacobians(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.frame, pin.LOCAL_WORLD_ALIGNED)[:3]

    def force_reference(self, k: int, ref: Reference, g: Gains) -> tuple[float, float, float]:
        """F_d, its rate and the curvature to feed forward: smoothstep ramps up from the contact
        force and down to zero. Only the rise's curvature: fed the fall's, the law would set the
        workpiece down at rest at the sweep's last tick, touching the belt into the release;
        the force loop's lag on the fall leaves it moving off."""
        ramp = g.force_ramp
        t_up = (k - self.contact_tick) * self.dt
        t_down = (len(ref.q) - 1 - k) * self.dt
        up, up_rate, up_accel = _smoothstep(t_up / ramp)
        down, down_rate, _ = _smoothstep(t_down / ramp)
        rise = self.contact_force + (g.force_reference - self.contact_force) * up
        fall = g.force_reference * down
        if rise <= fall:
            span = g.force_reference - self.contact_force
            return rise, span * up_rate / ramp, span * up_accel / (ramp * ramp)
        return fall, -g.force_reference * down_rate / ramp, 0.0

    def acceleration(self, q, v, ref: Reference, k: int, wrench_tool: np.ndarray, g: Gains) -> np.ndarray:
        placement_d, xd_d, xdd_d = self.centre_motion(ref.q[k], ref.qd[k], ref.qdd[k])
        x_d, xd_d, xdd_d = placement_d.translation.tolist(), xd_d.tolist(), xdd_d.tolist()
        placement, xd, drift = self.centre_motion(q, v, self._zero)
        x, xd, R = placement.translation.tolist(), xd.tolist(), placement.rotation.copy()
        J = self.centre_jacobian()
        _, radial, distance = pulley_offset(x, self.pulley_centre, self.pulley_axis)
        n = [r / distance for r in radial]
        f = (R @ wrench_tool[:3]).tolist()  # measured contact force on the workpiece, world axes
        f_n = f[0] * n[0] + f[1] * n[1] + f[2] * n[2]
        # feed back position errors in the tangent plane only
        a = [xdd_d[i] + g.kd * (xd_d[i] - xd[i]) + g.kp * (x_d[i] - x[i]) for i in range(3)]
        a_n = a[0] * n[0] + a[1] * n[1] + a[2] * n[2]
        a = [a[i] - a_n * n[i] for i in range(3)]
        v_n = xd[0] * n[0] + xd[1] * n[1] + xd[2] * n[2]
        if self.contact_tick is None and f_n > g.contact_threshold:
            self.contact_tick, self.contact_force = k, f_n
        # along the normal only the sliding: on the circle of this distance at the path's speed
        # (the reference's own normal motion, e.g. leaving the belt at the end, is not fed forward:
        # the force decides the normal while touching, and pushing it out would press it back in)
        vd_n = xd_d[0] * n[0] + xd_d[1] * n[1] + xd_d[2] * n[2]
        centripetal = -sum((xd_d[i] - vd_n * n[i]) ** 2 for i in range(3)) / distance
        if self.contact_tick is None:
            # towards the pulley on a distance ramp, not a speed: a load the model lacks
            # (the workpiece unmodelled) then costs a lag of load / kp, not a drift away
            self.approach_distance = distance if self.approach_distance is None else (
                self.approach_distance - g.approach_speed * self.dt)
            feedback = g.kp * (self.approach_distance - distance) + g.kd * (-g.approach_speed - v_n)
            # what holding the ramp takes carries on once in contact: the force loop then starts
            # from the load it was balancing. Averaged over the force ramp's time, not shorter:
            # each encoder step kicks the distance feedback, and the last kick before the
            # touch, carried on, pressed a heavy load in past the force band
            self.approach_effort += self.dt / g.force_ramp * (feedback - self.approach_effort)
            normal = feedback + centripetal
            self.push = 0.0
        else:
            f_d, f_d_rate, f_d_accel = self.force_reference(k, ref, g)
            err = f_d - f_n
            self.integral += err * self.dt
            self.push = f_d + g.force_kp * err + g.force_ki * self.integral
            # the normal speed from the exact force rate while touching (v_n = -dF/dt / k; the
            # encoders' 0.1 deg steps make it far too noisy), from the encoders when not
            touching = f_n > 0.0 and self.last_force is not None and self.last_force > 0.0
            rate = (f_n - self.last_force) / self.dt if touching else -self.contact_stiffness * v_n
            # damp the normal speed relative to the one the force ramp asks for, and press in
            # at the ramp's own acceleration (F = k x): left to the force loop, its curvature
            # is an overshoot at the ramp's end whose size the contact's speed decides
            normal = centripetal + self.approach_effort + (
                g.normal_damping * (rate - f_d_rate) - f_d_accel) / self.contact_stiffness
        self.last_force = f_n
        self.normal = np.array(n)
        self.tangential = np.array([f[i] - f_n * n[i] for i in range(3)])
        self.J = J
        # joints 1-3 make the point's acceleration; the wrist follows its reference
        qdd = ref.qdd[k].copy()
        rhs = np.array([a[i] + normal * n[i] for i in range(3)]) - drift - J[:, 3:] @ qdd[3:]
        qdd[:3] = np.linalg.solve(J[:, :3], rhs)
        return qdd

    def torque(self, q, v, qdd) -> np.ndarray:
        """RNEA for qdd, plus the push along -n, minus the measured friction."""
        tau = pin.rnea(self.robot.model, self.robot.data, q, v, qdd).copy()
        tau += self.J.T @ (-self.push * self.normal - self.tangential)
        return tau


def _smoothstep(x: float) -> tuple[float, float, float]:
    """3x^2 - 2x^3 on [0, 1] (clamped) and its first two derivatives."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x), 6.0 - 12.0 * x
