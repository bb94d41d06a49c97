"""The 3-D view: the URDF's frame tree (irb1200_description/frames.py), and a mission bag's
/robot_description, /tf_static, /tf and /cell/markers read with an independent reader
(rosbags, whose typestore has its own tf2_msgs/msg/TFMessage)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pinocchio as pin
import pytest
from irb1200_description.frames import FrameTree, compose, parse_joints, quaternion, quaternion_matrix, rpy_matrix
from irb1200_description.kinematics import rotation_error, rotx, rotz
from irb1200_description.urdf import generate
from irb1200_report.run import transforms_of

UPSTREAM_TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
NS = 1_000_000_000


def test_frame_tree_is_the_models_forward_kinematics(robot):
    tree = FrameTree(generate(robot.params))
    assert tree.root == "base_link" and tree.joint_names == list(robot.params.robot.joint_names)
    assert [(p, c) for p, c, *_ in tree.static_transforms()] == [("link_6", "tool0")]
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = rng.uniform(robot.params.robot.q_min, robot.params.robot.q_max)
        tf = tree.static_transforms() + tree.moving_transforms(dict(zip(tree.joint_names, q, strict=True)))
        assert np.allclose(compose(tf, "base_link", "tool0"), robot.fkine(q), atol=1e-12)
        # every link frame is Pinocchio's too (tf's convention: the child's pose in the parent)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        for i in range(1, 7):
            T = robot.data.oMf[robot.model.getFrameId(f"link_{i}")].homogeneous
            assert np.allclose(compose(tf, "base_link", f"link_{i}"), T, atol=1e-12)


def test_prismatic_and_continuous_joints_and_bad_urdfs():
    urdf = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
        <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/></joint>
      <joint name="spin" type="continuous"><parent link="b"/><child link="c"/><axis xyz="0 0 2"/></joint>
    </robot>"""
    tree = FrameTree(urdf)
    T = compose(tree.moving_transforms({"slide": 0.5, "spin": math.pi / 2}), "a", "c")
    # the slide runs along the joint's own x, which the origin turned onto a's y
    assert np.allclose(T[:3, 3], [1.0, 0.5, 0.0], atol=1e-12)
    assert np.allclose(T[:3, 0], [-1.0, 0.0, 0.0], atol=1e-12)
    with pytest.raises(KeyError, match="spin"):
        tree.moving_transforms({"slide": 0.0})
    with pytest.raises(ValueError, match="not a URDF"):
        parse_joints("<sdf/>")


def test_quaternions_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(200):
        R = pin.Quaternion(*rng.normal(size=4)).normalized().toRotationMatrix()
        q = quaternion(R)
        assert q[3] >= 0.0 and math.isclose(sum(x * x for x in q), 1.0)
        assert np.allclose(quaternion_matrix(q), R, atol=1e-12)


# -- a mission's bag ---------------------------------------------------------------------
@functools.cache
def read_view(bag) -> dict[str, list]:
    """topic -> [(log time, message)] of the view's topics and /joint_states, via rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    wanted = {"/robot_description", "/tf", "/tf_static", "/cell/markers", "/joint_states", "/plant/status"}
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        out["hashes"] = {c.topic: (c.msgtype, c.digest) for c in connections}
        for connection, timestamp, raw in reader.messages(connections=connections):
            out.setdefault(connection.topic, []).append((timestamp, store.deserialize_cdr(raw, connection.msgtype)))
    return out


def stamp_ns(stamp) -> int:
    return stamp.sec * NS + stamp.nanosec


@pytest.mark.parametrize("name", ["torque", "torque_inprocess"])
def test_the_bags_frames_are_the_arms_forward_kinematics(missions, robot, name):
    """/tf_static and /tf composed from base_link to tool0 equal the model's forward kinematics
    of /joint_states at the same stamp, at every /tf message; the recorded /robot_description
    parses with Pinocchio and gives the same; /tf follows the 50 Hz grid of sim time and every
    tick where the plant paused."""
    view = read_view(missions[name])
    assert view["hashes"]["/tf"] == ("tf2_msgs/msg/TFMessage", UPSTREAM_TF_HASH)
    assert view["hashes"]["/tf_static"][1] == UPSTREAM_TF_HASH
    (_, description), = view["/robot_description"]
    model = pin.buildModelFromXML(description.data)
    data = model.createData()
    tool = model.getFrameId("tool0")
    (_, static), = view["/tf_static"]
    states = {stamp_ns(m.header.stamp): np.array(m.position) for _, m in view["/joint_states"]}
    stamps = []
    for _, msg in view["/tf"]:
        stamp = {stamp_ns(t.header.stamp) for t in msg.transforms}
        assert len(stamp) == 1 and len(msg.transforms) == 6
        stamp = stamp.pop()
        stamps.append(stamp)
        q = states[stamp]
        T = compose(transforms_of(static) + transforms_of(msg), "base_link", "tool0")
        E = robot.fkine(q)
        assert np.linalg.norm(T[:3, 3] - E[:3, 3]) <= 1e-6 and rotation_error(T[:3, :3], E[:3, :3]) <= 1e-6
        pin.framesForwardKinematics(model, data, q)
        assert np.allclose(data.oMf[tool].homogeneous, E, atol=1e-9)
    ticks = [s // 1_000_000 for s in stamps]
    paused = {int(next(kv.value for kv in m.values if kv.key == "tick")) for _, m in view["/plant/status"]
              if m.message.startswith("paused")}
    last = max(states) // 1_000_000
    assert sorted(set(ticks)) == ticks, "a tick twice or out of order"
    grid = set(range(0, last + 1, 20))
    # every stop's pose, but the mission's last: the graph may be shut down before it comes
    assert grid | (paused - {last}) <= set(ticks) <= grid | paused


def test_the_bags_markers_show_the_workpiece_on_the_desk_then_in_the_gripper(missions):
    view = read_view(missions["torque"])
    markers = [m for _, m in view["/cell/markers"]]
    assert len(markers) >= 2
    first, last = ({k.ns: k for k in m.markers} for m in (markers[0], markers[-1]))
    assert {"desk", "pulley", "belt", "laser", "beam", "workpiece"} <= set(first)
    assert all(k.header.frame_id == "base_link" for k in first.values())
    wp = first["workpiece"]
    assert (wp.pose.position.x, wp.pose.position.y, wp.pose.position.z) == pytest.approx((0.45, 0.0, 0.41))
    assert last["workpiece"].header.frame_id == "tool0" and last["workpiece"].frame_locked
    assert last["workpiece"].pose.position.z == pytest.approx(0.06)


def message_paths(node) -> list[str]:
    """Every Foxglove message path (topic-led strings) a layout's panels refer to."""
    if isinstance(node, dict):
        return [p for v in node.values() for p in message_paths(v)]
    if isinstance(node, list):
        return [p for v in node for p in message_paths(v)]
    return [node] if isinstance(node, str) and node.startswith("/") else []


def test_the_foxglove_layout_shows_what_a_mission_bag_records(missions):
    """irb1200_foxglove's layouts/irb1200_cell.json: a 3-D panel with the URDF from /robot_description and the
    cell markers, plots of joints 2, 3, 5 (reference vs actual) and the contact force; every
    topic it names is in a mission bag, and every field it plots exists in that topic's type."""
    import json
    from pathlib import Path

    from irb1200_bag.message_definitions import message_class
    from irb1200_bag.reader import Bag

    layout = json.loads((Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "irb1200_foxglove" / "layouts"
                         / "irb1200_cell.json").read_text())
    panels = layout["configById"]
    three_d = next(v for k, v in panels.items() if k.startswith("3D!"))
    assert three_d["layers"]["urdf"]["topic"] == "/robot_description" and three_d["followTf"] == "base_link"
    assert three_d["topics"]["/cell/markers"]["visible"]
    topics = {t.name: t.type for t in Bag(missions["torque"]).info.topics}
    plotted = message_paths({k: v for k, v in panels.items() if not k.startswith(("3D!", "Publish!"))})
    assert len(plotted) >= 9
    for text in plotted + ["/robot_description", "/cell/markers"]:
        topic, _, fields = text.partition(".")
        assert topic in topics, f"{topic} is not recorded"
        value = message_class(topics[topic])()
        for field in filter(None, fields.split(".")):
            name, _, index = field.partition("[")
            value = getattr(value, name)  # AttributeError: no such field
            if index:
                value = 0.0  # an array element: its type is the array's
    assert {p.split(".")[0] for p in plotted} >= {"/joint_states", "/joint_controller/reference", "/ft_sensor/wrench"}
    # the Publish panels' goals: what the task parser takes, on the topic it reads
    from irb1200_tasks.goals import parse_goal

    presets = [v for k, v in panels.items() if k.startswith("Publish!")]
    assert {p["topicName"] for p in presets} == {"/task_goal"} and len(presets) == 2
    assert {parse_goal(json.loads(p["value"])["data"]).task for p in presets} == {"mission", "move"}


def _roty(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pose(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


@pytest.mark.parametrize("roll, pitch, yaw", [(0.3, -0.7, 1.9), (-2.0, 0.4, -0.6), (0.0, 1.2, 0.0)])
def test_urdf_rpy_is_yaw_about_z_after_pitch_about_y_after_roll_about_x(roll, pitch, yaw):
    np.testing.assert_allclose(rpy_matrix(roll, pitch, yaw), rotz(yaw) @ _roty(pitch) @ rotx(roll), atol=1e-15)


def test_compose_gives_the_target_frames_pose_in_the_source_frame():
    """A tree world -> a -> b, world -> c: a point given in b, seen from c, is where the chain of
    transforms puts it (the pose of b in c maps b's coordinates to c's)."""
    T_wa = _pose(rotz(0.7) @ rotx(0.3), [0.5, -0.2, 0.1])
    T_ab = _pose(rotx(-1.1), [0.0, 0.3, 0.4])
    T_wc = _pose(_roty(0.9), [-0.4, 0.6, 0.2])
    tf = [(parent, child, tuple(T[:3, 3]), quaternion(T[:3, :3]))
          for parent, child, T in (("world", "a", T_wa), ("a", "b", T_ab), ("world", "c", T_wc))]
    point_in_b = np.array([0.1, -0.3, 0.25, 1.0])
    point_in_c = np.linalg.inv(T_wc) @ T_wa @ T_ab @ point_in_b
    np.testing.assert_allclose(compose(tf, "c", "b") @ point_in_b, point_in_c, atol=1e-12)
    np.testing.assert_allclose(compose(tf, "a", "b"), T_ab, atol=1e-12)
    np.testing.assert_allclose(compose(tf, "b", "world"), np.linalg.inv(T_wa @ T_ab), atol=1e-12)
