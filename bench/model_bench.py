"""Model core speed: µs per call of fkine, closed-form ikine, M, g and forward dynamics, and
side by side the Robotics Toolbox for Python's ikine_LM and rne on the same DH model.

    .venv/bin/python bench/model_bench.py [--rtb-python PATH]

The Toolbox is not a project dependency: give --rtb-python a Python that has
roboticstoolbox-python installed (`python3 -m venv /tmp/rtb && /tmp/rtb/bin/pip install
roboticstoolbox-python pyyaml`); the Toolbox part runs there and reads the same config file.
Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
import time

import numpy as np

RTB_SCRIPT = r"""
import json, sys, time, warnings
import numpy as np, yaml
warnings.filterwarnings("ignore")
import roboticstoolbox as rtb
from spatialmath import SE3
cfg = yaml.safe_load(open(sys.argv[1]))["robot"]
dh, mass = cfg["dh"], cfg["mass"]
links = []
for i in range(6):
    I = np.diag(cfg["inertia_diag"][i])
    links.append(rtb.RevoluteDH(d=dh["d"][i], a=dh["a"][i], alpha=dh["alpha"][i], offset=dh["offset"][i],
                                m=mass[i], r=cfg["com"][i], I=I, Jm=cfg["armature"][i], G=1.0))
robot = rtb.DHRobot(links, name="irb1200")
robot.gravity = cfg["gravity"]
qs = json.loads(sys.argv[2])
targets = [SE3(robot.fkine(np.array(q)).A) for q in qs]
# ikine_LM at tol 1e-12 from a fixed seed near the solution (as a user would warm-start)
t0 = time.perf_counter(); errs = []; ok = 0
for q, T in zip(qs, targets):
    sol = robot.ikine_LM(T, q0=np.array(q) + 0.1, tol=1e-12, ilimit=100, slimit=1)
    ok += bool(sol.success)
    errs.append(float(np.abs(robot.fkine(sol.q).A - T.A).max()))
t_ik = (time.perf_counter() - t0) / len(qs)
qd = np.full(6, 0.3); qdd = np.full(6, 0.2)
t0 = time.perf_counter()
for q in qs:
    robot.rne(np.array(q), qd, qdd)
t_rne = (time.perf_counter() - t0) / len(qs)
print(json.dumps({"ikine_LM_us": t_ik * 1e6, "ikine_LM_success": ok / len(qs), "ikine_LM_max_err": max(errs),
                  "rne_us": t_rne * 1e6}))
"""


def per_call_us(fn, args_list) -> float:
    t0 = time.perf_counter()
    for args in args_list:
        fn(*args)
    return (time.perf_counter() - t0) / len(args_list) * 1e6


def main() -> int:
    logging.disable(logging.WARNING)
    from irb1200_description import params as params_mod
    from irb1200_description.model import Robot

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rtb-python", help="a Python with roboticstoolbox-python installed")
    parser.add_argument("--poses", type=int, default=300)
    args = parser.parse_args()

    robot = Robot()
    r = robot.params.robot
    rng = np.random.default_rng(0)
    lo, hi = np.maximum(r.q_min, -np.pi + 0.1), np.minimum(r.q_max, np.pi - 0.1)
    qs = [rng.uniform(lo, hi) for _ in range(args.poses)]
    Ts = [robot.kin.fkine(q) for q in qs]
    qd, qdd, tau = np.full(6, 0.3), np.full(6, 0.2), np.full(6, 1.0)
    errors = []
    for q, T in zip(qs, Ts, strict=True):
        sol = robot.ikine(T, q)
        errors.append(float(np.abs(robot.kin.fkine(sol) - T).max()))
    ours = {
        "fkine_dh_us": per_call_us(robot.kin.fkine, [(q,) for q in qs]),
        "fkine_pinocchio_us": per_call_us(robot.fkine, [(q,) for q in qs]),
        "ikine_analytic_us": per_call_us(robot.ikine, list(zip(Ts, qs, strict=True))),
        "ikine_analytic_max_err": max(errors),
        "inertia_us": per_call_us(robot.inertia, [(q,) for q in qs]),
        "gravload_us": per_call_us(robot.gravload, [(q,) for q in qs]),
        "rne_us": per_call_us(robot.rne, [(q, qd, qdd) for q in qs]),
        "accel_us": per_call_us(robot.accel, [(q, qd, tau) for q in qs]),
    }
    result = {"ours": ours}
    if args.rtb_python:
        out = subprocess.run(
            [args.rtb_python, "-c", RTB_SCRIPT, str(params_mod.default_config_path()),
             json.dumps([q.tolist() for q in qs[:100]])],
            capture_output=True, text=True, timeout=900,
        )
        if out.returncode != 0:
            print(out.stderr, file=sys.stderr)
            return 1
        result["rtb"] = json.loads(out.stdout.strip().splitlines()[-1])
        result["ikine_speedup"] = result["rtb"]["ikine_LM_us"] / ours["ikine_analytic_us"]
    print(f"{'call':34s} {'this project (us)':>18s} {'Robotics Toolbox (us)':>22s}")
    rtb = result.get("rtb", {})
    nan = float("nan")
    rows = [
        ("fkine (DH product / Pinocchio)", f"{ours['fkine_dh_us']:.1f} / {ours['fkine_pinocchio_us']:.1f}", ""),
        ("ikine (closed form / ikine_LM)", f"{ours['ikine_analytic_us']:.1f}", f"{rtb.get('ikine_LM_us', nan):.1f}"),
        ("  max pose error", f"{ours['ikine_analytic_max_err']:.1e}", f"{rtb.get('ikine_LM_max_err', nan):.1e}"),
        ("inertia M(q)", f"{ours['inertia_us']:.1f}", ""),
        ("gravload g(q)", f"{ours['gravload_us']:.1f}", ""),
        ("rne", f"{ours['rne_us']:.1f}", f"{rtb.get('rne_us', nan):.1f}"),
        ("accel (forward dynamics)", f"{ours['accel_us']:.1f}", ""),
    ]
    for name, a, b in rows:
        print(f"{name:34s} {a:>18s} {b:>22s}")
    if "ikine_speedup" in result:
        print(f"{'closed-form ikine speed-up':34s} {result['ikine_speedup']:17.1f}x")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
