"""Mutation testing of the cores: put one small fault at a time into a copy of the packages'
sources (the kind a refactor introduces: a sign, a bound, a branch), run the ROS-free unit
tests (`make test-unit`'s selection) against that copy, and report which faults they miss.
Prints a table, then one JSON line.

    .venv/bin/python tools/mutation.py [--only plant.py] [--jobs 2]

The copy is put first on PYTHONPATH, so the installed packages are never touched.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "ros2_ws" / "src"
PACKAGES = sorted(p.parent.name for p in SRC.glob("irb1200_*/package.xml"))
UNIT = "not ros and not mission and not cli"

D = "irb1200_description/irb1200_description/"
C = "irb1200_control/irb1200_control/"
P = "irb1200_plumbing/irb1200_plumbing/"
T = "irb1200_tasks/irb1200_tasks/"
B = "irb1200_bag/irb1200_bag/"
R = "irb1200_report/irb1200_report/"
G = "irb1200_bringup/irb1200_bringup/"
F = "irb1200_foxglove/irb1200_foxglove/"

# (package/module path, the original text, the fault)
FAULTS = [
    # -- irb1200_description --------------------------------------------------------------
    # params.py
    (D + "params.py", "np.diag([lateral, lateral, 0.5 * r * r])", "np.diag([lateral, lateral, r * r])"),
    (D + "params.py", "return centre + math.hypot(radius, 0.5 * length)",
     "return centre + max(radius, 0.5 * length)"),
    (D + "params.py", "if radius <= 0 or length <= 0:", "if radius < 0 or length < 0:"),
    (D + "params.py", "if moments[k] > others + 1e-12:", "if moments[k] > 2.0 * others + 1e-12:"),
    # urdf.py
    (D + "urdf.py", "pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))",
     "pitch = math.atan2(R[2, 0], math.hypot(R[0, 0], R[1, 0]))"),
    (D + "urdf.py", "return math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0",
     "return math.atan2(R[1, 2], R[1, 1]), pitch, 0.0"),
    (D + "urdf.py", "com = X[:3, :3] @ robot.com[i] + X[:3, 3]", "com = X[:3, :3] @ robot.com[i]"),
    (D + "urdf.py", 'lower="{_num(r.q_min[i])}"', 'lower="{_num(-r.q_max[i])}"'),
    # kinematics.py
    (D + "kinematics.py", "ok = (cands >= self.p.q_min - 1e-9) & (cands <= self.p.q_max + 1e-9)",
     "ok = (cands >= self.p.q_min - 1e-9)"),
    (D + "kinematics.py", "return bool(np.all(q >= self.p.q_min - tol) and np.all(q <= self.p.q_max + tol))",
     "return bool(np.all(q >= self.p.q_min - tol))"),
    (D + "kinematics.py", "good = agree & has", "good = has"),
    (D + "kinematics.py", "inside = (cands >= self.p.q_min - 1e-9) & (cands <= self.p.q_max + 1e-9)",
     "inside = cands >= self.p.q_min - 1e-9"),
    # model.py
    (D + "model.py", "                for j in range(i, n):\n", "                for j in range(i + 1, n):\n"),
    (D + "model.py", "if not np.isfinite(mass) or mass < 0:", "if not np.isfinite(mass) or mass < -1.0:"),
    (D + "model.py", "+ reach if j <= body else 0.0", "+ reach if j < body else 0.0"),
    (D + "model.py", "kinetic = 0.5 * qd @ self.inertia(q) @ qd", "kinetic = qd @ self.inertia(q) @ qd"),
    # trajectory.py
    (D + "trajectory.py", "q + qd * (s - s * s / (2 * T))", "q + qd * (s - s * s / T)"),
    (D + "trajectory.py", "    V = 1.5 / duration\n", "    V = 2.0 / duration\n"),
    (D + "trajectory.py", "sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2",
     "sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration"),
    (D + "trajectory.py", "np.outer(sd, axis_world * angle)])", "np.outer(sd, axis_local * angle)])"),
    # frames.py
    (D + "frames.py", "[-sp, cp * sr, cp * cr],", "[sp, cp * sr, cp * cr],"),
    (D + "frames.py", "q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)",
     "q = ((m[2, 0] - m[0, 2]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)"),
    (D + "frames.py", "s, c = math.sin(0.5 * x), math.cos(0.5 * x)", "s, c = math.sin(x), math.cos(x)"),
    (D + "frames.py", "tuple(p + x * a for p, a in zip(xyz, axis_in_parent, strict=True))",
     "tuple(p + x * a for p, a in zip(xyz, axis, strict=True))"),
    (D + "frames.py", "return np.linalg.inv(T_s) @ T_t", "return T_t @ np.linalg.inv(T_s)"),
    # scene.py
    (D + "scene.py", "out[row, low:high] = self.robot.levers(high, self.reach[b])[low:high]",
     "out[row, low:high] = np.multiply(0.3, self.robot.levers(high, self.reach[b])[low:high])"),
    (D + "scene.py", "            elif d < floor:\n", "            elif False:\n"),
    (D + "scene.py", "        if travel < 1.0:\n", "        if travel < 10.0:\n"),
    # load.py (the full load identification)
    (D + "load.py", "if c - (a + b) > 1e-12 * (c + mass * float(com @ com)):",
     "if c - (a + b + a) > 1e-12 * (c + mass * float(com @ com)):"),
    (D + "load.py", "    if moments[0] <= 0.0:\n", "    if moments[0] < -1.0:\n"),
    (D + "load.py", "J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o", "J[:3, :3] = np.trace(I_o) * np.eye(3) - I_o"),

    # -- irb1200_control ------------------------------------------------------------------
    # plant.py
    (C + "plant.py", "x = math.copysign(tau_max[j], x)", "x = math.copysign(2 * tau_max[j], x)"),
    (C + "plant.py", "vk = (x - q0[j]) / dt if kind == POSITION else x",
     "vk = (x - q0[j]) / dt if kind == VELOCITY else x"),
    (C + "plant.py", "                vs[j] = 0.0\n", "                pass\n"),
    (C + "plant.py", "qs = [x + y * h for x, y in zip(qs, vs, strict=True)]",
     "qs = [x + y * dt for x, y in zip(qs, vs, strict=True)]"),
    (C + "plant.py", "f_n = max(0.0, self.k * delta - self.c * v_normal)", "f_n = self.k * delta - self.c * v_normal"),
    (C + "plant.py", "friction = -self.mu * f_n / max(", "friction = self.mu * f_n / max("),
    (C + "plant.py", "if delta <= 0.0 or overlap <= 0.0", "if delta <= 0.0 and overlap <= 0.0"),
    (C + "plant.py", "interface[j] = row if interface[j] == NONE else SEVERAL", "interface[j] = row"),
    (C + "plant.py", "self.v[:] = 0.0\n        self.tau", "self.tau"),
    (C + "plant.py", "                self.robot.attach_load(self.loads[self.held])\n",
     "                self.robot.attach_payload(self.loads[self.held].mass)\n"),
    # encoder.py
    (C + "encoder.py", "return [round(x / step) * step for x in q]", "return [int(x / step) * step for x in q]"),
    (C + "encoder.py", "if not (np.isfinite(step_rad) and step_rad > 0):", "if not np.isfinite(step_rad):"),
    (C + "encoder.py", "return np.round(np.asarray(q, dtype=float) / self.step) * self.step",
     "return np.trunc(np.asarray(q, dtype=float) / self.step) * self.step"),
    # state_estimation.py
    (C + "state_estimation.py", "self.l1 = 2.0 * omega * dt", "self.l1 = omega * dt"),
    (C + "state_estimation.py", "self.l2 = omega * omega * dt", "self.l2 = omega * dt"),
    (C + "state_estimation.py", "self.alpha = tau / (tau + dt)", "self.alpha = dt / (tau + dt)"),
    (C + "state_estimation.py", "self.v[:] = (self.q - q_prev) / self.dt", "self.v[:] = (y - q_prev) / self.dt"),
    (C + "state_estimation.py", "LowPassDifferentiator(n, dt, 1.0 / bandwidth)",
     "LowPassDifferentiator(n, dt, bandwidth)"),
    (C + "state_estimation.py", "        self.v[:] = 0.0\n        self.started = True",
     "        self.started = True"),
    # laws.py
    (C + "laws.py", "v_cmd = -g.rate_gain * (q - q_d)", "v_cmd = g.rate_gain * (q - q_d)"),
    (C + "laws.py", "if g.rate_feedforward:\n                v_cmd += qd_d",
     "if not g.rate_feedforward:\n                v_cmd += qd_d"),
    (C + "laws.py", "a = [qdd_d[j] - kd * (v_l[j] - qd_d[j]) - kp * (q_l[j] - q_d[j])",
     "a = [qdd_d[j] + kd * (v_l[j] - qd_d[j]) - kp * (q_l[j] - q_d[j])"),
    (C + "laws.py", "q_next = ref.q[min(k + 1, len(ref.q) - 1)]", "q_next = ref.q[k]"),
    (C + "laws.py", "stop_time = max(stop_time - (tick - issued) * self.dt, 2 * self.dt)",
     "stop_time = max(stop_time + (tick - issued) * self.dt, 2 * self.dt)"),
    (C + "laws.py", "self.push = f_d + g.force_kp * err + g.force_ki * self.integral",
     "self.push = f_d + g.force_kp * err - g.force_ki * self.integral"),
    (C + "laws.py", "if self.torque_joints not in (3, 6):", "if self.torque_joints not in (3, 4, 6):"),
    (C + "laws.py", "fits = isinstance(value, kind) or (kind is float and isinstance(value, int))", "fits = True"),
    (C + "laws.py", "self.approach_effort += self.dt / g.force_ramp * (feedback - self.approach_effort)",
     "self.approach_effort += g.normal_damping * self.dt * (feedback - self.approach_effort)"),
    (C + "laws.py", "return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)",
     "return x * x * (3.0 - 2.0 * x), 3.0 * x * (1.0 - x)"),
    (C + "laws.py", "span * up_rate / ramp, span * up_accel / (ramp * ramp)", "span * up_rate / ramp, 0.0"),
    (C + "laws.py", "6.0 * x * (1.0 - x), 6.0 - 12.0 * x", "6.0 * x * (1.0 - x), 6.0 - 6.0 * x"),
    # payload.py
    (C + "payload.py", "b[row] = tau[k, driven] - tau_robot[driven]", "b[row] = tau[k, driven] + tau_robot[driven]"),
    (C + "payload.py", "margin = min(N // 10, settle)", "margin = 0"),
    (C + "payload.py", "cov = (r @ r / dof)", "cov = (r @ r)"),
    (C + "payload.py", "qs, qd, qdd = ref[0] + e, ref[1] + ed, ref[2] + edd",
     "qs, qd, qdd = ref[0] + e, ref[1] + ed, ref[2]"),
    (C + "payload.py", "            weights = 1.0 / np.maximum(rms, 1e-9)\n",
     "            weights = np.ones_like(rms)\n"),
    (C + "payload.py", "        if projected:\n            theta = consistent",
     "        if False:\n            theta = consistent"),
    (C + "payload.py", "A, b = A[:, driven], b[:, driven]", "A, b = A, b"),
    (C + "payload.py", "if trial < cost:", "if trial > cost:"),
    # cdr.py
    (P + "cdr.py", "                offset += -(offset - 4) % 8\n                arrays.append",
     "                offset += -offset % 8\n                arrays.append"),
    (P + "cdr.py", "out += _U32.pack(len(data) + 1)", "out += _U32.pack(len(data))"),
    (P + "cdr.py", "return sec * 1_000_000_000 + nanosec\n", "return sec * 1_000_000 + nanosec\n"),
    (P + "cdr.py", "if values[2] == a and values[3 + a] == b and values[4 + a + b] == c:", "if values[2] == a:"),
    (P + "cdr.py", 'return "<" if data[1] & 1 else ">"', 'return "<"'),
    # loop.py
    (C + "loop.py", "        y = quantize(plant.q)\n", "        y = plant.q.copy()\n"),
    (C + "loop.py", "    ticks = 0\n", "    ticks = 1\n"),
    (C + "loop.py", "driven[:] = cmd.interface == EFFORT", "driven[:] = cmd.interface != EFFORT"),

    # -- irb1200_tasks --------------------------------------------------------------------
    # planning.py
    (T + "planning.py", "for turn in (2 * math.pi, -2 * math.pi):", "for turn in (-2 * math.pi, 2 * math.pi):"),
    (T + "planning.py", "traj.qd[:, 5] += sign * turn * sd", "traj.qd[:, 5] += turn * sd"),
    (T + "planning.py", 'T[:3, 3] += cfg.retract * normal(0.0)',
     'T[:3, 3] -= cfg.retract * normal(0.0)'),
    (T + "planning.py", "            if best is None or cond < best[0]:",
     "            if best is None or cond > best[0]:"),
    (T + "planning.py", "traj.qdd[:, j] += 3.0 * a * w * w * s * (2.0 * c * c - s * s)",
     "traj.qdd[:, j] += 3.0 * a * w * w * s * (c * c - s * s)"),
    (T + "planning.py", "            turned[5] += turn\n", "            turned[4] += turn\n"),
    (T + "planning.py", "high = traj.q > self.r.q_max + 1e-9", "high = traj.q > self.r.q_max + 0.1"),
    (T + "planning.py", "if speed.max() > self.margin:", "if speed.max() > 1.0:"),
    # tasks.py
    (T + "tasks.py", 'allowed=[("gripper", "workpiece")]', "allowed=[]"),
    (T + "tasks.py", 'law="torque", torque_joints=6)', 'law="torque")'),
    (T + "tasks.py", 'if law == "rate" and "rate_gain" not in named and task in self.rate_gains:', "if False:"),
    (T + "tasks.py", "named.update((k, v) for k, v in self.goal.options.items() if k in GOAL_GAINS)", "pass"),
    (T + "goals.py", "if not lo <= value <= hi:", "if not lo < value < hi:"),
    (T + "goals.py", "if not 0.0 <= value <= MAX_PAYLOAD:", "if not 0.0 <= value <= 10 * MAX_PAYLOAD:"),
    (T + "goals.py", "if abs(norm - 1.0) > 1e-3:", "if abs(norm - 1.0) > 0.1:"),
    (T + "tasks.py", "if dp > self.grip_position or da > self.grip_angle:",
     "if dp > self.grip_position and da > self.grip_angle:"),
    # poses.py
    (T + "poses.py", "sols = robot.kin.ikine_solutions(T, zero)", "sols = robot.kin.ikine_all(T)"),
    (T + "poses.py", "for x in np.degrees(q)", "for x in q"),
    (T + "poses.py", "        q = robot.ikine(T, zero)\n", "        q = sols[-1]\n"),

    # -- irb1200_bag: the rosbag2/MCAP core ---------------------------------------------------
    # qos.py
    (B + "qos.py", "    return bool(profiles) and all(p[key] == value for p in profiles)",
     "    return all(p[key] == value for p in profiles)"),
    (B + "qos.py", "    if len(offers) == 1:\n", "    if offers:\n"),
    # writer.py
    (B + "writer.py", "        if not self._chunk_bytes:\n            self._chunk_opened = self._clock()",
     "        self._chunk_opened = self._clock()"),
    (B + "writer.py", "self._clock() - self._chunk_opened >= self._chunk_period_s",
     "self._clock() - self._chunk_opened > self._chunk_period_s"),
    (B + "writer.py", "if self._chunk_bytes >= self._chunk_size:", "if self._chunk_bytes > self._chunk_size:"),
    # clocks.py
    (B + "clocks.py", "t = max(time_ns, self._last.get(channel, 0))", "t = time_ns"),
    (B + "clocks.py", "due = started + (log_time - start_ns) / rate", "due = started + (log_time - start_ns) * rate"),
    (B + "clocks.py", "idle(min(start_ns + round((now - started) * rate), log_time - 1))",
     "idle(start_ns + round((now_ns() - started) * rate))"),
    # recovery.py
    (B + "recovery.py", "topics[topic.name].message_count += topic.message_count",
     "topics[topic.name].message_count = topic.message_count"),

    # -- irb1200_report -------------------------------------------------------------------
    # metrics.py
    (R + "metrics.py", "round(100 * (found.mass - truth.mass) / truth.mass, 4)",
     "round(100 * (found.mass - truth.mass) / found.mass, 4)"),
    (R + "metrics.py", 'and s.get("state") == "succeeded" and "mass" in s', 'and "mass" in s'),
    (R + "metrics.py", "err = np.degrees(q - seg.q[ticks - seg.start])",
     "err = np.degrees(q - seg.q[ticks - ticks[0]])"),
    (R + "metrics.py", "seg.start + int(round(skip / run.dt))", "seg.start + int(skip)"),
    (R + "metrics.py", 'window = (s["t"] >= t_contact + 0.3)', 'window = (s["t"] >= t_contact)'),
    # page.py
    (R + "page.py", 'f"{_num(m - 2 * s, 4)} … {_num(m + 2 * s, 4)} kg"', 'f"{_num(m - s, 4)} … {_num(m + s, 4)} kg"'),
    (R + "page.py", '"i": ("g m²", 1000.0)', '"i": ("g m²", 1.0)'),
    (R + "page.py", "[_num(tr[key][i - 1], 4) if key in tr else", "[_num(tr[key][i], 4) if key in tr else"),
    (R + "page.py", '">{esc(c)}</td>', '">{c}</td>'),
    # cell.py, context.py (the hull of the cell's outlines, a task's stretch of segments)
    (R + "cell.py", "while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:",
     "while len(out) >= 2 and turn(out[-2], out[-1], p) < 0:"),
    (R + "cell.py", "        return out[:-1]\n", "        return out\n"),
    (R + "context.py", "if out and out[-1].name == name:", "if out and any(r.name == name for r in out):"),
    (R + "context.py", "return list(dict.fromkeys(s.law for s in self.segments if s.law))",
     "return [s.law for s in self.segments if s.law]"),
    # study.py (the sweep's page)
    (R + "study.py", 'if row.get("state") == "succeeded" and x is not None', "if x is not None"),
    (R + "study.py", "if len(values) > 1 and all(", "if all("),
    (R + "study.py", "html.escape(str(row.get(c, '')))", "str(row.get(c, ''))"),
    # -- irb1200_control: watchdog.py ------------------------------------------------------
    (P + "watchdog.py", "if now - self.last_check >= self.late:", "if False:"),
    (P + "watchdog.py", "    def progress(self, now: float) -> None:\n        self.since = now",
     "    def progress(self, now: float) -> None:\n        pass"),
    (P + "watchdog.py", "return now - self.since > self.timeout", "return now - self.since >= self.timeout"),
    (P + "watchdog.py", "if not timeout > 0:", "if timeout < 0:"),
    # -- irb1200_bringup: study.py (a sweep's spec and rows) -------------------------------------
    (G + "study.py", "or runs < 1:", "or runs < 0:"),
    (G + "study.py", "or not args[0] < args[1]):", "or not args[0] <= args[1]):"),
    (G + "study.py", 'out["clearance_min_mm"] = min(clearances)', 'out["clearance_min_mm"] = max(clearances)'),
    (G + "study.py", '"com_error_z_mm": ("load", "com_error_mm", 2)', '"com_error_z_mm": ("load", "com_error_mm", 1)'),
    # sweep.py (leases, the ledger, the progress line)
    (G + "sweep.py", "self.cpu = cpus[(domain - DOMAINS.start) % len(cpus)]", "self.cpu = cpus[0]"),
    (G + "sweep.py", "fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)",
     "fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)"),
    (G + "sweep.py", "    def __exit__(self, *_) -> None:\n        os.close(self.fd)",
     "    def __exit__(self, *_) -> None:\n        pass"),
    (G + "sweep.py", "for line in reversed(lines):", "for line in lines:"),
    (G + "sweep.py", "if held.digest != spec.digest:", "if held.digest == spec.digest:"),
    (G + "sweep.py", "for run_id in sorted(self.rows):", "for run_id in self.rows:"),
    (G + "sweep.py", '"attempts": attempts,', '"attempts": 1,'),
    (G + "sweep.py", "seconds = per_run * (n - self.done)", "seconds = per_run * n"),
    (G + "sweep.py", "running = sum(self.workers is None or w in self.workers for w in self.running.values())",
     "running = len(self.running)"),
    # registry.py (the graph, the plant's start gate)
    (G + "registry.py", "everything = sum(node.role in (RECORDER, SERVER) for node in nodes)",
     "everything = sum(node.role == RECORDER for node in nodes)"),
    (G + "registry.py", "(view or n.role != VIEW)", "(True or n.role != VIEW)"),
    (G + "registry.py", "if (n := readers[topic] + everything)", "if (n := readers[topic])"),
    # -- irb1200_foxglove: bridge.py -------------------------------------------------------------
    (F + "bridge.py", "return {topic: hz for topic, hz in rates.items() if hz > 0.0}", "return rates"),
    (F + "bridge.py", "if last is not None and now - last < period:",
     "if last is not None and now - last < period / 2:"),
    (F + "bridge.py", "return isinstance(value, int | float) and not isinstance(value, bool)",
     "return isinstance(value, int | float)"),
    (F + "bridge.py", "if not dot or not name or node not in nodes:", "if not dot or node not in nodes:"),
]


def run_unit_tests(src: Path) -> tuple[bool, float]:
    """True when the unit tests fail (the fault is caught), and how long they took."""
    path = ":".join(str(src / pkg) for pkg in PACKAGES)
    env = dict(os.environ, PYTHONPATH=path)
    start = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-m", UNIT,
                          str(ROOT / "tests")], env=env, capture_output=True, text=True, cwd=ROOT)
    return out.returncode != 0, time.monotonic() - start


def copy_sources(tmp: Path, name: str) -> Path:
    """A copy of the packages' sources under tmp/name (one per job: each job mutates its own)."""
    src = tmp / name
    for pkg in PACKAGES:
        shutil.copytree(SRC / pkg, src / pkg, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    return src


def try_fault(src: Path, rel: str, original: str, fault: str) -> dict:
    """Run the unit tests against the copy `src` with this one fault in, then take it out again."""
    file = src / rel
    text = file.read_text()
    file.write_text(text.replace(original, fault))
    try:
        caught, seconds = run_unit_tests(src)
    finally:
        file.write_text(text)
    return {"file": Path(rel).name, "fault": fault.strip(), "caught": caught, "s": round(seconds, 1)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="faults of this file name only (e.g. plant.py)")
    parser.add_argument("--jobs", type=int, default=1, help="faults tried at once, each on its own copy (default 1)")
    args = parser.parse_args()
    faults = [f for f in FAULTS if not args.only or Path(f[0]).name == args.only]
    for rel, original, _ in faults:
        if (SRC / rel).read_text().count(original) != 1:
            raise SystemExit(f"{rel}: the text to mutate is not there exactly once: {original!r}")
    started = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        copies = queue.Queue()
        for k in range(max(1, args.jobs)):
            copies.put(copy_sources(Path(tmp), f"src{k}"))
        src = copies.get()
        caught, elapsed = run_unit_tests(src)
        copies.put(src)
        if caught:
            raise SystemExit("the unit tests fail without any fault: fix them first")

        def attempt(fault):
            src = copies.get()
            try:
                row = try_fault(src, *fault)
            finally:
                copies.put(src)
            print(f"{'caught' if row['caught'] else 'MISSED':7s} {row['file']:22s} {row['fault'][:80]}", flush=True)
            return row

        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            rows = list(pool.map(attempt, faults))
    missed = [r for r in rows if not r["caught"]]
    print(f"\n{len(rows) - len(missed)} of {len(rows)} faults caught by the unit tests "
          f"({elapsed:.0f} s a run unmutated, {time.monotonic() - started:.0f} s in all, {max(1, args.jobs)} at once)")
    print(json.dumps({"faults": len(rows), "caught": len(rows) - len(missed), "missed": missed}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
