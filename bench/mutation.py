"""Mutation testing of the cores: put one small fault at a time into a copy of the packages'
sources (the kind a refactor introduces: a sign, a bound, a branch), run the ROS-free unit
tests (`make test-unit`'s selection) against that copy, and report which faults they miss.
Prints a table, then one JSON line.

    .venv/bin/python bench/mutation.py [--only plant.py]

The copy is put first on PYTHONPATH, so the installed packages are never touched.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "ros2_ws" / "src"
PACKAGES = ("irb1200_description", "irb1200_control", "irb1200_tasks")
UNIT = "not ros and not mission and not cli"

# (package/module path, the original text, the fault)
FAULTS = [
    ("irb1200_control/irb1200_control/plant.py", "x = math.copysign(tau_max[j], x)",
     "x = math.copysign(2 * tau_max[j], x)"),
    ("irb1200_control/irb1200_control/plant.py", "vk = (x - q0[j]) / dt if kind == POSITION else x",
     "vk = (x - q0[j]) / dt if kind == VELOCITY else x"),
    ("irb1200_control/irb1200_control/plant.py", "                vs[j] = 0.0\n", "                pass\n"),
    ("irb1200_control/irb1200_control/plant.py", "            q += v * h", "            q += v * dt"),
    ("irb1200_control/irb1200_control/plant.py", "f_n = max(0.0, self.k * delta - self.c * (v_centre @ n))",
     "f_n = self.k * delta - self.c * (v_centre @ n)"),
    ("irb1200_control/irb1200_control/plant.py", "friction = -self.mu * f_n * v_slip",
     "friction = self.mu * f_n * v_slip"),
    ("irb1200_control/irb1200_control/plant.py", "if delta <= 0.0 or overlap <= 0.0",
     "if delta <= 0.0 and overlap <= 0.0"),
    ("irb1200_control/irb1200_control/plant.py", "if len(found) != 1:", "if not found:"),
    ("irb1200_control/irb1200_control/plant.py", "self.v[:] = 0.0\n        self.tau", "self.tau"),
    ("irb1200_control/irb1200_control/laws.py", "v_cmd = -g.rate_gain * (q - q_d)", "v_cmd = g.rate_gain * (q - q_d)"),
    ("irb1200_control/irb1200_control/laws.py", "if g.rate_feedforward:\n                v_cmd += qd_d",
     "if not g.rate_feedforward:\n                v_cmd += qd_d"),
    ("irb1200_control/irb1200_control/laws.py", "a[:m] = qdd_d[:m] - g.kd * (v[:m] - qd_d[:m])",
     "a[:m] = qdd_d[:m] + g.kd * (v[:m] - qd_d[:m])"),
    ("irb1200_control/irb1200_control/laws.py", "q_next = ref.q[min(k + 1, len(ref.q) - 1)]", "q_next = ref.q[k]"),
    ("irb1200_control/irb1200_control/laws.py", "stop_time = max(stop_time - (tick - issued) * self.dt, 2 * self.dt)",
     "stop_time = max(stop_time + (tick - issued) * self.dt, 2 * self.dt)"),
    ("irb1200_control/irb1200_control/laws.py", "self.push = f_d + g.force_kp * err + g.force_ki * self.integral",
     "self.push = f_d + g.force_kp * err - g.force_ki * self.integral"),
    ("irb1200_control/irb1200_control/laws.py", "if self.torque_joints not in (3, 6):",
     "if self.torque_joints not in (3, 4, 6):"),
    ("irb1200_control/irb1200_control/encoder.py", "return [round(x / step) * step for x in q]",
     "return [int(x / step) * step for x in q]"),
    ("irb1200_control/irb1200_control/encoder.py", "if not (np.isfinite(step_rad) and step_rad > 0):",
     "if not np.isfinite(step_rad):"),
    ("irb1200_control/irb1200_control/state_estimation.py", "self.l1 = 2.0 * omega * dt", "self.l1 = omega * dt"),
    ("irb1200_control/irb1200_control/payload.py", "b[row] = tau[k, driven] - tau_robot[driven]",
     "b[row] = tau[k, driven] + tau_robot[driven]"),
    ("irb1200_control/irb1200_control/payload.py", "margin = min(N // 10, settle)", "margin = 0"),
    ("irb1200_control/irb1200_control/payload.py", "cov = (r @ r / dof)", "cov = (r @ r)"),
    ("irb1200_control/irb1200_control/cdr.py", "offset += -(offset - 4) % 8", "offset += -offset % 8"),
    ("irb1200_tasks/irb1200_tasks/planning.py", "for turn in (2 * math.pi, -2 * math.pi):",
     "for turn in (-2 * math.pi, 2 * math.pi):"),
    ("irb1200_tasks/irb1200_tasks/planning.py", "traj.qd[:, 5] += sign * turn * sd", "traj.qd[:, 5] += turn * sd"),
    ("irb1200_description/irb1200_description/kinematics.py",
     "ok = (cands >= self.p.q_min - 1e-9) & (cands <= self.p.q_max + 1e-9)", "ok = (cands >= self.p.q_min - 1e-9)"),
    ("irb1200_description/irb1200_description/kinematics.py",
     "return bool(np.all(q >= self.p.q_min - tol) and np.all(q <= self.p.q_max + tol))",
     "return bool(np.all(q >= self.p.q_min - tol))"),
    ("irb1200_description/irb1200_description/kinematics.py", "good = agree & has", "good = has"),
    ("irb1200_description/irb1200_description/kinematics.py",
     "inside = (cands >= self.p.q_min - 1e-9) & (cands <= self.p.q_max + 1e-9)",
     "inside = cands >= self.p.q_min - 1e-9"),
    ("irb1200_description/irb1200_description/scene.py", "out[row, j - 1] = chain + self.reach[b]",
     "out[row, j - 1] = 0.3 * (chain + self.reach[b])"),
    ("irb1200_description/irb1200_description/scene.py", "            elif d < floor:\n", "            elif False:\n"),
    ("irb1200_description/irb1200_description/scene.py", "        if travel < 1.0:\n", "        if travel < 10.0:\n"),
    ("irb1200_tasks/irb1200_tasks/tasks.py", 'allowed=[("gripper", "workpiece")]', "allowed=[]"),
    ("irb1200_tasks/irb1200_tasks/planning.py", 'T[:3, 3] += float(cfg["retract"]) * normal(0.0)',
     'T[:3, 3] -= float(cfg["retract"]) * normal(0.0)'),
    # the full load identification
    ("irb1200_description/irb1200_description/load.py", "    if c > a + b:\n", "    if c > a + b + a:\n"),
    ("irb1200_description/irb1200_description/load.py", "    if moments[0] <= 0.0:\n", "    if moments[0] < -1.0:\n"),
    ("irb1200_description/irb1200_description/load.py", "J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o",
     "J[:3, :3] = np.trace(I_o) * np.eye(3) - I_o"),
    ("irb1200_control/irb1200_control/payload.py", "qs, qd, qdd = ref[0] + e, ref[1] + ed, ref[2] + edd",
     "qs, qd, qdd = ref[0] + e, ref[1] + ed, ref[2]"),
    ("irb1200_control/irb1200_control/payload.py", "            weights = 1.0 / np.maximum(rms, 1e-9)\n",
     "            weights = np.ones_like(rms)\n"),
    ("irb1200_control/irb1200_control/payload.py", "        if projected:\n            theta = consistent",
     "        if False:\n            theta = consistent"),
    ("irb1200_control/irb1200_control/payload.py", "A, b = A[keep][:, driven], b[keep][:, driven]",
     "A, b = A[keep], b[keep]"),
    ("irb1200_control/irb1200_control/payload.py", "if trial < cost:", "if trial > cost:"),
    ("irb1200_tasks/irb1200_tasks/planning.py", "            if best is None or cond < best[0]:",
     "            if best is None or cond > best[0]:"),
    ("irb1200_tasks/irb1200_tasks/planning.py", "traj.qdd[:, j] += 3.0 * a * w * w * s * (2.0 * c * c - s * s)",
     "traj.qdd[:, j] += 3.0 * a * w * w * s * (c * c - s * s)"),
    ("irb1200_tasks/irb1200_tasks/planning.py", "            turned[5] += turn\n", "            turned[4] += turn\n"),
    ("irb1200_tasks/irb1200_tasks/tasks.py", 'law="torque", torque_joints=6)', 'law="torque")'),
    ("irb1200_control/irb1200_control/plant.py", "                self.robot.attach_load(self.load)\n",
     "                self.robot.attach_payload(self.load.mass)\n"),
]


def run_unit_tests(src: Path) -> tuple[bool, float]:
    """True when the unit tests fail (the fault is caught), and how long they took."""
    path = ":".join(str(src / pkg) for pkg in PACKAGES)
    env = dict(os.environ, PYTHONPATH=path)
    start = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-m", UNIT,
                          str(ROOT / "tests")], env=env, capture_output=True, text=True, cwd=ROOT)
    return out.returncode != 0, time.monotonic() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="faults of this file name only (e.g. plant.py)")
    args = parser.parse_args()
    faults = [f for f in FAULTS if not args.only or Path(f[0]).name == args.only]
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "src"
        for pkg in PACKAGES:
            shutil.copytree(SRC / pkg, src / pkg, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
        caught, elapsed = run_unit_tests(src)
        if caught:
            raise SystemExit("the unit tests fail without any fault: fix them first")
        rows = []
        for rel, original, fault in faults:
            file = src / rel
            text = file.read_text()
            if text.count(original) != 1:
                raise SystemExit(f"{rel}: the text to mutate is not there exactly once: {original!r}")
            file.write_text(text.replace(original, fault))
            try:
                caught, seconds = run_unit_tests(src)
            finally:
                file.write_text(text)
            rows.append({"file": Path(rel).name, "fault": fault.strip(), "caught": caught, "s": round(seconds, 1)})
            print(f"{'caught' if caught else 'MISSED':7s} {Path(rel).name:22s} {fault.strip()[:80]}", flush=True)
    missed = [r for r in rows if not r["caught"]]
    print(f"\n{len(rows) - len(missed)} of {len(rows)} faults caught by the unit tests "
          f"({elapsed:.0f} s a run unmutated)")
    print(json.dumps({"faults": len(rows), "caught": len(rows) - len(missed), "missed": missed}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
