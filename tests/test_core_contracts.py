"""Contracts of the pure cores (no rclpy) that the mutation test (tools/mutation.py) found
unguarded: each test here catches at least one fault of its FAULTS list that the other unit
tests let through. They check the physics or the documented contract on numbers (a limit
enforced at the limit, the eq.-27 low-pass filter's own step response, a bound that holds for
every point, a figure computed against the truth), fast and without ROS."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from irb1200_bag import bag as bagcore
from irb1200_description.load import LOAD_KEYS, Load
from irb1200_description.model import Robot
from irb1200_report import metrics
from irb1200_report.page import Table, html_table, load_table, payload_table, segment_table
from irb1200_tasks.planning import Planner

DT = 1e-3  # the lockstep tick, s
STEP = math.radians(0.1)  # the encoders' resolution


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


@pytest.fixture(scope="module")
def planner(robot) -> Planner:
    return Planner(robot)


def _roty(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pose(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


# -- irb1200_bag: bag.py (the rosbag2/MCAP core) -------------------------------------------

FLOAT64 = "std_msgs/msg/Float64"


def _offer(reliability: str, durability: str) -> dict:
    return {"reliability": reliability, "durability": durability}


def _float64(x: float) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<d", x)  # a std_msgs/Float64 in CDR


def _chunk_sizes(path) -> list[int]:
    """How many messages each chunk of a finalized MCAP file holds, in file order (the messages
    here are logged 1 ns apart: a chunk's first and last log time count them)."""
    from mcap.reader import SeekingReader

    with open(path, "rb") as stream:
        chunks = SeekingReader(stream).get_summary().chunk_indexes
    return [c.message_end_time - c.message_start_time + 1 for c in sorted(chunks, key=lambda c: c.chunk_start_offset)]


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_qos_asked_for_and_replayed_follow_rosbag2s_rules_with_no_or_mixed_offers():
    assert bagcore.request_qos([]) == ("best_effort", "volatile")  # nobody offers yet: match anyone
    assert bagcore.request_qos([_offer("reliable", "transient_local")] * 2) == ("reliable", "transient_local")
    mixed = [_offer("best_effort", "volatile"), _offer("reliable", "transient_local")]
    assert bagcore.request_qos(mixed) == ("best_effort", "volatile")
    for offers in (mixed, mixed[::-1]):
        assert bagcore.replay_qos(offers) == ("reliable", "volatile")  # rosbag2's default, neither offer
    assert bagcore.replay_qos([_offer("best_effort", "transient_local")] * 3) == ("best_effort", "transient_local")


def test_a_chunk_closes_chunk_period_s_after_its_first_message(tmp_path):
    """Crash safety (docs/design.md §7): a chunk goes to the OS at most chunk_period_s after its
    first message, however often messages come (exactly at the period counts)."""
    clock = _Clock()
    writer = bagcore.BagWriter(tmp_path / "b", compression="none", chunk_period_s=2.0, clock=clock)
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(7):  # a message every 0.5 s, the flush check after each
        clock.now = 0.5 * k
        writer.write(channel, 1_000_000_000 + k, _float64(k))
        writer.maybe_flush()
    writer.close()
    assert _chunk_sizes(tmp_path / "b" / "b_0.mcap") == [5, 2]  # 0 to 2.0 s, then the rest at close


def test_a_chunk_closes_when_it_reaches_chunk_size_bytes(tmp_path):
    size = len(_float64(0.0)) + bagcore.MESSAGE_RECORD_OVERHEAD
    writer = bagcore.BagWriter(tmp_path / "b", compression="none", chunk_size=2 * size, clock=_Clock())
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(5):
        writer.write(channel, 1_000_000_000 + k, _float64(k))
    writer.close()
    assert _chunk_sizes(tmp_path / "b" / "b_0.mcap") == [2, 2, 1]


def test_recover_adds_up_a_topics_messages_over_the_bags_files(tmp_path):
    path = tmp_path / "two"
    writer = bagcore.BagWriter(path)
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(3):
        writer.write(channel, 1_000_000_000 + k, _float64(k))
    writer.close()
    second = bagcore._McapFile(path / "two_1.mcap", bagcore.COMPRESSIONS["zstd"], bagcore.CHUNK_SIZE, 1.0,
                               time.monotonic)
    topic = bagcore.TopicInfo("/x", FLOAT64, [], bagcore.type_hash(FLOAT64))
    channel = second.add_channel(topic, "ros2msg", bagcore.message_definition(FLOAT64).encode(),
                                 {"offered_qos_profiles": "", "topic_type_hash": topic.type_description_hash})
    for k in range(4):
        second.write(channel, 2_000_000_000 + k, _float64(k))
    second.close(bagcore.metadata(bagcore.BagInfo(path, [second.info()], [topic])))
    info = bagcore.recover(path)
    assert [(t.name, t.message_count) for t in info.topics] == [("/x", 7)]
    assert info.message_count == 7 and [f.message_count for f in info.files] == [3, 4]


# -- irb1200_report: metrics.py ------------------------------------------------------------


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
    monkeypatch.setattr(metrics, "polish_series", lambda run: series)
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


# -- irb1200_report: page.py ---------------------------------------------------------------


def test_the_payload_table_gives_the_two_sigma_interval():
    table = payload_table([{"task": "identify_load", "state": "succeeded", "mass": 2.0, "mass_std": 0.01}])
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


def test_the_segment_table_lists_joints_1_to_3_each_in_its_own_column():
    seg = {"label": "pick", "law": "torque", "start_s": 0.0, "duration_s": 2.0,
           "tracking": {"samples": 2001, "rms_deg": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                        "max_deg": [1.1, 1.2, 1.3, 1.4, 1.5, 1.6]}}
    table = segment_table({"segments": [seg]})
    row = dict(zip(table.header, table.rows[0], strict=True))
    assert [row[f"RMS θ{i} (deg)"] for i in (1, 2, 3)] == ["0.1000", "0.2000", "0.3000"]
    assert [row[f"max θ{i} (deg)"] for i in (1, 2, 3)] == ["1.1000", "1.2000", "1.3000"]


def test_html_tables_escape_what_they_show():
    page = html_table(Table(["a<b"], [["<script>x & y</script>"]], ["l"]))
    assert "<script>" not in page
    assert '<th class="l">a&lt;b</th>' in page
    assert '<td class="l">&lt;script&gt;x &amp; y&lt;/script&gt;</td>' in page
