"""Bag recorder benchmark: lossless JointState throughput, and CPU share at a 1 kHz mission.

Runs the installed `bag_recorder` and the test publisher (tools/bag_publisher.py) as separate
processes on a ROS_DOMAIN_ID of their own:

1. Throughput: JointState (6 joints) alone at rising rates; a rate counts as sustained when
   the publisher (reliable, keep-all: a slow reader would slow it down) reaches >= 95% of it
   and the bag holds every message it published.
2. CPU: the recorder's share of one core (utime+stime from /proc, steady window) while it
   records a 1 kHz stream: the mission's topic set (JointState x3, WrenchStamped and /clock at
   1 kHz on sim time, Float64 at 50 Hz, String at 10 Hz), and the tests' stream (JointState and
   WrenchStamped at 1 kHz, Float64 at 50 Hz, String at 10 Hz, wall time).

Prints a table and one JSON line. Usage: .venv/bin/python bench/bag_bench.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from irb1200_bag.reader import Bag

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / ".venv" / "bin"
PUBLISHER = ROOT / "tools" / "bag_publisher.py"
ENV = {**os.environ, "ROS_DOMAIN_ID": str(150 + os.getpid() % 50), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
TICK_S = 1 / os.sysconf("SC_CLK_TCK")
RATES = (2_000, 5_000, 10_000, 15_000, 20_000, 30_000)
MISSION = ["--joint-state-topics", "3", "--clock", "1000.0", "--clock-subscribers", "2"]


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * TICK_S  # utime, stime (all threads)


def record(bag: Path, publisher_args: list[str], recorder_args: list[str], cpu_window: tuple[float, float]) -> dict:
    """One recording: recorder + publisher; returns published/recorded counts, bytes, CPU share."""
    recorder = subprocess.Popen([BIN / "bag_recorder", "--ros-args", "-p", f"output:={bag}", *recorder_args],
                                env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    publisher = subprocess.Popen([BIN / "python", PUBLISHER, *publisher_args], env=ENV, stdout=subprocess.PIPE,
                                 text=True)
    lines = []
    started = threading.Event()

    def read_stdout():
        for line in publisher.stdout:
            if line.startswith("START"):
                started.set()
            lines.append(line)

    reader = threading.Thread(target=read_stdout, daemon=True)
    reader.start()
    if not started.wait(60):
        raise RuntimeError("publisher never matched the recorder")
    t0 = time.monotonic()
    time.sleep(cpu_window[0])
    cpu0 = cpu_seconds(recorder.pid)
    time.sleep(cpu_window[1] - cpu_window[0])
    cpu1 = cpu_seconds(recorder.pid)
    publisher.wait(timeout=120)
    reader.join()
    recorder.send_signal(signal.SIGINT)
    recorder.wait(timeout=60)
    report = json.loads(lines[-1])
    recorded = {t.name: t.message_count for t in Bag(bag).info.topics}
    js_bytes = sum(len(data) for topic, _, data in Bag(bag).messages() if topic == "/bench/joint_states")
    return {
        "published": report["counts"],
        "recorded": {topic: recorded.get(topic, 0) for topic in report["counts"]},
        "publish_seconds": report["publish_seconds"],
        "joint_state_bytes": js_bytes,
        "cpu_share": (cpu1 - cpu0) / (cpu_window[1] - cpu_window[0]),
        "elapsed": time.monotonic() - t0,
    }


def throughput(tmp: Path, rates, seconds: float) -> list[dict]:
    rows = []
    for rate in rates:
        run = record(tmp / f"rate_{rate}", ["--prefix", "/bench", "--rate", str(rate), "--duration", str(seconds),
                                            "--wrench-every", "0", "--float-every", "0", "--string-every", "0"],
                     ["-p", "topics:=[/bench/joint_states]"], (0.5, seconds - 0.2))
        published = run["published"]["/bench/joint_states"]
        achieved = published / run["publish_seconds"]
        lossless = run["recorded"]["/bench/joint_states"] == published
        rows.append({"target_hz": rate, "achieved_hz": round(achieved), "lossless": lossless,
                     "sustained": lossless and achieved >= 0.95 * rate,
                     "mb_per_s": run["joint_state_bytes"] / run["publish_seconds"] / 1e6,
                     "cpu_share": run["cpu_share"]})
        if not rows[-1]["sustained"]:
            break
    return rows


def cpu_at_1khz(tmp: Path, name: str, extra_publisher: list[str], extra_recorder: list[str], seconds: float) -> dict:
    run = record(tmp / name, ["--prefix", "/bench", "--duration", str(seconds), *extra_publisher],
                 extra_recorder, (2.0, seconds - 0.5))
    lossless = all(run["recorded"][t] == n for t, n in run["published"].items())
    rate = sum(run["published"].values()) / run["publish_seconds"]
    return {"stream": name, "messages_per_s": round(rate), "lossless": lossless, "cpu_share": run["cpu_share"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="shorter runs, fewer rates")
    args = parser.parse_args()
    rate_seconds, stream_seconds = (2.0, 6.0) if args.quick else (4.0, 12.0)
    with tempfile.TemporaryDirectory(prefix="bag_bench_") as tmp:
        tmp = Path(tmp)
        rows = throughput(tmp, RATES[1:4] if args.quick else RATES, rate_seconds)
        cpu = [
            cpu_at_1khz(tmp, "mission_topics_sim_time", MISSION, ["-p", "use_sim_time:=true"], stream_seconds),
            cpu_at_1khz(tmp, "js_wrench_float_string", [], [], stream_seconds),
        ]
    best = max((r for r in rows if r["sustained"]), key=lambda r: r["target_hz"], default=None)
    print(f"bag_recorder on {os.cpu_count()} cores (publisher in its own process on the same cores)")
    print(f"{'JointState target':>18} {'achieved':>9} {'lossless':>9} {'MB/s':>6} {'recorder CPU':>13}")
    for r in rows:
        print(f"{r['target_hz']:>15} Hz {r['achieved_hz']:>6} Hz {'yes' if r['lossless'] else 'NO':>9} "
              f"{r['mb_per_s']:>6.2f} {100 * r['cpu_share']:>12.0f}%")
    print(f"{'1 kHz stream':>26} {'msgs/s':>8} {'lossless':>9} {'recorder CPU (% of one core)':>29}")
    for c in cpu:
        print(f"{c['stream']:>26} {c['messages_per_s']:>8} {'yes' if c['lossless'] else 'NO':>9} "
              f"{100 * c['cpu_share']:>28.1f}%")
    print(json.dumps({
        "max_lossless_joint_state_hz": best and best["achieved_hz"],
        "max_lossless_mb_per_s": best and round(best["mb_per_s"], 3),
        "throughput": rows,
        "cpu_1khz": cpu,
    }))


if __name__ == "__main__":
    main()
