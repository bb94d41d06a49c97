"""Kinematics of the IRB 1200 from its standard DH table: fkine and closed-form ikine.

Pure numpy. The wrist is spherical (a_4 = a_5 = d_5 = 0), so the inverse kinematics splits
into the wrist centre (joints 1-3: shoulder left/right x elbow up/down) and the wrist
orientation (joints 4-6: flip/no flip) - up to 8 solutions.
"""

from __future__ import annotations

import math

import numpy as np

from .params import RobotParams


class IKError(ValueError):
    """A pose that has no joint solution (out of reach, or only outside the joint limits)."""


def rotz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotz_all(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """rotz over arrays of cosines and sines of the angles: (..., 3, 3)."""
    R = np.zeros(c.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def rotx(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def dh_fixed(alpha: float, a: float, d: float, offset: float) -> np.ndarray:
    """Rot_z(offset) Trans_z(d) Trans_x(a) Rot_x(alpha): the joint-independent part of g_i."""
    T = np.eye(4)
    T[:3, :3] = rotz(offset) @ rotx(alpha)
    T[:3, 3] = rotz(offset) @ np.array([a, 0.0, d])
    return T


def angle_axis(R: np.ndarray) -> tuple[float, np.ndarray]:
    """Rotation angle in [0, pi] and unit axis of a rotation matrix (robust near pi)."""
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    # atan2 keeps full precision near 0, where acos(trace) loses half the digits
    angle = math.atan2(0.5 * np.linalg.norm(w), 0.5 * (np.trace(R) - 1.0))
    if angle < 1e-9:
        return 0.0, np.array([0.0, 0.0, 1.0])
    if math.pi - angle < 1e-6:
        # sin(angle) ~ 0: take the axis from the symmetric part, sign from w
        B = 0.5 * (R + np.eye(3))
        axis = B[np.argmax(np.diag(B))]
        axis = axis / np.linalg.norm(axis)
        if w @ axis < 0:
            axis = -axis
        return angle, axis
    return angle, w / (2.0 * math.sin(angle))


def rotation_error(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad) of the rotation taking R_b to R_a."""
    return angle_axis(R_b.T @ R_a)[0]


def wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap to (-pi, pi]."""
    return -((-np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi)


FOLLOW_ROUNDS = 8  # _follow's rounds before it hands back the prefix it has


class Kinematics:
    """DH forward kinematics and the closed-form inverse of the spherical-wrist arm."""

    def __init__(self, robot: RobotParams):
        self.p = robot
        self.fixed = [dh_fixed(*args) for args in zip(robot.alpha, robot.a, robot.d, robot.offset, strict=True)]
        self._rx = [rotx(alpha) for alpha in robot.alpha]
        a2, a3, d4 = robot.a[1], robot.a[2], robot.d[3]
        # joints 3-4 seen from joint 2: one link of length L3 at angle -beta to x_3
        self.a2 = a2
        self.L3 = math.hypot(a3, d4)
        self.beta = math.atan2(d4, a3)
        self.d1 = robot.d[0]
        self.d6 = robot.d[5]
        if not (robot.a[3] == robot.a[4] == robot.d[4] == 0.0):
            raise ValueError("closed-form ikine needs a spherical wrist (a_4 = a_5 = d_5 = 0)")
        if robot.d[1] != 0.0 or robot.d[2] != 0.0:
            raise ValueError("closed-form ikine assumes no shoulder offset (d_2 = d_3 = 0)")

    # -- forward -----------------------------------------------------------------------
    def fkine_all(self, q: np.ndarray, upto: int = 6) -> list[np.ndarray]:
        """World poses of DH frames 1..upto."""
        T = np.eye(4)
        out = []
        for i in range(upto):
            c, s = math.cos(q[i]), math.sin(q[i])
            X = self.fixed[i]
            G = X.copy()  # Rot_z(theta) X, by rows
            G[0] = c * X[0] - s * X[1]
            G[1] = s * X[0] + c * X[1]
            T = T @ G
            out.append(T)
        return out

    def _rotation_upto(self, q, upto: int) -> np.ndarray:
        """Orientation of DH frame `upto` (3x3 products only: the inner loop of ikine)."""
        R = np.eye(3)
        for i in range(upto):
            th = q[i] + self.p.offset[i]
            c, s = math.cos(th), math.sin(th)
            R = R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ self._rx[i]
        return R

    def fkine(self, q: np.ndarray) -> np.ndarray:
        """Tool (DH frame 6) pose g_EF = g_1 ... g_6 (rotation and origin accumulated link by link)."""
        R = np.eye(3)
        p = np.zeros(3)
        a, d = self.p.a, self.p.d
        for i in range(6):
            th = q[i] + self.p.offset[i]
            c, s = math.cos(th), math.sin(th)
            p = p + R @ np.array([a[i] * c, a[i] * s, d[i]])
            R = R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ self._rx[i]
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = p
        return T

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        return bool(np.all(q >= self.p.q_min - tol) and np.all(q <= self.p.q_max + tol))

    # -- inverse -----------------------------------------------------------------------
    def _arm(self, pw: np.ndarray, q1_hint: float) -> list[tuple[float, float, float]]:
        """Joints 1-3 placing the wrist centre at pw (world)."""
        rho = math.hypot(pw[0], pw[1])
        h = pw[2] - self.d1
        q1_base = math.atan2(pw[1], pw[0]) if rho > 1e-12 else q1_hint
        out = []
        for q1, r in ((q1_base, rho), (wrap(q1_base + math.pi), -rho)):
            c = (r * r + h * h - self.a2**2 - self.L3**2) / (2.0 * self.a2 * self.L3)
            if c > 1.0 + 1e-12 or c < -1.0 - 1e-12:
                continue
            c = min(1.0, max(-1.0, c))
            for psi in (math.acos(c), -math.acos(c)):
                phi2 = math.atan2(h, r) - math.atan2(self.L3 * math.sin(psi), self.a2 + self.L3 * math.cos(psi))
                out.append((float(q1), float(wrap(phi2 - math.pi / 2)), float(wrap(psi + self.beta))))
        return out

    def _wrist(self, R36: np.ndarray, q4_hint: float) -> list[tuple[float, float, float]]:
        """Joints 4-6 for R_36 = Rz(q4) Rx(-pi/2) Rz(q5) Rx(pi/2) Rz(q6)."""
        s5 = math.hypot(R36[0, 2], R36[1, 2])
        c5 = R36[2, 2]
        if s5 < 1e-10:
            # wrist singular: only q4 + q6 (c5 = 1) or q4 - q6 (c5 = -1) is defined
            q4 = q4_hint
            if c5 > 0:
                q6 = math.atan2(R36[1, 0], R36[0, 0]) - q4
                return [(q4, 0.0, float(wrap(q6)))]
            q6 = q4 - math.atan2(R36[1, 0], -R36[0, 0])
            return [(q4, math.pi, float(wrap(q6)))]
        out = []
        for sign in (1.0, -1.0):
            q4 = math.atan2(sign * R36[1, 2], sign * R36[0, 2])
            q5 = math.atan2(sign * s5, c5)
            q6 = math.atan2(sign * R36[2, 1], -sign * R36[2, 0])
            out.append((q4, q5, q6))
        return out

    def ikine_all(self, T: np.ndarray, q_hint: np.ndarray | None = None) -> list[np.ndarray]:
        """Every closed-form solution (angles wrapped to (-pi, pi]), limits not applied."""
        hint = np.zeros(6) if q_hint is None else np.asarray(q_hint, dtype=float)
        R, p = T[:3, :3], T[:3, 3]
        pw = p - self.d6 * R[:, 2]
        sols = []
        for q1, q2, q3 in self._arm(pw, hint[0]):
            R3 = self._rotation_upto((q1, q2, q3), 3)
            for q4, q5, q6 in self._wrist(R3.T @ R, hint[3]):
                sols.append(np.array([q1, q2, q3, q4, q5, q6]))
        return sols

    def nearest_equivalent(self, q: np.ndarray, q_near: np.ndarray) -> np.ndarray | None:
        """Shift each joint by multiples of 2 pi towards q_near within the limits (None if none fits)."""
        shifted, fits = self._nearest_equivalents(np.asarray(q, float)[None], np.asarray(q_near, float))
        return shifted[0] if fits[0] else None

    def _nearest_equivalents(self, qs: np.ndarray, q_near: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For solutions qs (k, 6): each joint's 2 pi-equivalent nearest q_near within the limits,
        and whether every joint of a solution has one."""
        two_pi = 2.0 * np.pi
        k = np.round((q_near - qs) / two_pi)
        cands = qs + two_pi * (k + np.array([-1.0, 0.0, 1.0])[:, None, None])  # (3, k, 6)
        ok = (cands >= self.p.q_min - 1e-9) & (cands <= self.p.q_max + 1e-9)
        dist = np.where(ok, np.abs(cands - q_near), np.inf)
        best = np.argmin(dist, axis=0)
        shifted = np.take_along_axis(cands, best[None], axis=0)[0]
        return shifted, ok.any(axis=0).all(axis=1)

    def ikine_solutions(self, T: np.ndarray, q_near: np.ndarray, raw: list | None = None) -> list[np.ndarray]:
        """All solutions within the joint limits, each the 2 pi-equivalent nearest q_near, nearest first."""
        q_near = np.asarray(q_near, dtype=float)
        raw = self.ikine_all(T, q_near) if raw is None else raw
        if not raw:
            return []
        shifted, fits = self._nearest_equivalents(np.array(raw), q_near)
        shifted = shifted[fits]
        order = np.argsort(np.linalg.norm(shifted - q_near, axis=1), kind="stable")
        return list(shifted[order])

    def ikine(self, T: np.ndarray, q_near: np.ndarray | None = None, tol: float = 1e-9) -> np.ndarray:
        """The solution nearest q_near within the joint limits; IKError if there is none."""
        q_near = np.zeros(6) if q_near is None else np.asarray(q_near, dtype=float)
        if not np.all(np.isfinite(T)) or T.shape != (4, 4):
            raise IKError("target pose must be a finite 4x4 matrix")
        R = T[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise IKError("target rotation is not a proper rotation matrix")
        raw = self.ikine_all(T, q_near)
        if not raw:
            raise IKError(f"target position {np.round(T[:3, 3], 4).tolist()} is out of reach")
        for q in self.ikine_solutions(T, q_near, raw):  # nearest first
            if self._reproduces(q, T, tol):
                return q
        raise IKError(f"target {np.round(T[:3, 3], 4).tolist()} is reachable only outside the joint limits")

    def ikine_path(self, Ts: np.ndarray, q_start: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """ikine along a sampled path, each sample's solution nearest the previous one: what
        repeated ikine calls give, with the branches of every sample computed at once (numpy
        over the path). Samples at a shoulder or wrist singularity, and any that fail, go
        through ikine itself (so the errors are ikine's)."""
        Ts = np.asarray(Ts, dtype=float)
        with np.errstate(invalid="ignore"):  # a bad pose's NaNs: it is not generic, ikine reports it
            raw, valid, generic = self._branches(Ts)
            ok = valid & self._reproduce_all(raw, Ts, tol)
        fast = generic & ok.any(axis=1)
        raw = np.where(ok[..., None], raw, 0.0)  # a branch that does not exist is never chosen
        out = np.empty((len(Ts), 6))
        prev = np.asarray(q_start, dtype=float)
        k = 0
        while k < len(Ts):
            if fast[k]:
                end = k + int(np.argmin(fast[k:])) if not fast[k:].all() else len(Ts)
                done = self._follow(raw[k:end], ok[k:end], prev, out[k:end])
                if done:
                    k += done
                    prev = out[k - 1]
                    continue
            prev = out[k] = self.ikine(Ts[k], prev, tol)
            k += 1
        return out

    def _follow(self, raw: np.ndarray, ok: np.ndarray, q_start: np.ndarray, out: np.ndarray) -> int:
        """The recurrence "each sample's solution is its branch nearest the previous one" over a
        run of samples, all at once. A round guesses every sample's predecessor by following the
        last exact solution's branch (unwrapped), lets every sample choose given its guess (A),
        then given A (B): a sample whose predecessor's B equals its A chose exactly as one at a
        time would, so the prefix that agrees is exact, and it grows by at least one sample a
        round (the smooth path's whole run in one). Writes the solved prefix into out and
        returns its length; it ends early at a sample with no solution nearest its exact
        predecessor (ikine's to decide)."""
        n = len(raw)
        before = np.empty((n, 6))  # the guess of each sample's predecessor's solution
        prev, branch, solved = np.asarray(q_start, dtype=float), None, 0
        for _ in range(FOLLOW_ROUNDS):
            rest = slice(solved, n)
            if branch is None:  # the start has no branch: its successors start from it
                before[rest] = prev
            else:
                step = np.diff(raw[solved - 1:n - 1, branch], axis=0)
                step -= 2.0 * np.pi * np.round(step / (2.0 * np.pi))
                before[solved] = prev
                before[solved + 1:] = prev + np.cumsum(step, axis=0)
            guessed, _, _ = self._nearest_branches(raw[rest], ok[rest], before[rest])
            before[solved + 1:] = guessed[:-1]
            chosen, has, branches = self._nearest_branches(raw[rest], ok[rest], before[rest])
            agree = np.ones(n - solved, dtype=bool)
            agree[1:] = (chosen[:-1] == guessed[:-1]).all(axis=1)
            good = agree & has
            m = n - solved if good.all() else int(np.argmin(good))
            out[solved:solved + m] = chosen[:m]
            if m < n - solved and agree[m]:  # exact predecessor, yet no branch fits: ikine's
                return solved + m
            solved += m
            if solved == n:
                return n
            prev, branch = chosen[m - 1], branches[m - 1]
        return solved

    def _nearest_branches(self, raw: np.ndarray, ok: np.ndarray, prev: np.ndarray) -> tuple[np.ndarray, ...]:
        """For each sample (raw (N, 8, 6), ok (N, 8)): the 2 pi-equivalent of its valid branches
        nearest prev (N, 6) within the limits, the nearest of them first in branch order (as
        ikine_solutions orders), whether it has one, and which branch it is."""
        two_pi = 2.0 * np.pi
        k = np.round((prev[:, None, :] - raw) / two_pi)
        cands = raw + two_pi * (k + np.array([-1.0, 0.0, 1.0])[:, None, None, None])  # (3, N, 8, 6)
        inside = (cands >= self.p.q_min - 1e-9) & (cands <= self.p.q_max + 1e-9)
        dist = np.where(inside, np.abs(cands - prev[:, None, :]), np.inf)
        shifted = raw + two_pi * (k + (np.argmin(dist, axis=0) - 1.0))  # the nearest candidate, as it was made
        usable = ok & inside.any(axis=0).all(axis=2)
        norms = np.where(usable, np.linalg.norm(shifted - prev[:, None, :], axis=2), np.inf)
        best = np.argmin(norms, axis=1)
        return shifted[np.arange(len(raw)), best], usable.any(axis=1), best

    def _branches(self, Ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The 8 closed-form branches of every pose (N, 8, 6) in ikine_all's order, which of
        them exist (N, 8), and which poses are generic (proper, finite, no singularity)."""
        R, p = Ts[:, :3, :3], Ts[:, :3, 3]
        pw = p - self.d6 * R[:, :, 2]
        rho = np.hypot(pw[:, 0], pw[:, 1])
        h = pw[:, 2] - self.d1
        q1_base = np.arctan2(pw[:, 1], pw[:, 0])
        arms, reach = [], []
        for q1, r in ((q1_base, rho), (wrap(q1_base + np.pi), -rho)):
            c = (r * r + h * h - self.a2**2 - self.L3**2) / (2.0 * self.a2 * self.L3)
            inside = (c <= 1.0 + 1e-12) & (c >= -1.0 - 1e-12)
            c = np.clip(c, -1.0, 1.0)
            for psi in (np.arccos(c), -np.arccos(c)):
                phi2 = np.arctan2(h, r) - np.arctan2(self.L3 * np.sin(psi), self.a2 + self.L3 * np.cos(psi))
                arms.append(np.stack([q1, wrap(phi2 - np.pi / 2), wrap(psi + self.beta)], axis=1))
                reach.append(inside)
        arm = np.stack(arms, axis=1)  # (N, 4, 3)
        reachable = np.stack(reach, axis=1)  # (N, 4)
        R36 = np.swapaxes(self._rotations(arm), -1, -2) @ R[:, None]  # (N, 4, 3, 3)
        s5 = np.hypot(R36[..., 0, 2], R36[..., 1, 2])
        c5 = R36[..., 2, 2]
        wrists = [
            np.stack([np.arctan2(sign * R36[..., 1, 2], sign * R36[..., 0, 2]), np.arctan2(sign * s5, c5),
                      np.arctan2(sign * R36[..., 2, 1], -sign * R36[..., 2, 0])], axis=-1)
            for sign in (1.0, -1.0)
        ]
        raw = np.concatenate([np.repeat(arm, 2, axis=1), np.stack(wrists, axis=2).reshape(-1, 8, 3)], axis=2)
        valid = np.repeat(reachable, 2, axis=1)
        proper = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(1, 2)) <= 1e-6
        proper &= np.linalg.det(R) >= 0
        finite = np.isfinite(Ts).all(axis=(1, 2))
        generic = finite & proper & (rho > 1e-12) & ~((s5 < 1e-10) & reachable).any(axis=1)
        return raw, valid, generic

    def _rotations(self, qs: np.ndarray) -> np.ndarray:
        """Orientation of DH frame k for joint angles qs (..., k): _rotation_upto over an array."""
        R = np.broadcast_to(np.eye(3), qs.shape[:-1] + (3, 3))
        for i in range(qs.shape[-1]):
            th = qs[..., i] + self.p.offset[i]
            R = R @ _rotz_all(np.cos(th), np.sin(th)) @ self._rx[i]
        return R

    def _reproduce_all(self, qs: np.ndarray, Ts: np.ndarray, tol: float) -> np.ndarray:
        """_reproduces for branches qs (N, m, 6) of poses Ts (N, 4, 4), from the DH product.
        Element by element (each entry of the rotation an (N, m) array): numpy's stacked 3x3
        products cost more than the arithmetic."""
        a, d = self.p.a, self.p.d
        one, zero = np.ones(qs.shape[:-1]), np.zeros(qs.shape[:-1])
        R = [[one, zero, zero], [zero, one, zero], [zero, zero, one]]
        px = py = pz = zero
        for i in range(6):
            th = qs[..., i] + self.p.offset[i]
            c, s = np.cos(th), np.sin(th)
            # p += R [a c, a s, d]; R = R rotz(th) rotx(alpha): [[c, -s ca, s sa], [s, c ca, -c sa], [0, sa, ca]]
            ac, as_ = a[i] * c, a[i] * s
            px = px + R[0][0] * ac + R[0][1] * as_ + R[0][2] * d[i]
            py = py + R[1][0] * ac + R[1][1] * as_ + R[1][2] * d[i]
            pz = pz + R[2][0] * ac + R[2][1] * as_ + R[2][2] * d[i]
            ca, sa = self._rx[i][1, 1], self._rx[i][2, 1]
            R = [[r0 * c + r1 * s, (r1 * c - r0 * s) * ca + r2 * sa, (r0 * s - r1 * c) * sa + r2 * ca]
                 for r0, r1, r2 in R]
        target = Ts[:, None]
        position_ok = np.maximum(np.maximum(np.abs(px - target[..., 0, 3]), np.abs(py - target[..., 1, 3])),
                                 np.abs(pz - target[..., 2, 3])) < tol
        # the rotation error E = T^T R, as rotation_error: its angle from the skew part and the trace
        E = [[sum(target[..., k, r] * R[k][col] for k in range(3)) for col in range(3)] for r in range(3)]
        wx, wy, wz = E[2][1] - E[1][2], E[0][2] - E[2][0], E[1][0] - E[0][1]
        angle = np.arctan2(0.5 * np.sqrt(wx * wx + wy * wy + wz * wz), 0.5 * (E[0][0] + E[1][1] + E[2][2] - 1.0))
        return position_ok & (angle < tol)

    def _reproduces(self, q: np.ndarray, T: np.ndarray, tol: float) -> bool:
        E = self.fkine(q)
        return bool(np.abs(E[:3, 3] - T[:3, 3]).max() < tol and rotation_error(E[:3, :3], T[:3, :3]) < tol)
