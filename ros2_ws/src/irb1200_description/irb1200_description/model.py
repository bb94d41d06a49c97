"""The IRB 1200 as a Pinocchio model: kinematics checks, rigid-body dynamics, payload.

Built once from the generated URDF plus the armature; one `pinocchio.Data` is reused by
every call (Pinocchio's (model, data) style). Method names follow Peter Corke's Robotics
Toolbox: fkine, jacob0, ikine, inertia, coriolis, gravload, rne, accel.
The public methods return fresh arrays; hot loops may call pinocchio on `model`/`data`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import params as params_mod
from .kinematics import IKError, Kinematics
from .urdf import generate

__all__ = ["IKError", "Robot"]

TOOL_FRAME = "tool0"
PAYLOAD_JOINT = 6  # the payload rides on body 6 (Pinocchio joint index 6; 0 is the universe)


def solve_spd(A: list[list[float]], b: list[float]) -> list[float]:
    """x with A x = b for a small symmetric positive definite A given by its upper triangle
    (LDL^T elimination, no pivoting needed; Python floats: cheaper than numpy below ~5x5)."""
    n = len(b)
    a = [row[:] for row in A]
    x = list(b)
    for k in range(n):
        ak = a[k]
        for i in range(k + 1, n):
            f = ak[i] / ak[k]  # a[i][k] by symmetry
            if f:
                ai = a[i]
                for j in range(i, n):
                    ai[j] -= f * ak[j]
                x[i] -= f * x[k]
    for k in reversed(range(n)):
        ak = a[k]
        s = x[k]
        for j in range(k + 1, n):
            s -= ak[j] * x[j]
        x[k] = s / ak[k]
    return x


def solve_spd3(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float,
               b0: float, b1: float, b2: float) -> list[float]:
    """solve_spd of a 3x3 given by its upper triangle (the arm's three torque-driven joints,
    every tick), unrolled: the same operations in the same order, without the loops' cost."""
    f = a01 / a00
    if f:  # as solve_spd skips a zero factor (a zero's sign survives)
        a11 -= f * a01
        a12 -= f * a02
        b1 -= f * b0
    f = a02 / a00
    if f:
        a22 -= f * a02
        b2 -= f * b0
    f = a12 / a11
    if f:
        a22 -= f * a12
        b2 -= f * b1
    x2 = b2 / a22
    x1 = (b1 - a12 * x2) / a11
    x0 = (b0 - a01 * x1 - a02 * x2) / a00
    return [x0, x1, x2]


class Robot:
    def __init__(self, p: params_mod.Params | None = None):
        self.params = p or params_mod.load()
        r = self.params.robot
        self.kin = Kinematics(r)
        self.model = pin.buildModelFromXML(generate(self.params))
        self.model.armature = np.array(r.armature, dtype=float)
        self.model.gravity.linear = np.array(r.gravity, dtype=float)
        self.data = self.model.createData()
        self.n = self.model.nv
        self.tool_id = self.model.getFrameId(TOOL_FRAME)
        self.tool_in_link6 = self.model.frames[self.tool_id].placement.copy()
        self._body6 = self.model.inertias[PAYLOAD_JOINT].copy()
        self.payload_mass = 0.0
        self._lower = np.tri(self.n, dtype=bool, k=-1)
        self._driven_joints: dict[tuple, list[int]] = {}

    # -- payload -------------------------------------------------------------------
    def payload_inertia(self, mass: float, com_in_tool=None, inertia_per_kg=None) -> pin.Inertia:
        """The payload as a Pinocchio inertia in the link_6 frame (default: the workpiece)."""
        pl = self.params.payload
        com = pl.com_in_tool if com_in_tool is None else np.asarray(com_in_tool, dtype=float)
        I_unit = pl.inertia_per_kg() if inertia_per_kg is None else np.asarray(inertia_per_kg, dtype=float)
        in_tool = pin.Inertia(float(mass), com, float(mass) * I_unit)
        return self.tool_in_link6.act(in_tool)

    def attach_payload(self, mass: float, com_in_tool=None, inertia_per_kg=None) -> None:
        """Add a payload to body 6 (replaces any payload attached before)."""
        if not np.isfinite(mass) or mass < 0:
            raise ValueError(f"payload mass must be finite and >= 0, got {mass}")
        self.model.inertias[PAYLOAD_JOINT] = self._body6 + self.payload_inertia(mass, com_in_tool, inertia_per_kg)
        self.payload_mass = float(mass)

    def attach_load(self, load) -> None:
        """Add a payload given as load data (irb1200_description.load.Load)."""
        self.attach_payload(load.mass, load.com, load.inertia / load.mass)

    def detach_payload(self) -> None:
        self.model.inertias[PAYLOAD_JOINT] = self._body6.copy()
        self.payload_mass = 0.0

    # -- kinematics ----------------------------------------------------------------
    def fkine(self, q: np.ndarray) -> np.ndarray:
        """Tool pose (4x4) from Pinocchio; agrees with the DH product `kin.fkine`."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.tool_id].homogeneous.copy()

    def jacob0(self, q: np.ndarray) -> np.ndarray:
        """Tool Jacobian in world axes at the tool origin, rows [v; omega]."""
        return pin.computeFrameJacobian(
            self.model, self.data, np.asarray(q, dtype=float), self.tool_id, pin.LOCAL_WORLD_ALIGNED
        ).copy()

    def ikine(self, T: np.ndarray, q_near: np.ndarray | None = None) -> np.ndarray:
        """Closed-form IK: the solution nearest q_near within the limits (IKError if none)."""
        return self.kin.ikine(np.asarray(T, dtype=float), q_near)

    def ikine_dls(
        self, T: np.ndarray, q0: np.ndarray, tol: float = 1e-12, damping: float = 1e-6, max_iter: int = 500
    ) -> np.ndarray:
        """Damped least-squares IK from q0 (for cross-checks; no limit handling)."""
        target = pin.SE3(np.asarray(T[:3, :3], dtype=float), np.asarray(T[:3, 3], dtype=float))
        q = np.array(q0, dtype=float)
        for _ in range(max_iter):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[self.tool_id]
            err_local = pin.log6(current.actInv(target)).vector
            if np.linalg.norm(err_local) < tol:
                return q
            J = pin.computeFrameJacobian(self.model, self.data, q, self.tool_id, pin.LOCAL)
            J = pin.Jlog6(current.actInv(target)) @ J
            dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err_local)
            q = q + dq
        raise IKError(f"ikine_dls did not converge to {tol} in {max_iter} iterations")

    # -- dynamics ------------------------------------------------------------------
    def inertia(self, q: np.ndarray) -> np.ndarray:
        """Joint-space mass matrix M(q), armature included."""
        M = pin.crba(self.model, self.data, np.asarray(q, dtype=float))
        return np.where(self._lower, M.T, M)  # crba fills the upper triangle

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) with Mdot - 2C skew-symmetric."""
        return pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, float), np.asarray(qd, float)).copy()

    def gravload(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float)).copy()

    def rne(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, fext=None) -> np.ndarray:
        """Inverse dynamics: tau = M qdd + C qd + g - J^T f_ext."""
        return self._rnea(np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float), fext).copy()

    def _rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, fext) -> np.ndarray:
        """pin.rnea on float arrays, with the external forces if any (its result is the data's tau)."""
        args = (self.model, self.data, q, qd, qdd)
        return pin.rnea(*args, fext) if fext is not None else pin.rnea(*args)

    def accel(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, fext=None) -> np.ndarray:
        """Forward dynamics (ABA): joint accelerations for the applied torques."""
        args = (self.model, self.data, np.asarray(q, float), np.asarray(qd, float), np.asarray(tau, float))
        qdd = pin.aba(*args, fext) if fext is not None else pin.aba(*args)
        return qdd.copy()

    def accel_prescribed(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        tau: np.ndarray,
        qdd_prescribed: np.ndarray,
        effort: np.ndarray,
        fext=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mixed forward dynamics: joints with `effort` True take `tau`, the others follow
        `qdd_prescribed`. Solves M_ee qdd_e = tau_e - h_e - M_ek qdd_k; returns (qdd, tau_actual),
        where tau_actual holds, for the prescribed joints, the torque their servos supply.
        All on Pinocchio: RNEA with qdd_e = 0 gives h + M_ek qdd_k, CRBA the block M_ee,
        solved (LDL^T) on Python floats: numpy's per-call cost is more than a 3x3 solve."""
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        e = self._driven(effort)
        if len(e) == self.n:  # every joint torque-driven: plain forward dynamics
            tau = np.array(tau, dtype=float)
            return self.accel(q, qd, tau, fext), tau
        qdd = [float(x) for x in qdd_prescribed]
        if len(qdd) != self.n:
            raise ValueError(f"qdd_prescribed has {len(qdd)} values for {self.n} joints")
        if e:
            for j in e:
                qdd[j] = 0.0
            h = self._rnea(q, qd, np.array(qdd), fext).tolist()
            M = pin.crba(self.model, self.data, q).tolist()  # crba fills the upper triangle
            if len(e) == 3:
                i, j, k = e
                solution = solve_spd3(M[i][i], M[i][j], M[i][k], M[j][j], M[j][k], M[k][k],
                                      tau[i] - h[i], tau[j] - h[j], tau[k] - h[k])
            else:
                solution = solve_spd([[M[i][j] for j in e] for i in e], [tau[j] - h[j] for j in e])
            for j, x in zip(e, solution, strict=True):
                qdd[j] = x
        qdd = np.array(qdd)
        return qdd, self._rnea(q, qd, qdd, fext).copy()

    def _driven(self, effort) -> list[int]:
        """The torque-driven joints of an effort pattern (cached: a law drives the same joints every tick)."""
        key = tuple(effort)  # numpy's booleans hash and compare as Python's
        e = self._driven_joints.get(key)
        if e is None:
            e = self._driven_joints[key] = [j for j, driven in enumerate(key) if driven]
        return e

    def levers(self, body: int, reach: float) -> list[float]:
        """Per joint (m/rad): the farthest a point of `body` (a joint index) within `reach` of
        that joint's origin can move per radian of the joint, whatever the configuration: the
        chain's length from the joint out to the body, plus reach; 0 beyond the body."""
        length = [float(np.linalg.norm(placement.translation)) for placement in self.model.jointPlacements]
        return [sum(length[j + 1 : body + 1]) + reach if j <= body else 0.0 for j in range(1, self.n + 1)]

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Total mechanical energy: 1/2 qd^T M qd (rotors included) + potential."""
        qd = np.asarray(qd, float)
        kinetic = 0.5 * qd @ self.inertia(q) @ qd
        return float(kinetic + pin.computePotentialEnergy(self.model, self.data, np.asarray(q, float)))

    def payload_regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Columns of body 6 in Pinocchio's joint-torque regressor (6 x 10): tau_payload = Y pi,
        pi = [m, m c (3), I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] about the link_6 origin."""
        Y = pin.computeJointTorqueRegressor(
            self.model, self.data, np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float)
        )
        return Y[:, 10 * (PAYLOAD_JOINT - 1) : 10 * PAYLOAD_JOINT].copy()

    def payload_parameters(self, mass: float, com_in_tool=None, inertia_per_kg=None) -> np.ndarray:
        """The payload's dynamic parameters pi (regressor column order) in the link_6 frame."""
        return self.payload_inertia(mass, com_in_tool, inertia_per_kg).toDynamicParameters()
