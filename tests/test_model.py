"""Unit tests of the model core (irb1200_description): parameters, URDF, kinematics, dynamics."""

from __future__ import annotations

import logging
import math
import re

import numpy as np
import pinocchio as pin
import pytest
from irb1200_description import kinematics
from irb1200_description import params as params_mod
from irb1200_description import trajectory as tr
from irb1200_description.kinematics import IKError, rotation_error, wrap
from irb1200_description.model import PAYLOAD_JOINT, solve_spd, solve_spd3
from irb1200_description.params import Primitive
from irb1200_description.urdf import generate, urdf_path

REPORT_PICK_Q = np.array([0.0, -0.2191, -0.5523, 0.0, -0.7994, 0.0])


def random_q(rng: np.random.Generator, r) -> np.ndarray:
    # stay inside +-pi on the wide joints so the raw (wrapped) solutions compare directly
    lo = np.maximum(r.q_min, -np.pi + 0.01)
    hi = np.minimum(r.q_max, np.pi - 0.01)
    return rng.uniform(lo, hi)


# -- parameters and URDF -------------------------------------------------------------
def test_loader_warns_about_inertia_of_body_2(caplog):
    params_mod._load_cached.cache_clear()
    with caplog.at_level(logging.WARNING, logger="irb1200_description.params"):
        params_mod.load()
    assert any("body 2 breaks the triangle inequality" in rec.getMessage() for rec in caplog.records)


def test_checked_in_urdf_matches_generator():
    assert urdf_path().read_text(encoding="utf-8") == generate(), (
        "urdf/irb1200.urdf is stale: regenerate with `irb1200_urdf --output urdf/irb1200.urdf`"
    )


def test_urdf_joints_frames_and_inertials(robot):
    model = robot.model
    assert [model.names[i] for i in range(1, 7)] == [f"joint_{i}" for i in range(1, 7)]
    for name in ("base_link", "link_1", "link_6", "tool0"):
        assert model.existFrame(name)
    p = robot.params.robot
    # body i's COM and inertia, seen from DH frame i, are exactly docs/design.md §2
    for i in range(6):
        q = np.random.default_rng(i).uniform(-1, 1, 6)
        frames = robot.kin.fkine_all(q)
        pin.forwardKinematics(model, robot.data, q)
        oMi = robot.data.oMi[i + 1]
        inertia = model.inertias[i + 1]
        com_world = oMi.act(inertia.lever)
        F = frames[i]
        com_dh = F[:3, :3].T @ (com_world - F[:3, 3])
        if p.mass[i] > 0:  # a massless body has no COM to place
            np.testing.assert_allclose(com_dh, p.com[i], atol=1e-12)
        R_dh_in_link = oMi.rotation.T @ F[:3, :3]
        I_dh = R_dh_in_link.T @ inertia.inertia @ R_dh_in_link
        np.testing.assert_allclose(I_dh, p.inertia[i], atol=1e-12)
        assert inertia.mass == p.mass[i]
    np.testing.assert_array_equal(model.armature, p.armature)
    np.testing.assert_allclose(model.lowerPositionLimit, p.q_min)
    np.testing.assert_allclose(model.upperPositionLimit, p.q_max)


# -- kinematics ----------------------------------------------------------------------
def test_fkine_at_zero_is_the_design_pose(robot):
    expected = np.array([[0, 0, 1, 0.534], [0, -1, 0, 0], [1, 0, 0, 0.889], [0, 0, 0, 1]], dtype=float)
    np.testing.assert_allclose(robot.kin.fkine(np.zeros(6)), expected, atol=1e-12)
    np.testing.assert_allclose(robot.fkine(np.zeros(6)), expected, atol=1e-12)


def test_dh_product_and_pinocchio_agree(robot):
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = random_q(rng, robot.params.robot)
        np.testing.assert_allclose(robot.fkine(q), robot.kin.fkine(q), atol=1e-12)


def test_ikine_of_pick_pose_matches_report(robot):
    T = robot.params.pose("pick_pose")
    q = robot.ikine(T, np.zeros(6))
    np.testing.assert_allclose(robot.kin.fkine(q), T, atol=1e-9)
    np.testing.assert_allclose(q, REPORT_PICK_Q, atol=0.005)


@pytest.mark.parametrize("name", ["laser_pose", "polish_pose"])
def test_task_poses_reachable_within_limits(robot, name):
    T = robot.params.pose(name)
    q = robot.ikine(T, np.zeros(6))
    assert robot.kin.within_limits(q)
    np.testing.assert_allclose(robot.kin.fkine(q), T, atol=1e-9)


def test_laser_natural_solution(robot):
    q = robot.ikine(robot.params.pose("laser_pose"), np.zeros(6))
    np.testing.assert_allclose(np.degrees(q), [44.7, -8.7, -28.9, -58.9, 56.1, 42.7], atol=0.05)


def test_thousand_random_poses_all_solutions_reproduce(robot):
    rng = np.random.default_rng(2)
    r = robot.params.robot
    generic = 0
    for _ in range(1000):
        q = random_q(rng, r)
        T = robot.kin.fkine(q)
        sols = robot.kin.ikine_all(T, q)
        assert sols, f"no solution for a pose made by fkine at {q}"
        for s in sols:
            E = robot.kin.fkine(s)
            assert np.abs(E[:3, 3] - T[:3, 3]).max() < 1e-9
            assert rotation_error(E[:3, :3], T[:3, :3]) < 1e-9
        # the generating joints are among the solutions
        if abs(np.sin(q[4])) > 1e-6:
            assert min(np.abs(wrap(s - q)).max() for s in sols) < 1e-7
        # generic: away from the wrist, elbow and shoulder singularities
        pw = T[:3, 3] - r.d[5] * T[:3, 2]
        if abs(np.sin(q[4])) > 0.05 and np.hypot(pw[0], pw[1]) > 0.05 and abs(np.sin(q[2] - robot.kin.beta)) > 0.05:
            generic += 1
            assert len(sols) == 8
    assert generic > 800


def test_a_path_s_branches_are_checked_as_ikine_checks_each(robot):
    """ikine_path's check of every branch of every sample at once agrees with ikine's own
    check of each (the DH product, position and rotation within the tolerance), also for
    branches that do not reproduce their pose."""
    rng = np.random.default_rng(5)
    r = robot.params.robot
    Ts = np.array([robot.kin.fkine(random_q(rng, r)) for _ in range(200)])
    raw = robot.kin._branches(Ts)[0]
    raw[::7, 3] += 1e-6  # some that miss their pose
    for tol, some_miss in ((1e-9, True), (1e-5, False)):
        every = robot.kin._reproduce_all(raw, Ts, tol)
        each = [[robot.kin._reproduces(q, T, tol) for q in branches] for branches, T in zip(raw, Ts, strict=True)]
        assert every.tolist() == each
        assert every.any() and (not every.all()) == some_miss


def test_ikine_selects_nearest_and_is_stable_along_ctraj(robot):
    T0 = robot.params.pose("pick_pose")
    T1 = robot.params.pose("laser_pose")
    q0 = robot.ikine(T0, np.zeros(6))
    path = tr.ctraj(T0, T1, 1.0, 1000.0)
    jt = tr.cartesian_to_joint(robot, path, q0)
    steps = np.abs(np.diff(jt.q, axis=0)).max()
    assert steps < 0.01, f"joint jump of {steps} rad between 1 ms samples: branch switched"
    for k in (0, 500, 1000):
        np.testing.assert_allclose(robot.kin.fkine(jt.q[k]), path.T[k], atol=1e-9)


@pytest.fixture(scope="module")
def sampled_paths(robot) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Straight joint-space paths as poses (Ts, q_start, expected): the expected solutions
    from one ikine call per sample, nearest the previous one. Ten random ones, half starting
    at the wrist singularity (q5 = 0, taken by ikine itself), some from a 2 pi-shifted
    start, and one that takes joint 6 past its upper limit."""
    r = robot.params.robot
    rng = np.random.default_rng(7)
    paths = []
    for _ in range(10):
        q_a, q_b = random_q(rng, r), random_q(rng, r)
        if rng.random() < 0.5:
            q_a[4] = 0.0  # start at the wrist singularity
        qs = q_a + np.linspace(0.0, 1.0, 200)[:, None] * (q_b - q_a)
        Ts = np.array([robot.kin.fkine(q) for q in qs])
        q_start = q_a + 2 * np.pi * (rng.random(6) < 0.3) * (np.abs(q_a) < 0.5)  # a shifted start, where limits allow
        q_start = np.where(robot.kin.within_limits(q_start), q_start, q_a)
        expected, prev = [], q_start
        for T in Ts:
            prev = robot.ikine(T, prev)
            expected.append(prev)
        paths.append((Ts, q_start, np.array(expected)))
    # joint 6 runs on past its upper limit: the solutions there are another branch or 2 pi below
    q_a = np.array([0.3, -0.2, 0.1, 0.4, 0.8, r.q_max[5] - 0.2])
    qs = q_a + np.linspace(0.0, 0.5, 100)[:, None] * np.eye(6)[5]
    Ts = np.array([robot.kin.fkine(q) for q in qs])
    expected, prev = [], q_a
    for T in Ts:
        prev = robot.ikine(T, prev)
        expected.append(prev)
    assert qs[-1][5] > r.q_max[5] and np.abs(expected[-1] - qs[-1]).max() > 1.0, "no solution left the path"
    paths.append((Ts, q_a, np.array(expected)))
    return paths


@pytest.mark.parametrize("rounds", [1, 2, kinematics.FOLLOW_ROUNDS])
def test_ikine_path_is_repeated_ikine(robot, sampled_paths, rounds, monkeypatch):
    """The batched path IK picks what one ikine call per sample (nearest the previous) picks,
    however few rounds the batched recurrence gets before it hands back what it has."""
    monkeypatch.setattr(kinematics, "FOLLOW_ROUNDS", rounds)
    for Ts, q_start, expected in sampled_paths:
        np.testing.assert_allclose(robot.kin.ikine_path(Ts, q_start), expected, atol=1e-9, rtol=0)


def test_ikine_path_reports_the_failing_sample_as_ikine_does(robot):
    T = robot.params.pose("pick_pose")
    far = T.copy()
    far[:3, 3] = [2.0, 0.0, 0.5]
    with pytest.raises(IKError, match="out of reach"):
        robot.kin.ikine_path(np.array([T, T, far]), np.zeros(6))
    with pytest.raises(IKError, match="finite"):
        robot.kin.ikine_path(np.array([T, np.full((4, 4), np.nan)]), np.zeros(6))


def test_unreachable_and_out_of_limit_poses_raise(robot):
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.5]
    with pytest.raises(IKError, match="out of reach"):
        robot.ikine(far)
    # folded back over the base with joint 2 at 143 deg (limit 130): no in-limit solution exists
    behind = robot.kin.fkine(np.array([0.0, 2.5, 0.5, 0.0, 0.5, 0.0]))
    with pytest.raises(IKError, match="outside the joint limits"):
        robot.ikine(behind)
    bad = np.full((4, 4), np.nan)
    with pytest.raises(IKError, match="finite"):
        robot.ikine(bad)


def test_ikine_dls_agrees_with_closed_form(robot):
    T = robot.params.pose("laser_pose")
    q_analytic = robot.ikine(T, np.zeros(6))
    q_dls = robot.ikine_dls(T, q_analytic + 0.05)
    np.testing.assert_allclose(robot.kin.fkine(q_dls), T, atol=1e-9)
    np.testing.assert_allclose(q_dls, q_analytic, atol=1e-6)


# -- trajectories --------------------------------------------------------------------
def test_ctraj_endpoints_straight_line_and_rest(robot):
    T0 = robot.kin.fkine(np.zeros(6))
    T1 = robot.params.pose("pick_pose")
    path = tr.ctraj(T0, T1, 1.0, 1000.0)
    assert len(path.t) == 1001
    np.testing.assert_array_equal(path.T[0], T0)
    np.testing.assert_array_equal(path.T[-1], T1)
    d = T1[:3, 3] - T0[:3, 3]
    rel = path.T[:, :3, 3] - T0[:3, 3]
    off_line = rel - np.outer(rel @ d / (d @ d), d)
    assert np.abs(off_line).max() < 1e-12
    np.testing.assert_array_equal(path.twist[0], 0.0)
    np.testing.assert_array_equal(path.twist[-1], 0.0)
    # rotation: slerp about one fixed axis, monotonic angle
    angles = [rotation_error(path.T[k, :3, :3], T0[:3, :3]) for k in range(0, 1001, 50)]
    assert np.all(np.diff(angles) >= -1e-12)
    jt = tr.cartesian_to_joint(robot, path, np.zeros(6))
    assert np.abs(jt.qd[0]).max() < 1e-12 and np.abs(jt.qd[-1]).max() < 1e-12
    # velocities and accelerations are the derivatives of the samples
    fd = np.gradient(jt.q, 1e-3, axis=0)
    assert np.abs(fd[1:-1] - jt.qd[1:-1]).max() < 1e-3


def test_jtraj_quintic_boundary_conditions():
    q0, q1 = np.zeros(6), np.linspace(-1, 1, 6)
    jt = tr.jtraj(q0, q1, 2.0, 1000.0)
    np.testing.assert_allclose(jt.q[0], q0)
    np.testing.assert_allclose(jt.q[-1], q1)
    for arr in (jt.qd, jt.qdd):
        assert np.abs(arr[0]).max() < 1e-12 and np.abs(arr[-1]).max() < 1e-12
    np.testing.assert_allclose(np.gradient(jt.q, 1e-3, axis=0)[1:-1], jt.qd[1:-1], atol=1e-5)


def test_trapezoidal_law_like_the_toolbox():
    t = np.linspace(0, 1, 1001)
    s, sd, sdd = tr.trapezoidal(1.0, t)
    assert s[0] == 0 and s[-1] == 1 and sd[0] == 0 and sd[-1] == 0
    assert np.isclose(sd.max(), 1.5)  # cruise speed 1.5 (qf - q0) / T
    np.testing.assert_allclose(np.gradient(s, t)[1:-1], sd[1:-1], atol=2e-3)


# -- dynamics ------------------------------------------------------------------------
def test_mass_matrix_symmetric_positive_definite(robot):
    rng = np.random.default_rng(3)
    for _ in range(100):
        M = robot.inertia(random_q(rng, robot.params.robot))
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


def test_mdot_minus_2c_is_skew(robot):
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(20):
        q = random_q(rng, robot.params.robot)
        qd = rng.uniform(-2, 2, 6)
        Mdot = (robot.inertia(q + h * qd) - robot.inertia(q - h * qd)) / (2 * h)
        N = Mdot - 2 * robot.coriolis(q, qd)
        assert np.abs(N + N.T).max() < 1e-6


def _closed_form_arm(p, q: np.ndarray, qd3: np.ndarray):
    """Report eq. 15-19 for joints 1-3 with the wrist locked at q[3:], written directly from
    the DH table and docs/design.md's COM convention (no Pinocchio): M = sum m J_v^T J_v + J_w^T R I R^T J_w,
    C from the Christoffel symbols (complex-step derivatives of M), g = dP/dq."""

    def frames(qq):
        T = np.eye(4, dtype=complex)
        out = [T]
        for i in range(6):
            th = qq[i] + p.offset[i]
            c, s = np.cos(th), np.sin(th)
            ca, sa = np.cos(p.alpha[i]), np.sin(p.alpha[i])
            A = np.array(
                [[c, -s * ca, s * sa, p.a[i] * c], [s, c * ca, -c * sa, p.a[i] * s], [0, sa, ca, p.d[i]], [0, 0, 0, 1]]
            )
            T = T @ A
            out.append(T)
        return out

    def mass_matrix(q3):
        qq = np.concatenate([q3, q[3:].astype(complex)])
        F = frames(qq)
        M = np.zeros((3, 3), dtype=complex)
        for body in range(6):
            R = F[body + 1][:3, :3]
            pc = F[body + 1][:3, 3] + R @ p.com[body]
            Jv = np.zeros((3, 3), dtype=complex)
            Jw = np.zeros((3, 3), dtype=complex)
            for j in range(min(body + 1, 3)):
                z = F[j][:3, 2]
                Jv[:, j] = np.cross(z, pc - F[j][:3, 3])
                Jw[:, j] = z
            M += p.mass[body] * Jv.T @ Jv + Jw.T @ R @ p.inertia[body] @ R.T @ Jw
        return M + np.diag(p.armature[:3])

    def potential(q3):
        qq = np.concatenate([q3, q[3:].astype(complex)])
        F = frames(qq)
        return sum(
            -p.mass[b] * (p.gravity @ (F[b + 1][:3, 3] + F[b + 1][:3, :3] @ p.com[b])) for b in range(6)
        )

    q3 = q[:3].astype(complex)
    h = 1e-30
    dM = []  # dM/dq_k by complex step
    grav = np.zeros(3)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        dM.append(mass_matrix(q3 + 1j * e).imag / h)
        grav[k] = potential(q3 + 1j * e).imag / h
    C = np.zeros((3, 3))
    for kk in range(3):
        for j in range(3):
            C[kk, j] = sum(0.5 * (dM[i][kk, j] + dM[j][kk, i] - dM[kk][i, j]) * qd3[i] for i in range(3))
    return mass_matrix(q3).real, C, grav


def test_independent_euler_lagrange_arm_agrees_with_pinocchio(robot):
    p = robot.params.robot
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = random_q(rng, p)
        qd3 = rng.uniform(-2, 2, 3)
        M, C, g = _closed_form_arm(p, q, qd3)
        qd = np.concatenate([qd3, np.zeros(3)])
        np.testing.assert_allclose(robot.inertia(q)[:3, :3], M, atol=1e-9)
        np.testing.assert_allclose(robot.coriolis(q, qd)[:3, :3], C, atol=1e-9)
        np.testing.assert_allclose(robot.gravload(q)[:3], g, atol=1e-9)


def test_free_motion_conserves_energy(robot):
    """Semi-implicit Euler (the plant's integrator), no gravity, no torque, 1 s: relative drift
    0.3 % at 1 ms and ten times less at 0.1 ms (first order, bounded: symplectic)."""
    saved = robot.model.gravity.linear.copy()
    robot.model.gravity.linear = np.zeros(3)
    try:
        drift = {}
        for dt in (1e-3, 1e-4):
            q = np.array([0.3, -0.2, -0.5, 0.4, -0.8, 0.2])
            v = np.array([1.0, -1.0, 1.0, 2.0, -2.0, 3.0])
            E0 = robot.energy(q, v)
            worst = 0.0
            for _ in range(int(round(1.0 / dt))):
                v = v + robot.accel(q, v, np.zeros(6)) * dt
                q = q + v * dt
                worst = max(worst, abs(robot.energy(q, v) - E0) / E0)
            drift[dt] = worst
    finally:
        robot.model.gravity.linear = saved
    assert drift[1e-3] < 5e-3
    assert drift[1e-4] < drift[1e-3] / 5


@pytest.mark.parametrize("driven", [(0, 1, 2), (1, 3, 4), (5,), ()])
def test_prescribed_motion_dynamics(robot, driven):
    rng = np.random.default_rng(6)
    q = random_q(rng, robot.params.robot)
    qd = rng.uniform(-1, 1, 6)
    tau = rng.uniform(-20, 20, 6)
    qdd_presc = rng.uniform(-1, 1, 6)
    effort = np.isin(np.arange(6), driven)
    fext = pin.StdVec_Force()
    for _ in range(robot.model.njoints):
        fext.append(pin.Force.Zero())
    fext[6] = pin.Force(rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3))  # a contact on body 6
    for f in (None, fext):
        qdd, tau_actual = robot.accel_prescribed(q, qd, tau, qdd_presc, effort, f)
        np.testing.assert_array_equal(qdd[~effort], qdd_presc[~effort])
        np.testing.assert_allclose(tau_actual[effort], tau[effort], atol=1e-9)  # effort joints exert what was asked
        np.testing.assert_allclose(robot.rne(q, qd, qdd, f), tau_actual, atol=1e-9)
    # all joints in effort mode: plain forward dynamics
    qdd_all, _ = robot.accel_prescribed(q, qd, tau, qdd_presc, np.ones(6, bool))
    np.testing.assert_allclose(qdd_all, robot.accel(q, qd, tau), atol=1e-9)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_solve_spd_agrees_with_numpy_from_the_upper_triangle(n):
    rng = np.random.default_rng(n)
    B = rng.normal(size=(n, n))
    A = B @ B.T + n * np.eye(n)
    b = rng.normal(size=n)
    upper = np.triu(A) + np.tril(np.full((n, n), np.nan), -1)  # what crba fills: the lower part is not read
    np.testing.assert_allclose(solve_spd(upper.tolist(), b.tolist()), np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)


def test_the_unrolled_3x3_solve_is_the_general_elimination_to_the_last_bit():
    """solve_spd3 (the arm's three torque-driven joints, every tick) against the loop it
    unrolls, bit for bit and sign of zero, zero couplings (whose factor is skipped) among them."""
    rng = np.random.default_rng(3)
    for trial in range(200):
        B = rng.normal(size=(3, 3))
        A = B @ B.T + 3 * np.eye(3)
        if trial % 4 == 0:
            A[0, 1] = A[1, 0] = 0.0
        b = rng.normal(size=3)
        b[trial % 3] = -0.0 if trial % 2 else 0.0
        unrolled = solve_spd3(A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2], *b.tolist())
        assert np.array(unrolled).tobytes() == np.array(solve_spd(np.triu(A).tolist(), b.tolist())).tobytes()


def test_payload_regressor_is_linear_in_payload(robot):
    rng = np.random.default_rng(7)
    q, qd, qdd = rng.uniform(-1, 1, (3, 6))
    tau0 = robot.rne(q, qd, qdd)
    robot.attach_payload(2.0)
    try:
        tau2 = robot.rne(q, qd, qdd)
    finally:
        robot.detach_payload()
    Y = robot.payload_regressor(q, qd, qdd)
    np.testing.assert_allclose(tau2 - tau0, Y @ robot.payload_parameters(2.0), atol=1e-9)
    np.testing.assert_allclose(robot.rne(q, qd, qdd), tau0)  # detach restores the robot


def test_within_limits_checks_both_ends(robot):
    p = robot.params.robot
    assert robot.kin.within_limits(p.q_min) and robot.kin.within_limits(p.q_max)
    for j in range(6):  # 1e-6 rad past either end of any joint, beyond the 1e-9 tolerance
        above, below = p.q_max.copy(), p.q_min.copy()
        above[j] += 1e-6
        below[j] -= 1e-6
        assert not robot.kin.within_limits(above) and not robot.kin.within_limits(below)


def _cylinder_rims(prim: Primitive, count: int = 64) -> np.ndarray:
    """Points on both rims of a cylinder primitive, in its body's frame."""
    radius, length = prim.size
    angles = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    local = [[radius * math.cos(a), radius * math.sin(a), z, 1.0] for a in angles for z in (-length / 2, length / 2)]
    return (prim.pose @ np.array(local).T).T[:, :3]


@pytest.mark.parametrize("radius, start, end", [
    (0.1, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # a long rod from the origin: its far rim is the farthest
    (0.3, (0.2, -0.1, 0.05), (0.2, 0.1, 0.05)),  # a short wide disc off the origin
])
def test_a_cylinders_bounding_radius_bounds_every_point_of_it(radius, start, end):
    """The collision levers rest on it: no point of the body may lie farther out."""
    prim = Primitive.cylinder("c", radius, start, end)
    assert np.linalg.norm(_cylinder_rims(prim), axis=1).max() <= prim.bounding_radius() + 1e-12


@pytest.mark.parametrize("radius, end", [(0.0, (0.0, 0.0, 1.0)), (0.1, (0.1, 0.2, 0.3))])
def test_a_cylinder_without_radius_or_length_is_refused(radius, end):
    with pytest.raises(ValueError, match="positive radius and length"):
        Primitive.cylinder("c", radius, (0.1, 0.2, 0.3), end)


# -- irb1200_description: model.py ---------------------------------------------------------


@pytest.mark.parametrize("mass", [-1e-3, -0.5])
def test_a_negative_payload_mass_is_refused(robot, mass):
    with pytest.raises(ValueError, match="payload mass"):
        robot.attach_payload(mass)
    assert robot.payload_mass == 0.0
    robot.attach_payload(0.0)  # no payload at all is a payload of 0 kg
    robot.detach_payload()


def test_a_point_of_a_body_moves_no_farther_per_radian_of_its_own_joint_than_its_lever(robot):
    """levers(body, reach): the body's own joint moves a point within `reach` of its origin by up
    to `reach` per radian (no chain lies between them); a point of link 6 `reach` off joint 6's
    axis moves exactly that much."""
    reach = 0.25
    lever = robot.levers(PAYLOAD_JOINT, reach)[PAYLOAD_JOINT - 1]
    rng = np.random.default_rng(3)
    for _ in range(5):
        pin.forwardKinematics(robot.model, robot.data, rng.uniform(robot.params.robot.q_min, robot.params.robot.q_max))
        joint = robot.data.oMi[PAYLOAD_JOINT]
        point = joint.act(np.array([reach, 0.0, 0.0]))  # in link 6, off the joint's z axis
        speed = np.linalg.norm(np.cross(joint.rotation[:, 2], point - joint.translation))  # m per rad of joint 6
        assert speed == pytest.approx(reach)
        assert speed <= lever + 1e-12


def test_the_energy_changes_at_the_power_the_joint_torques_put_in(robot):
    """dE/dt = qd . tau along the dynamics, with gravity (kinetic and potential energy trade)."""
    rng = np.random.default_rng(8)
    q, qd, tau = rng.uniform(-1.0, 1.0, 6), rng.uniform(-2.0, 2.0, 6), rng.uniform(-30.0, 30.0, 6)
    qdd = robot.accel(q, qd, tau)
    h = 1e-6  # s: the truncation error goes as h^2, the rounding as 1/h

    def energy(s: float) -> float:  # at time s h along the motion (to second order)
        return robot.energy(q + s * h * qd + 0.5 * (s * h) ** 2 * qdd, qd + s * h * qdd)

    assert (energy(1.0) - energy(-1.0)) / (2 * h) == pytest.approx(qd @ tau, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("old, new, named", [
    ("    force: 5.0 ", "    forc: 5.0 ", "tasks.polish: unknown forc; missing force"),
    ("    contact_stiffness: 5000.0", "    contact_stifness: 5000.0", "cell.pulley: unknown contact_stifness"),
    ("  rate: 1000.0", "  rate: fast", "tasks.rate: 'fast' is not a float"),
    ("    seed: 0", "    seed: 0.5", "tasks.identification.seed"),
    ("joints: [[2, 0.25, 1],", "joints: [[2, 0.25],", "tasks.excitation.joints[0] must list joint, amplitude"),
])
def test_a_misspelt_or_mistyped_key_of_the_tasks_or_the_cell_fails_when_the_file_loads(tmp_path, old, new, named):
    text = params_mod.default_config_path().read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "irb1200.yaml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(ValueError, match=re.escape(named)):
        params_mod.load(path)


def test_the_files_tasks_and_cell_are_typed_and_read_only():
    p = params_mod.load()
    assert p.tasks.polish.force == 5.0 and p.tasks.rate == 1000.0
    assert p.tasks.excitation.joints[0].joint == 2 and isinstance(p.tasks.identification.seed, int)
    assert p.cell.pulley.axis.tolist() == [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="read-only"):
        p.cell.pulley.centre[0] = 0.0  # shared by every reader of the file
