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
from irb1200_description.model import Robot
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
