"""`irb1200 report BAG --out DIR`: the report's files, its images, and its numbers.

The mission is the session's default one (conftest.py: `missions["torque_inprocess"]`, in one
process); the report is regenerated from the bag by the CLI in a separate process, and its
metrics are checked against the bag's raw messages, decoded and reduced here by code that
shares nothing with report.py but the bag reader: rclpy.serialization on the records of
irb1200_bag.reader.Bag, a forward kinematics written out from the DH table, numpy for the rest.
The figures themselves are also made from a synthetic run of a mission that stopped early.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
import subprocess
import sys
import time
import zlib
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import DT, leased_domain
from irb1200_description.load import LOAD_KEYS, Load
from irb1200_report import metrics
from irb1200_report.page import Table, estimate_table, html_table, load_table, tracking_table
from PIL import Image

BIN = Path(sys.executable).parent
IRB1200 = str(BIN / "irb1200")
DOMAIN = leased_domain()  # conftest: 0-99 the graph tests', 100-232 leased
ENV = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
CONFIG = yaml.safe_load(
    (Path(__file__).resolve().parents[1] / "ros2_ws/src/irb1200_description/config/irb1200.yaml").read_text()
)
DT_NS = round(1e9 / float(CONFIG["tasks"]["rate"]))
FIXED_FIGURES = ("10_payload_estimate.png", "10_load_identification.png", "11_tool_path.png", "12_key_poses.png",
                 "13_view_3d.png")


# -- the bag, read independently -------------------------------------------------------------
def tick(stamp) -> int:
    return round((stamp.sec * 1_000_000_000 + stamp.nanosec) / DT_NS)


def read_bag(path: Path) -> dict:
    from diagnostic_msgs.msg import DiagnosticStatus
    from irb1200_bag.reader import Bag
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory

    types = {
        "/joint_states": JointState,
        "/joint_controller/joint_trajectory": JointTrajectory,
        "/task_status": String,
        "/plant/status": DiagnosticStatus,
    }
    states: dict[int, np.ndarray] = {}
    trajectories: list[tuple[int, np.ndarray]] = []
    statuses: list[dict] = []
    grip = None
    for topic, _, data in Bag(path).messages(list(types)):
        msg = deserialize_message(data, types[topic])
        if topic == "/joint_states":
            states[tick(msg.header.stamp)] = np.array(msg.position)
        elif topic == "/joint_controller/joint_trajectory" and msg.points:
            trajectories.append((tick(msg.header.stamp), np.array([p.positions for p in msg.points])))
        elif topic == "/task_status":
            statuses.append(json.loads(msg.data))
        elif grip is None:
            values = {kv.key: kv.value for kv in msg.values}
            if values.get("holding") == "true":
                grip = int(values["tick"])
    return {"states": states, "trajectories": trajectories, "statuses": statuses, "grip": grip}


def tracking(states: dict, start: int, ref: np.ndarray, skip: int = 0) -> tuple[np.ndarray, np.ndarray, int]:
    """RMS and max |actual - reference| per joint (deg) over the ticks the bag has."""
    errs = [states[start + k] - ref[k] for k in range(skip, len(ref)) if start + k in states]
    e = np.degrees(np.array(errs))
    return np.sqrt((e**2).mean(axis=0)), np.abs(e).max(axis=0), len(errs)


def dh_fkine(q) -> np.ndarray:
    dh = CONFIG["robot"]["dh"]
    T = np.eye(4)
    for th, a, d, al, off in zip(q, dh["a"], dh["d"], dh["alpha"], dh["offset"], strict=True):
        ct, st, ca, sa = math.cos(th + off), math.sin(th + off), math.cos(al), math.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d],
                          [0, 0, 0, 1]])
    return T


def png_size(path: Path) -> tuple[int, int]:
    """Width, height of a PNG, after checking its signature, every chunk's CRC and IEND."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name}: not a PNG"
    pos, chunks = 8, []
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length : pos + 12 + length])
        assert zlib.crc32(kind + body) == crc, f"{path.name}: bad CRC in {kind!r}"
        chunks.append(kind)
        pos += 12 + length
    assert chunks[0] == b"IHDR" and chunks[-1] == b"IEND", f"{path.name}: chunks {chunks[:3]}...{chunks[-2:]}"
    ihdr = data[16:24]
    return struct.unpack(">II", ihdr)


def task_names(statuses: list[dict]) -> list[str]:
    """The tasks that had motion segments, in order (one tracking figure each)."""
    names = []
    for s in statuses:
        if s.get("segment"):
            name = s["segment"].split("/", 1)[0]
            if not names or names[-1] != name:
                names.append(name)
    return names


# -- fixtures ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mission_bag(missions) -> Path:
    return missions["torque_inprocess"]


@pytest.fixture(scope="module")
def report(mission_bag, tmp_path_factory) -> tuple[Path, float]:
    out = tmp_path_factory.mktemp("report") / "out"
    start = time.monotonic()
    proc = subprocess.run([IRB1200, "report", str(mission_bag), "--out", str(out)], env=ENV, capture_output=True,
                          text=True, timeout=300)
    elapsed = time.monotonic() - start
    assert proc.returncode == 0, f"report failed:\n{proc.stdout}\n{proc.stderr}"
    return out, elapsed


@pytest.fixture(scope="module")
def raw(mission_bag) -> dict:
    return read_bag(mission_bag)


# -- the recorded mission --------------------------------------------------------------------
@pytest.mark.mission
def test_report_files(report, raw):
    out, elapsed = report
    print(f"irb1200 report took {elapsed:.1f} s")
    names = task_names(raw["statuses"])
    assert names[:3] == ["pick", "identify_load", "laser"], names
    expected = [f"{k:02d}_tracking_{name}.png" for k, name in enumerate(names, start=1)]
    expected += [*FIXED_FIGURES, "metrics.json", "report.md", "report.html"]
    missing = [name for name in expected if not (out / name).is_file()]
    assert not missing, f"missing {missing}; have {sorted(p.name for p in out.iterdir())}"
    md = (out / "report.md").read_text(encoding="utf-8")
    page = (out / "report.html").read_text(encoding="utf-8")
    figures = sorted(out.glob("*.png")) + sorted(out.glob("*.gif"))
    for path in figures:  # every figure is shown on both pages
        assert f"]({path.name})" in md, f"{path.name} not in report.md"
        assert f'<img src="{path.name}"' in page, f"{path.name} not in report.html"
    # self-contained apart from the figures: no remote resources, no scripts
    assert not re.search(r"""(src|href)=["']https?:""", page) and "<script" not in page
    assert page.rstrip().endswith("</html>")


@pytest.mark.mission
def test_report_images(report):
    out, _ = report
    for path in sorted(out.glob("*.png")):
        width, height = png_size(path)
        assert 500 <= width <= 3000 and 350 <= height <= 3000, f"{path.name}: {width} x {height}"
        assert 15_000 <= path.stat().st_size <= 3_000_000, f"{path.name}: {path.stat().st_size} bytes"
        with Image.open(path) as img:
            assert img.size == (width, height)
            assert img.text.get("Title"), f"{path.name}: no title in its metadata"
            pixels = np.asarray(img.convert("L"))
        # a drawing, not a blank: mostly white paper with a fair share of ink
        ink = (pixels < 200).mean()
        assert 0.01 < ink < 0.6, f"{path.name}: {ink:.1%} of the pixels are dark"
    from irb1200_report.animation import GIF_FRAMES

    gif_path = out / "14_mission.gif"
    with Image.open(gif_path) as gif:
        assert gif.format == "GIF" and gif.n_frames == GIF_FRAMES, (gif.format, gif.n_frames)
        assert max(gif.size) <= 800
    assert gif_path.stat().st_size <= 3_000_000


@pytest.mark.mission
def test_the_same_bag_gives_the_same_animation(report, mission_bag, tmp_path):
    """No frame depends on how fast the machine renders: the GIF drawn here, in this process,
    is the CLI's to the byte."""
    from irb1200_report.animation import write_animation
    from irb1200_report.context import PlotContext
    from irb1200_report.run import load_run

    out, _ = report
    write_animation(PlotContext(load_run(mission_bag), metrics={}), tmp_path / "again.gif")
    assert (tmp_path / "again.gif").read_bytes() == (out / "14_mission.gif").read_bytes()


@pytest.mark.mission
def test_report_metrics_match_bag(report, raw):
    out, _ = report
    data = json.loads((out / "metrics.json").read_text())
    states, trajectories = raw["states"], raw["trajectories"]
    assert len(data["segments"]) == len(trajectories)
    info = {round(s["stamp"] * 1e9 / DT_NS): s for s in raw["statuses"] if s.get("segment")}
    for seg, (start, ref) in zip(data["segments"], trajectories, strict=True):
        label = info.get(start, {}).get("segment", "hold")
        assert seg["label"] == label
        assert seg["start_s"] == pytest.approx(start * DT_NS * 1e-9, abs=1e-3)
        assert seg["duration_s"] == pytest.approx((len(ref) - 1) * DT_NS * 1e-9, abs=1e-3)
        for key, skip in (("tracking", 0), ("tracking_after_50ms", round(0.05e9 / DT_NS))):
            rms, mx, n = tracking(states, start, ref, skip)
            got = seg[key]
            assert got["samples"] == n, (label, key)
            np.testing.assert_allclose(got["max_deg"], mx, atol=2e-5, err_msg=f"{label} {key} max")
            np.testing.assert_allclose(got["rms_deg"], rms, atol=2e-5, err_msg=f"{label} {key} rms")
    # the segment that moves most has a tracking error worth the name, and the table shows it
    laser = next(s for s in data["segments"] if s["label"] == "laser/approach")
    assert max(laser["tracking"]["max_deg"][:3]) > 1e-3
    # grip: tick from /plant/status, pose error by a DH product written out here
    assert data["grip"]["tick"] == raw["grip"]
    T = dh_fkine(states[raw["grip"]])
    goal = np.array(CONFIG["tasks"]["pick_pose"])
    err_mm = 1000 * np.linalg.norm(T[:3, 3] - goal[:, 3])
    assert data["grip"]["position_error_mm"] == pytest.approx(err_mm, abs=1e-3)
    cos = np.clip((np.trace(goal[:, :3].T @ T[:3, :3]) - 1) / 2, -1, 1)
    assert data["grip"]["angle_error_deg"] == pytest.approx(math.degrees(math.acos(cos)), abs=2e-3)
    final = [s for s in raw["statuses"] if s.get("task") == "mission" and s.get("state") == "succeeded"]
    assert data["mission"] == {"state": "succeeded", "sim_time_s": final[-1]["stamp"]}
    # the pages show the bag's numbers
    md = (out / "report.md").read_text(encoding="utf-8")
    est = next(s for s in raw["statuses"] if s.get("task") == "identify_load" and "mass" in s)
    assert f"{est['mass']:.4f} ± {est['mass_std']:.4f} kg" in md
    # each task's tracking table: a column per segment, in mission order
    shown = [cell.strip() for line in md.splitlines() if line.startswith("| max θ2 (deg) |")
             for cell in line.strip("|").split("|")[1:]]
    assert shown == [f"{seg['tracking']['max_deg'][1]:.4f}" for seg in data["segments"]]
    assert f"{final[-1]['stamp']:.3f} s" in md


# -- the page's layout --------------------------------------------------------------------------
class Outline(HTMLParser):
    """report.html's structure in document order: each heading, image and table with the
    <section> it is in and, inside a side-by-side <div class="side">, the column (0, 1) it is
    in; and every link."""

    def __init__(self, page: str):
        super().__init__()
        self.items: list[dict] = []  # {"kind": "h2", "text": ...} / "img" (src, alt) / "table" (header, rows)
        self.links: list[tuple[str, str]] = []  # (href, text)
        self.section = ""
        self.divs: list[str] = []  # the open <div>s' classes
        self.columns: list[int] = []  # children seen of each open <div class="side">
        self.text: list[str] | None = None  # the text being collected (a heading, a link, a cell)
        self.href = ""
        self.table: dict | None = None
        self.feed(page)

    def where(self) -> dict:
        in_side = bool(self.divs) and len(self.divs) >= 2 and self.divs[-2] == "side"
        return {"section": self.section, "column": self.columns[-1] - 1 if in_side else None}

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.section = a.get("id", "")
        elif tag == "div":
            if self.divs and self.divs[-1] == "side":
                self.columns[-1] += 1
            self.divs.append(a.get("class", ""))
            if self.divs[-1] == "side":
                self.columns.append(0)
        elif tag in ("h1", "h2", "h3", "a", "th", "td"):
            self.text, self.href = [], a.get("href", "")
        elif tag == "img":
            self.items.append({"kind": "img", "src": a.get("src", ""), "alt": a.get("alt", ""), **self.where()})
        elif tag == "table":
            self.table = {"kind": "table", "header": [], "rows": [], **self.where()}
            self.items.append(self.table)
        elif tag == "tr" and self.table is not None:
            self.table["rows"].append([])

    def handle_endtag(self, tag):
        text = "".join(self.text or []).strip()
        if tag == "section":
            self.section = ""
        elif tag == "div":
            if self.divs.pop() == "side":
                self.columns.pop()
        elif tag in ("h1", "h2", "h3"):
            self.items.append({"kind": tag, "text": text, **self.where()})
        elif tag == "a":
            self.links.append((self.href, text))
        elif tag in ("th", "td") and self.table is not None:
            (self.table["header"] if tag == "th" else self.table["rows"][-1]).append(text)
        elif tag == "table":
            self.table["rows"] = [row for row in self.table["rows"] if row]
            self.table = None
        if tag in ("h1", "h2", "h3", "a", "th", "td"):
            self.text = None

    def handle_data(self, data):
        if self.text is not None:
            self.text.append(data)

    def of(self, kind: str, section: str | None = None) -> list[dict]:
        return [i for i in self.items if i["kind"] == kind and (section is None or i["section"] == section)]


TASK_TITLES = {"pick": "Pick", "identify_load": "Load identification", "laser": "Laser rust removal",
               "polish": "Polishing", "home": "Home"}


@pytest.mark.mission
def test_the_page_reads_outcome_first_then_the_mission_in_3d_then_each_task_beside_its_numbers(report, raw):
    """report.html as a reader meets it: the outcome against the targets, the GIF, a section per
    task in mission order with its figures beside its tables, the whole mission's figures last;
    links and pictures named by what they show; the load in one place."""
    out, _ = report
    page = Outline((out / "report.html").read_text(encoding="utf-8"))
    data = json.loads((out / "metrics.json").read_text())
    tasks = task_names(raw["statuses"])
    assert tasks == list(TASK_TITLES), tasks
    assert [h["text"] for h in page.of("h1")] == ["IRB 1200 mission report"]
    assert [(h["section"], h["text"]) for h in page.of("h2")] == [
        ("outcome", "Outcome"), ("view", "The mission in 3-D"), *TASK_TITLES.items(),
        ("mission", "The whole mission in the cell")]
    # the outcome: the page's first table, each headline figure beside its target
    outcome, *_ = page.of("table")
    assert outcome["section"] == "outcome" and outcome["header"] == ["", "result", "target", "met"]
    rows = {row[0]: row[1:] for row in outcome["rows"]}
    assert list(rows) == ["mission", "grip error vs g_pick", "identified load mass", "polishing force", "clearance",
                          "joint torques"]
    torque = data["torque"]
    assert rows["joint torques"] == [f"largest |τ|/τ_max {torque['peak_ratio']:.3f} ({torque['peak_segment']}), "
                                     "0 segments at a limit", "no segment at a limit", "yes"]
    assert 0.0 < torque["peak_ratio"] < 1.0  # the drives' limits never reached in the mission
    assert rows["mission"] == [f"succeeded at {data['mission']['sim_time_s']:.3f} s of sim time", "succeeded", "yes"]
    tolerance = CONFIG["tasks"]["grip_tolerance"]
    target = f"≤ {1000 * tolerance['position']:g} mm, ≤ {tolerance['angle_deg']:g} deg"
    assert rows["grip error vs g_pick"][1:] == [target, "yes"]
    assert rows["polishing force"][1] == f"{CONFIG['tasks']['polish']['force']:g} N along the contact normal"
    closest = min(c["clearance_mm"] for c in data["clearance"].values())
    assert rows["clearance"][0].startswith(f"{closest:.1f} mm (polish: ") and rows["clearance"][2] == "yes"
    # the pictures in reading order, each in its section; a task's beside its numbers
    expected = [("view", "14_mission.gif")]
    for k, name in enumerate(tasks, start=1):
        expected.append((name, f"{k:02d}_tracking_{name}.png"))
        expected += {"identify_load": [(name, "10_payload_estimate.png"), (name, "10_load_identification.png")],
                     "polish": [(name, "06_polish_force.png")]}.get(name, [])
    expected += [("mission", name) for name in ("11_tool_path.png", "12_key_poses.png", "13_view_3d.png")]
    images = page.of("img")
    assert [(i["section"], i["src"]) for i in images] == expected
    for name in tasks:
        assert {i["column"] for i in page.of("img", name)} == {0}, name
        assert {t["column"] for t in page.of("table", name)} == {1}, name
        tracking, *_ = page.of("table", name)  # the task's first numbers: its segments, side by side
        segments = [s for s in data["segments"] if s["label"].split("/")[0] == name]
        assert tracking["header"] == ["segment", *(s["label"].split("/", 1)[-1] for s in segments)]
        assert next(r for r in tracking["rows"] if r[0] == "max θ2 (deg)")[1:] == [
            f"{s['tracking']['max_deg'][1]:.4f}" for s in segments]
    assert [h["text"] for h in page.of("h3", "pick")][1] == "Grip"
    # pictures described, links named by what they show
    for image in images:
        alt = image["alt"]
        assert len(alt.split()) >= 2 and Path(image["src"]).stem not in alt and not re.search(r"figure \d", alt, re.I)
    assert len({i["alt"] for i in images}) == len(images), "two pictures with the same description"
    assert not [text for _, text in page.links if re.fullmatch(r"(figure|fig\.?)\s*\d+", text, re.I)]
    sections = {h["section"]: h["text"] for h in page.of("h2")}
    assert [(href, text) for href, text in page.links if href.startswith("#")] == [
        (f"#{key}", title) for key, title in sections.items()]
    # the load, once: one heading, its two tables, all in the section of the task that identified it
    load_headings = [h for h in page.items if h["kind"] in ("h2", "h3") and re.search(r"load|payload", h["text"], re.I)
                     and h["text"] not in TASK_TITLES.values()]
    assert [(h["section"], h["text"]) for h in load_headings] == [
        ("identify_load", "Identified load (tool0; inertia about the COM)")]
    mass_rows = [t for t in page.of("table") if any(r[0] == "estimated mass ± standard error" for r in t["rows"])]
    parameter_tables = [t for t in page.of("table") if "identified ± standard error" in t["header"]]
    assert [t["section"] for t in mass_rows + parameter_tables] == ["identify_load", "identify_load"]
    # report.md: the same parts in the same order
    md = (out / "report.md").read_text(encoding="utf-8")
    assert [line[3:] for line in md.splitlines() if line.startswith("## ")] == list(sections.values())


# -- a synthetic run: figures of a mission that stopped early ------------------------------------
def synthetic_run(failed_after_pick: bool):
    from irb1200_report.run import Run, Segment

    n = 600
    s = np.linspace(0.0, 1.0, n)[:, None]
    goal = np.radians([0.0, -12.6, -31.6, 0.0, -45.8, 0.0])
    ref = goal * (3 * s**2 - 2 * s**3)
    actual = ref + np.radians(0.05) * np.sin(40 * s)  # a visible tracking error
    statuses = [{"task": "mission", "state": "running", "stamp": 0.0}]
    if failed_after_pick:
        statuses.append({"task": "mission", "state": "failed", "stamp": 0.6, "reason": "test"})
    return Run(dt=1e-3, ticks=np.arange(n), q=actual, effort=np.zeros_like(actual),
               segments=[Segment("pick", "rate", 0, ref)],
               statuses=statuses, grip_tick=None)


def test_figures_of_a_short_run(tmp_path):
    from irb1200_report import drawing, labels, page
    from irb1200_report.metrics import metrics

    run = synthetic_run(failed_after_pick=True)
    data = metrics(run)
    paths = drawing.write_plots(run, data, tmp_path, animate=False)
    assert [p.name for p in paths] == ["01_tracking_pick.png", "11_tool_path.png", "12_key_poses.png"]
    for path in paths:
        width, height = png_size(path)
        assert width >= 500 and height >= 350
        title, caption, task = labels.figure_text(path)
        assert title and caption and task == ("pick" if "tracking" in path.name else "")
    pages = page.write_page(run, data, paths, tmp_path)
    md = pages[0].read_text(encoding="utf-8")
    assert "| mission | failed (test) at 0.600 s of sim time | succeeded | no |" in md
    assert "Identified load" not in md and "| law | rate |" in md
    assert [line for line in md.splitlines() if line.startswith("## ")] == [
        "## Outcome", "## Pick", "## The whole mission in the cell"]


def test_the_figures_processes_do_not_keep_a_callers_signal_handlers(tmp_path):
    """irb1200 mission draws its report with its SIGINT/SIGTERM handlers set (they stop its
    graph). The drawing processes inherit them through the fork: a worker that caught the
    pool's SIGTERM would outlive the pool's close (a worker waiting for the queue's lock when
    the pool closes ends only by that signal), and the caller would wait for it for ever. So
    the leader and its workers let SIGTERM end them and leave SIGINT to the caller."""
    import os
    import signal

    from irb1200_report import drawing
    from irb1200_report.metrics import metrics

    def children(pid):
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]

    def mask(pid, field):
        line = next(ln for ln in Path(f"/proc/{pid}/status").read_text().splitlines() if ln.startswith(field))
        return int(line.split()[1], 16)

    run = synthetic_run(failed_after_pick=True)
    data = metrics(run)
    previous = {sig: signal.signal(sig, lambda *args: None) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        with drawing.Drawing(tmp_path, animate=False) as drawn:
            drawn.start(run)
            leader = drawn._leader.pid
            deadline = time.monotonic() + 60
            while len(children(leader)) < drawing.WORKERS:
                assert time.monotonic() < deadline, "the pool's workers never started"
                time.sleep(0.05)
            processes = [leader, *children(leader)]
            catches_sigterm = [pid for pid in processes if mask(pid, "SigCgt:") >> (signal.SIGTERM - 1) & 1]
            takes_sigint = [pid for pid in processes if not mask(pid, "SigIgn:") >> (signal.SIGINT - 1) & 1]
            if catches_sigterm:  # this test's exit would wait for them
                for pid in processes:
                    os.kill(pid, signal.SIGKILL)
            else:
                assert len(drawn.finish(data)) == 3
        assert catches_sigterm == [] and takes_sigint == []
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def test_payload_figure_with_true_mass(tmp_path):
    from irb1200_report import figures, labels
    from irb1200_report.context import PlotContext
    from irb1200_report.metrics import payload_estimate

    run = synthetic_run(failed_after_pick=False)
    run.statuses.append({"task": "estimate_payload", "state": "succeeded", "stamp": 0.6, "mass": 2.05,
                         "mass_std": 0.01})
    assert payload_estimate(run.statuses) == (2.05, 0.01)
    ctx = PlotContext(run, {}, true_mass=2.0)
    (plot,) = figures.fig_payload(ctx)
    path = figures.save(plot, tmp_path)
    assert "True mass (given): 2.0000 kg" in labels.figure_text(path).caption
    # the zoomed axes show the estimate's 2-sigma interval and the true mass
    lo, hi = plot.figure.axes[1].get_ylim()
    assert lo < 2.0 < 2.05 + 0.02 < hi


def test_the_convex_hull_is_counter_clockwise_without_inner_or_edge_points():
    from irb1200_report.cell import hull

    points = np.array([[2.0, 2.0], [0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [1.0, 0.0], [0.0, 2.0], [0.5, 1.5]])
    assert hull(points).tolist() == [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]


def test_segments_make_a_task_run_per_stretch_of_one_task_in_mission_order():
    from irb1200_report.context import group_tasks
    from irb1200_report.run import Segment

    q = np.zeros((10, 6))
    segments = [Segment(label, law, start, q) for label, law, start in (
        ("pick/approach", "torque", 0), ("pick/descend", "torque", 10), ("laser/approach", "torque", 20),
        ("laser/stroke", "rate", 30), ("pick/place", "torque", 40))]
    runs = group_tasks(segments)
    assert [(r.name, r.start, r.end, r.laws) for r in runs] == [
        ("pick", 0, segments[1].end, ["torque"]), ("laser", 20, segments[3].end, ["torque", "rate"]),
        ("pick", 40, segments[4].end, ["torque"])]


def test_batch_kinematics_matches_fkine():
    from irb1200_description import params
    from irb1200_description.kinematics import Kinematics
    from irb1200_report.context import fkine_all_batch

    kin = Kinematics(params.load().robot)
    q = np.random.default_rng(7).uniform(-3.0, 3.0, (20, 6))
    batch = fkine_all_batch(kin, q)
    for k in range(len(q)):
        np.testing.assert_allclose(batch[k], np.array(kin.fkine_all(q[k])), atol=1e-12)
        np.testing.assert_allclose(batch[k, -1], dh_fkine(q[k]), atol=1e-12)


# -- the bag's streams in bulk, the clearance's skip, the decimated lines ------------------------
@pytest.mark.mission
def test_the_recorded_streams_read_in_bulk_are_read_as_each_message_is(mission_bag):
    from irb1200_bag.reader import Bag
    from irb1200_plumbing import cdr

    messages = Bag(mission_bag).topic_messages(["/joint_states", "/ft_sensor/wrench"])
    states, wrenches = messages["/joint_states"].data, messages["/ft_sensor/wrench"].data
    assert len(states) > 10_000 and len(wrenches) > 10_000
    stamps, position, velocity, effort = cdr.joint_state_arrays(states)
    for k, data in enumerate(states):
        ns, _, p, v, e = cdr.read_joint_state(data)
        assert stamps[k] == ns
        assert (position[k].tolist(), velocity[k].tolist(), effort[k].tolist()) == (list(p), list(v), list(e))
    stamps, values = cdr.wrench_stamped_arrays(wrenches)
    for k, data in enumerate(wrenches):
        assert stamps[k] == cdr.leading_stamp_ns(data) and values[k].tolist() == cdr.wrench_stamped_values(data)


def fresh_queries(scene):
    """The scene with each distance query started afresh: Pinocchio starts each pair's GJK from
    its previous answer, which leaves the distances computed ~1 µm apart depending on the
    queries before; without that, a distance is a function of the joints alone."""
    import warnings

    view = scene.view

    def fresh(held, allowed=(), resting=frozenset()):
        v = view(held, allowed, resting)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            for request in v.data.distanceRequests:
                request.enable_cached_gjk_guess = False
        return v

    scene.view = fresh
    return scene


def every_sample(scene, qs, held: bool, allowed=()) -> tuple[float, tuple | None]:
    """The clearance and pair of a path measured at every sample (the report's loop before)."""
    resting = scene.touching(qs[0], held, allowed)
    best, closest = math.inf, None
    for q in qs:
        view = scene.view(held, allowed, frozenset(resting))
        d, pair, _ = scene.closest(q, view)
        floors = dict(resting)
        pressed = scene.watch_resting(view, resting)
        if pressed is not None:
            d, pair = scene.pair_distance(view, pressed) - floors[pressed], scene.pair_names(pressed)
        if d < best:
            best, closest = d, pair
    return best, closest


def test_the_clearance_skips_samples_yet_finds_every_samples_minimum_and_pair():
    """Scene.trace, which skips the samples the joints' travel proves cannot come lowest, against
    every sample measured, on the mission's planned segments (the grip's resting contact, the
    slow approach to the pulley, a path out and back): the same clearance to the bit, and the
    same pair, from a fraction of the samples; with `below` only a clearance under it counts."""
    from irb1200_description.model import Robot
    from irb1200_description.scene import Scene
    from irb1200_tasks.goals import parse_goal
    from irb1200_tasks.planning import Planner
    from irb1200_tasks.tasks import Context, Move, Observation, dry_run

    planner = Planner(Robot())
    actions = dry_run(Context(planner, parse_goal("mission"), np.zeros(6)), Observation(0, np.zeros(6)))
    moves = {a.label: a for a in actions if isinstance(a, Move)}
    pick = moves["pick"].traj.q
    paths = [(pick, False, ()), (moves["pick/lift"].traj.q, True, ()),
             (moves["polish/approach"].traj.q, True, moves["polish/approach"].allowed),
             (np.vstack([pick, pick[::-1][: len(pick) // 3]]), False, ())]
    skipping, measuring = fresh_queries(Scene(planner.robot)), fresh_queries(Scene(planner.robot))
    samples = measured = 0
    for qs, held, allowed in paths:
        check = skipping.trace(qs, held, allowed)
        best, closest = every_sample(measuring, qs, held, allowed)
        assert (check.clearance, check.closest) == (best, closest) and closest is not None
        samples, measured = samples + len(qs), measured + check.checks
        assert skipping.trace(qs, held, allowed, below=best).closest is None
        assert skipping.trace(qs, held, allowed, below=best + 1e-3).clearance == best
    assert measured < samples / 3, (measured, samples)
    # warm-started, as in the report: the same pair, the clearance within the queries' precision
    qs, held, allowed = paths[2]
    check, (best, closest) = Scene(planner.robot).trace(qs, held, allowed), every_sample(
        Scene(planner.robot), qs, held, allowed)
    assert check.closest == closest and check.clearance == pytest.approx(best, abs=1e-5)


def test_a_decimated_line_draws_the_pixels_the_whole_line_does():
    """40 samples a pixel column, a random walk with spikes: through each half column's first,
    lowest, highest and last sample only, the line inks the same pixels (an antialiased edge
    apart); every tenth sample would lose the spikes."""
    from irb1200_report.figures import DPI, decimated, pixel_columns
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rng = np.random.default_rng(5)
    x = np.linspace(0.0, 10.0, 40_000)
    y = np.cumsum(rng.normal(size=x.size)) * 0.05 + np.sin(3 * x) + (rng.random(x.size) < 0.001) * 3

    def image(thin) -> tuple[np.ndarray, int]:
        fig = Figure(figsize=(6, 3), dpi=DPI)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.1, 0.1, 0.85, 0.8))
        xs, ys = thin(ax)
        ax.plot(xs, ys, lw=1.2, color="black")
        ax.set_xlim(-0.1, 10.1)
        ax.set_ylim(y.min() - 0.5, y.max() + 0.5)
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., 0].astype(int), len(xs)

    whole, _ = image(lambda ax: (x, y))
    for thin, same in ((lambda ax: decimated(x, y, 2 * pixel_columns(ax)), True),
                       (lambda ax: (x[::10], y[::10]), False)):
        picture, samples = image(thin)
        assert samples < len(x) / 9
        changed = (np.abs(picture - whole) > 128).mean()
        ink = (picture < 128).mean() / (whole < 128).mean()
        assert bool(changed < 0.002 and abs(ink - 1.0) < 0.05) == same, (changed, ink)


class _Segment:
    """What metrics reads of irb1200_report.run.Segment."""

    def __init__(self, start: int, q: np.ndarray):
        self.label, self.law, self.start, self.q, self.allowed = "seg", "torque", start, q, ()

    @property
    def end(self) -> int:
        return self.start + len(self.q) - 1


class _Run:
    """What metrics reads of irb1200_report.run.Run: the joint states of every tick."""

    def __init__(self, dt: float, ticks: np.ndarray, q: np.ndarray):
        self.dt, self.ticks, self.q = dt, ticks, q

    def states_between(self, start: int, end: int):
        sel = (self.ticks >= start) & (self.ticks <= end)
        return self.ticks[sel], self.q[sel]


def test_tracking_compares_each_tick_with_its_own_reference_sample_after_the_skip():
    start, n = 400, 300
    reference = np.outer(np.arange(n) * DT, np.arange(1, 7))  # every joint moving, each at its own speed
    errors_deg = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    q = np.zeros((1000, 6))
    q[start:start + n] = reference + np.radians(errors_deg)  # a constant error
    run = _Run(DT, np.arange(1000), q)
    for skip, samples in ((0.0, n), (0.05, n - 50)):
        figures = metrics.tracking(run, _Segment(start, reference), skip)
        assert figures["samples"] == samples
        np.testing.assert_allclose(figures["rms_deg"], errors_deg, atol=1e-5)
        np.testing.assert_allclose(figures["max_deg"], errors_deg, atol=1e-5)


def test_the_polishing_force_figures_start_0_3_s_after_first_contact(monkeypatch):
    """polish_metrics: the force figures leave out the contact's first 0.3 s (the impact) and the
    final ramp-down; the peak is the whole sweep's."""
    t = np.arange(3000) * DT
    force = np.where(t < 0.5, 0.0, 10.0)
    force[(t >= 0.5) & (t < 0.75)] = 25.0  # the impact, within 0.3 s of the first contact
    force[t > 2.85] = 3.0  # the ramp-down, within the last `ramp`
    series = {"t": t, "force": force, "angle_deg": np.zeros_like(t), "radius": np.full_like(t, 0.1),
              "target_force": 10.0, "target_radius": 0.1, "ramp": 0.2}
    monkeypatch.setattr(metrics, "polish_series", lambda run, seg=None: series)
    figures = metrics.polish_metrics(None)
    assert figures["first_contact_s"] == 0.5
    assert figures["force_min_n"] == figures["force_max_n"] == 10.0 and figures["force_rms_error_n"] == 0.0
    assert figures["force_peak_n"] == 25.0


def test_the_load_comparison_gives_errors_relative_to_the_truth():
    truth = Load(2.0, np.array([0.0, 0.0, 0.05]), np.diag([0.002, 0.003, 0.004]))
    found = Load(2.2, np.array([0.001, 0.0, 0.05]), np.diag([0.0021, 0.003, 0.0038]))
    figures = metrics.load_comparison(found.named(), truth)
    assert figures["mass_error_pct"] == pytest.approx(10.0)
    np.testing.assert_allclose(figures["com_error_mm"], [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(figures["moment_error_pct"], [5.0, 0.0, -5.0], atol=1e-9)


def test_the_payload_estimate_is_the_last_one_that_succeeded():
    statuses = [
        {"task": "estimate_payload", "state": "succeeded", "mass": 1.9, "mass_std": 0.02},
        {"task": "identify_load", "state": "succeeded", "mass": 2.01, "mass_std": 0.01},
        {"task": "identify_load", "state": "failed", "mass": 7.0, "mass_std": 3.0},
        {"task": "mission", "state": "succeeded", "mass": 9.0},
    ]
    assert metrics.payload_estimate(statuses) == (2.01, 0.01)
    assert metrics.payload_estimate(statuses[2:]) is None




def test_the_estimate_table_gives_the_two_sigma_interval():
    table = estimate_table({}, [{"task": "identify_load", "state": "succeeded", "mass": 2.0, "mass_std": 0.01}])
    assert table.rows == [["estimated mass ± standard error", "2.0000 ± 0.0100 kg"],
                          ["± 2σ interval (≈ 95 %)", "1.9800 … 2.0200 kg"]]


def test_the_load_table_gives_the_mass_in_kg_the_com_in_mm_and_the_inertia_in_g_m2():
    found = Load(2.0, np.array([0.001, -0.002, 0.05]), np.diag([0.002, 0.003, 0.004])).named()
    found.update({key + "_std": 0.5 * abs(value) for key, value in found.items()})
    rows = {row[0]: row[1:] for row in load_table({"load": {"identified": found}}).rows}
    assert list(rows) == list(LOAD_KEYS)
    assert rows["mass"] == ["2.0000 ± 1.0000", "not recorded", "kg"]
    assert rows["com_z"] == ["50.0000 ± 25.0000", "not recorded", "mm"]
    assert rows["izz"] == ["4.0000 ± 2.0000", "not recorded", "g m²"]


def test_the_tracking_table_lists_joints_1_to_3_each_in_its_own_row_and_each_segment_in_its_column():
    seg = {"label": "pick/lift", "law": "torque", "start_s": 0.0, "duration_s": 2.0,
           "tracking": {"samples": 2001, "rms_deg": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                        "max_deg": [1.1, 1.2, 1.3, 1.4, 1.5, 1.6]}, "peak_torque_ratio": 0.4321,
           "torque_saturated": True}
    table = tracking_table([seg, {"label": "pick/place", "law": "rate", "tracking": {"samples": 0}}])
    assert table.header == ["segment", "lift", "place"]
    rows = {row[0]: row[1:] for row in table.rows}
    assert [rows[f"RMS θ{i} (deg)"] for i in (1, 2, 3)] == [["0.1000", "–"], ["0.2000", "–"], ["0.3000", "–"]]
    assert [rows[f"max θ{i} (deg)"] for i in (1, 2, 3)] == [["1.1000", "–"], ["1.2000", "–"], ["1.3000", "–"]]
    assert rows["law"] == ["torque", "rate"] and rows["samples"] == ["2001", "0"]
    assert rows["largest |τ|/τ_max"] == ["0.432 (at the limit)", "–"]


def test_html_tables_escape_what_they_show():
    page = html_table(Table(["a<b"], [["<script>x & y</script>"]], ["l"]))
    assert "<script>" not in page
    assert '<th class="l">a&lt;b</th>' in page
    assert '<td class="l">&lt;script&gt;x &amp; y&lt;/script&gt;</td>' in page
