"""Bad goals, abort and dying nodes on a live graph.

Every test starts the graph's nodes as their own processes (the executables `ros2 run`
starts) on a private ROS domain, and watches it from this process with a probe node: the
goals it sends, /task_status, /joint_states, /plant/status and the references the
sequencer publishes.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import Spinning, start_node
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from irb1200_bringup.launcher import executable
from irb1200_bringup.registry import CLIENT, GraphNode, graph, start_gate
from irb1200_plumbing.common import JOINT_STATES, PLANT_STATUS, TASK_GOAL, TASK_STATUS, TRAJECTORY
from irb1200_tasks.goals import COMMANDS, TASKS, goal_label

pytestmark = pytest.mark.ros
NODES = graph(view=False, recorder=False)
GRAPH = tuple(node.name for node in NODES)
FINAL = ("succeeded", "failed", "rejected")
# what the Probe below reads and writes
PROBE = GraphNode("reliability_probe", "", CLIENT, reads=(TASK_STATUS, JOINT_STATES, PLANT_STATUS, TRAJECTORY),
                  writes=(TASK_GOAL,))
# the plant's first tick waits for every reader of the graph and of the probe
START_GATE = [f"{topic}={n}" for topic, n in start_gate([*NODES, PROBE]).items()]


class Graph:
    """The graph's node processes, each with its log file."""

    def __init__(self, env: dict, log_dir: Path):
        self.env, self.log_dir = env, log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        for name in GRAPH:
            self.start(name)

    def start(self, name: str) -> None:
        params = {"wait_for_subscribers": START_GATE} if name == "plant_simulator" else None
        log = self.log_dir / f"{name}.{len(self.procs)}.log"
        self.procs[name] = start_node(executable(name), self.env, params, log)
        self.logs[name] = log

    def tails(self, *names: str) -> str:
        """The end of each node's latest log, its threads' stacks first asked for (SIGUSR1) if
        it still runs: what a failure message needs to say where a node stood."""
        for name in names:
            if self.procs[name].poll() is None:
                self.procs[name].send_signal(signal.SIGUSR1)
        time.sleep(1.0)  # for the stacks to reach the logs
        return "\n".join(f"--- {self.logs[name].name}\n{self.logs[name].read_text(errors='replace')[-3000:]}"
                         for name in names)

    def kill(self, name: str) -> None:
        self.procs[name].kill()
        self.procs[name].wait()

    def dead(self) -> list[str]:
        return [name for name, proc in self.procs.items() if proc.poll() is not None]

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()


class Probe(Spinning):
    """A node in this process that sends goals and keeps what the graph says."""

    def __init__(self, context):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from irb1200_plumbing.common import (
            ENCODER_STATES,
            EVENT_QOS,
            JOINT_COMMANDS,
            JOINT_STATES,
            LATCHED_QOS,
            PLANT_STATUS,
            STATE_QOS,
            TASK_GOAL,
            TASK_STATUS,
            TRAJECTORY,
            stamp_tick,
        )
        from irb1200_plumbing.rclpy_internals import events_executor
        from rclpy.qos import HistoryPolicy, QoSProfile
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        self.String = String
        self.node = rclpy.create_node("reliability_probe", context=context)
        self.goal_pub = self.node.create_publisher(String, TASK_GOAL, EVENT_QOS)
        self.statuses: list[dict] = []
        self.states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.plant: list[str] = []  # /plant/status messages
        self.plant_ticks: list[int] = []  # the plant's tick when it sent each of them
        self.trajectories = 0  # non-empty references sent to the controller
        # each link of the lockstep chain as it last carried something: (count, tick, empty)
        self.links = {ENCODER_STATES: (0, None, None), JOINT_COMMANDS: (0, None, None)}

        def on_state(msg):
            self.states[stamp_tick(msg.header.stamp, 1_000_000)] = (np.array(msg.position), np.array(msg.velocity))

        def on_trajectory(msg):
            self.trajectories += bool(msg.points)

        self.node.create_subscription(String, TASK_STATUS, lambda m: self.statuses.append(json.loads(m.data)),
                                      EVENT_QOS)
        self.node.create_subscription(JointState, JOINT_STATES, on_state, STATE_QOS)
        def on_plant_status(msg):
            self.plant.append(msg.message)
            self.plant_ticks.append(int(next(kv.value for kv in msg.values if kv.key == "tick")))

        # every transition, not only the latest (the latched writer keeps one for late joiners)
        every_status = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=LATCHED_QOS.reliability,
                                  durability=LATCHED_QOS.durability)
        self.node.create_subscription(DiagnosticStatus, PLANT_STATUS, on_plant_status, every_status)
        self.node.create_subscription(JointTrajectory, TRAJECTORY, on_trajectory, EVENT_QOS)
        for topic in self.links:
            def on_link(msg, topic=topic):
                count = self.links[topic][0]
                self.links[topic] = (count + 1, stamp_tick(msg.header.stamp, 1_000_000), not msg.position)
            self.node.create_subscription(JointState, topic, on_link, STATE_QOS)
        self.executor = events_executor(context=context)
        self.executor.add_node(self.node)

    def send(self, text: str) -> None:
        self.goal_pub.publish(self.String(data=text))

    def finals(self, start: int = 0) -> list[dict]:
        return [s for s in self.statuses[start:] if s["state"] in FINAL]

    def wait_final(self, task: str, start: int, timeout: float) -> dict:
        def found():
            return any(s["task"] == task for s in self.finals(start))

        self.spin_until(found, timeout, f"a final status of {task!r}")
        return next(s for s in self.finals(start) if s["task"] == task)

    def wait_running(self, task: str, timeout: float = 30.0) -> dict:
        self.spin_until(lambda: any(s["task"] == task and "segment" in s for s in self.statuses), timeout,
                        f"{task} to move")
        return next(s for s in self.statuses if s["task"] == task and "segment" in s)

    def wait_approach(self, task: str, ticks: int = 400) -> None:
        """Until the plant is `ticks` of sim time into the task's first segment (wall time
        says nothing of how far a loaded machine has simulated)."""
        start = round(self.wait_running(task)["stamp"] * 1000)
        self.spin_until(lambda: max(self.states) >= start + ticks, 30, f"{ticks} ticks of {task}")

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


@pytest.fixture
def graph(ros_env, ros_context, tmp_path):
    """The graph up, paused at tick 0 (no reference yet), with the probe listening."""
    probe = Probe(ros_context)
    nodes = Graph(ros_env, tmp_path)
    try:
        probe.spin_until(lambda: probe.plant and probe.plant[-1].startswith("paused") and probe.states, 30,
                         "the plant's first tick")
        probe.spin_until(lambda: probe.goal_pub.get_subscription_count() >= 1, 10, "the sequencer")
        yield nodes, probe
    finally:
        probe.close()
        nodes.stop()


# -- 1. goals ------------------------------------------------------------------------
NAMES = TASKS + COMMANDS
JSON_SCALARS = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20)
JSON_VALUES = st.recursive(JSON_SCALARS, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=8)
# out of range for every number option (payload included: 0 kg is a valid payload)
BAD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, -1.0, -1e-9, 1e300, -1e300]) | st.none() | st.text(
    max_size=8).filter(lambda t: t not in ("estimate", "none")) | st.booleans() | st.lists(st.floats(), max_size=2)
# what a std_msgs/String can carry: UTF-8, so no lone surrogates (and no NUL)
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=60)


def _wrong_name(name: str, how: int) -> str:
    return [name.upper(), name.title(), name + "s", name[:-1], f" {name}x", name.replace("_", "-") + "-"][how]


BAD_GOALS = st.one_of(
    # free text: anything but a task name
    TEXT.filter(lambda t: t.strip() not in NAMES),
    # a task name in the wrong case or misspelt, bare or in JSON
    st.builds(_wrong_name, st.sampled_from(NAMES), st.integers(0, 5)),
    st.builds(lambda n, h: json.dumps({"task": _wrong_name(n, h)}), st.sampled_from(NAMES), st.integers(0, 5)),
    # JSON that is not an object (a task name as a JSON string among them)
    JSON_VALUES.filter(lambda v: not isinstance(v, dict)).map(json.dumps),
    st.sampled_from(NAMES).map(lambda n: json.dumps([{"task": n}])),
    # objects: no task, a task that is not a string, or broken JSON
    st.dictionaries(st.text(max_size=8).filter(lambda k: k != "task"), JSON_VALUES, max_size=3).map(json.dumps),
    st.builds(lambda v: json.dumps({"task": v}), JSON_SCALARS.filter(lambda v: v not in NAMES)),
    st.builds(lambda n, cut: json.dumps({"task": n, "kp": 100})[:cut], st.sampled_from(NAMES), st.integers(1, 20)),
    # a real task with a bad number, a bad controller or payload, or an unknown option
    st.builds(lambda n, k, v: json.dumps({"task": n, k: v}), st.sampled_from(TASKS),
              st.sampled_from(["duration", "kp", "kd", "rate_gain", "payload"]), BAD_NUMBERS),
    st.builds(lambda n, c: json.dumps({"task": n, "controller": c}), st.sampled_from(TASKS),
              JSON_SCALARS.filter(lambda c: c not in ("angle", "rate", "torque", "hybrid"))),
    st.builds(lambda n, k, v: json.dumps({"task": n, k: v}), st.sampled_from(TASKS),
              TEXT.filter(lambda k: k not in ("task", "controller", "duration", "kp", "kd", "rate_gain", "payload",
                                              "rate_feedforward")), JSON_VALUES),
    st.builds(lambda n, v: json.dumps({"task": n, "rate_feedforward": v}), st.sampled_from(TASKS),
              JSON_SCALARS.filter(lambda v: not isinstance(v, bool))),
    # too long: padding and a huge option value
    st.builds(lambda n, k: json.dumps({"task": n, "pad": "x" * k}), st.sampled_from(TASKS), st.integers(4100, 20000)),
    st.builds(lambda n: n + " " * 5000, st.sampled_from(NAMES)),
)


def test_fuzzed_goals_are_each_answered_once_and_nothing_moves(graph):
    nodes, probe = graph
    sent: list[str] = []

    @settings(max_examples=1000, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
    @given(goal=BAD_GOALS | st.just("abort"))
    def one_goal(goal):
        start = len(probe.statuses)
        probe.send(goal)
        sent.append(goal)
        probe.spin_until(lambda: probe.finals(start), 10, f"an answer to {goal[:60]!r}")
        status = probe.finals(start)[0]
        assert status["task"] == goal_label(goal)
        if goal == "abort":
            assert status["state"] == "succeeded" and status["reason"] == "nothing to abort"
        else:
            assert status["state"] == "rejected" and status["reason"], status

    one_goal()
    # the sequencer answers goals in order on one reliable topic: a late or second answer to
    # any goal above would come before the answer to this last one
    start = len(probe.statuses)
    probe.send("abort")
    sent.append("abort")
    probe.spin_until(lambda: probe.finals(start), 10, "the answer to the last goal")
    assert len(sent) >= 1000
    assert len(probe.finals()) == len(sent), "a goal was answered twice or never"
    assert not nodes.dead(), f"nodes died: {nodes.dead()}"
    assert probe.trajectories == 0, "a rejected goal reached the controller"
    assert list(probe.states) == [0], "the plant moved on from tick 0"
    assert probe.plant[-1].startswith("paused")


@pytest.fixture
def unreachable_poses(ros_env, tmp_path):
    """The cell's parameter file with the pick pose out of reach and the laser pose only
    reachable with joint 2 at 143 deg (limit 130)."""
    import yaml
    from irb1200_description import params as params_mod
    from irb1200_description.kinematics import Kinematics

    config = yaml.safe_load(params_mod.default_config_path().read_text())
    far = np.array(config["tasks"]["pick_pose"], dtype=float)
    far[0, 3] = 2.0
    behind = Kinematics(params_mod.load().robot).fkine(np.array([0.0, 2.5, 0.5, 0.0, 0.5, 0.0]))
    config["tasks"]["pick_pose"] = far.tolist()
    config["tasks"]["laser_pose"] = behind[:3].tolist()
    path = tmp_path / "unreachable.yaml"
    path.write_text(yaml.safe_dump(config))
    ros_env["IRB1200_CONFIG"] = str(path)


def test_unreachable_targets_are_rejected_before_motion(unreachable_poses, graph):
    nodes, probe = graph
    for task, words in (("pick", "out of reach"), ("laser", "outside the joint limits"),
                        ("mission", "out of reach")):
        start = len(probe.statuses)
        probe.send(task)
        status = probe.wait_final(task, start, 30)
        assert status["state"] == "rejected" and words in status["reason"], status
    assert probe.trajectories == 0 and list(probe.states) == [0] and not nodes.dead()


@pytest.fixture
def pick_below_the_desk(ros_env, tmp_path):
    """The cell's parameter file with the pick pose 2 cm below the desk top."""
    import yaml
    from irb1200_description import params as params_mod

    config = yaml.safe_load(params_mod.default_config_path().read_text())
    config["tasks"]["pick_pose"][2][3] = config["cell"]["desk"]["top_z"] - 0.02
    path = tmp_path / "pick_below.yaml"
    path.write_text(yaml.safe_dump(config))
    ros_env["IRB1200_CONFIG"] = str(path)


def test_colliding_goals_are_rejected_before_motion(pick_below_the_desk, graph):
    """Goals whose path would hit the cell are rejected with the two bodies and the time
    along the segment, and the arm does not move (the unit tests in test_collision.py hold
    the ones that need the workpiece in the gripper)."""
    nodes, probe = graph
    down = [1.0, 0.0, 0.0, 0.0]  # tool z down
    goals = (
        ("pick", "link_6 and workpiece would collide"),
        (json.dumps({"task": "move", "pose": {"position": [0.45, -0.10, 0.33], "orientation": down}}),
         "gripper and desk would collide"),
        (json.dumps({"task": "move", "joints": [1.6, -0.6, -0.4, 1.5, 0.2, 0.0]}), "gripper and laser would collide"),
    )
    for goal, words in goals:
        start = len(probe.statuses)
        probe.send(goal)
        status = probe.wait_final(goal_label(goal), start, 30)
        assert status["state"] == "rejected" and words in status["reason"] and " s along" in status["reason"], status
    assert probe.trajectories == 0 and list(probe.states) == [0] and not nodes.dead()


# -- 3. busy and abort -----------------------------------------------------------------
# at rest 10 ms after the abort: the angle law commands positions (the stop is exact); the
# computed torque law with 0.1 deg encoders keeps a limit cycle about the held pose (measured
# 0.03-0.05 rad/s at ~80 Hz, i.e. ~0.01 deg amplitude), so it is held to a speed bound and
# the drift bound below
REST_SPEED = {"angle": 1e-9, "torque": 0.1}  # rad/s


@pytest.mark.parametrize("controller", ["angle", "torque"])
def test_busy_goal_is_rejected_and_abort_stops_within_10_ms(graph, controller):
    nodes, probe = graph
    probe.send(json.dumps({"task": "pick", "controller": controller}))
    # into the approach, the arm moving at 0.84 rad/s: stopping it within abort_stop_time stays
    # within the torque limits (from 1.3 rad/s at 0.4 s, joint 3 saturates: the plant reports
    # "limits hit: torque:3" and the arm still moves at ~0.3 rad/s 10 ms after the stamp)
    probe.wait_approach("pick", 200)
    start = len(probe.statuses)
    probe.send("laser")
    busy = probe.wait_final("laser", start, 10)
    assert busy["state"] == "rejected" and "busy with pick" in busy["reason"]

    probe.send("abort")
    abort = probe.wait_final("abort", start, 10)
    pick = probe.wait_final("pick", start, 10)
    assert abort["state"] == "succeeded" and pick["state"] == "failed" and pick["reason"] == "aborted"
    probe.spin_until(lambda: probe.plant[-1].startswith("paused"), 10, "the hold to end")
    t_paused = probe.plant_ticks[-1]
    probe.spin_until(lambda: max(probe.states) >= t_paused, 10, "the states up to the hold's end")
    t_abort = round(abort["stamp"] * 1000)  # the tick the sequencer was at when it stopped the goal
    speed_at_abort = np.abs(probe.states[t_abort][1]).max()
    later = sorted(t for t in probe.states if t >= t_abort + 10)
    speeds = np.abs([probe.states[t][1] for t in later]).max()
    positions = np.array([probe.states[t][0] for t in later])
    drift = np.abs(positions - positions[0]).max()
    print(f"\n{controller}: abort at tick {t_abort}, speed {speed_at_abort:.3f} rad/s; 10 ms later and on: "
          f"at most {speeds:.2e} rad/s, drift {np.degrees(drift):.4f} deg over {len(later)} ticks")
    assert speed_at_abort > 0.1, "the arm was not moving: the test proves nothing"
    assert speeds <= REST_SPEED[controller]
    assert drift <= math.radians(0.1)  # held where it stopped
    assert len(later) >= 90  # for settle_time, then the plant paused
    assert not nodes.dead()


# -- 5. dying nodes ----------------------------------------------------------------------
@pytest.mark.parametrize("victim", ["joint_controller", "encoder_quantizer"])
def test_killed_node_brakes_the_arm_and_a_restart_resumes(graph, victim):
    nodes, probe = graph
    plant_pid = nodes.procs["plant_simulator"].pid
    probe.send("pick")
    probe.wait_approach("pick")
    start, plant_start = len(probe.statuses), len(probe.plant)
    nodes.kill(victim)
    t_kill = max(probe.states)  # the plant is at this tick or later: nothing answers it now
    assert np.abs(probe.states[t_kill][1]).max() > 0.1, "the arm was not moving"
    pick = probe.wait_final("pick", start, 10)
    assert pick["state"] == "failed" and "braking" in pick["reason"], pick
    # the plant's status reaches this probe on its own topic: no order against /task_status
    probe.spin_until(lambda: any(m.startswith("braking") for m in probe.plant[plant_start:]), 10,
                     "the plant's braking status")
    t_brake = next(t for m, t in zip(probe.plant[plant_start:], probe.plant_ticks[plant_start:], strict=True)
                   if m.startswith("braking"))
    assert t_brake >= t_kill, "braked before the kill"
    # the braking plant publishes its held ticks at wall-clock pace; wait for 0.3 s of them.
    # Its first write after a reader's process died can block ~1 s (measured 1.0016 s: Fast
    # DDS checks the dead process's shared-memory port, healthy_check_timeout_ms = 1000)
    probe.spin_until(lambda: max(probe.states) >= t_brake + 300, 10, "the braking plant's states")
    after = sorted(t for t in probe.states if t > t_brake)
    still = [t for t in after if not np.any(probe.states[t][1])]
    assert still == after, "moved while braking"
    print(f"\n{victim} killed at tick {t_kill}, brake at tick {t_brake}: speeds zero from tick {still[0]} "
          f"({still[0] - t_brake} ms of sim time later), the task: {pick['reason']!r}")
    assert still[0] <= t_brake + 100, "joint speeds not zero within 0.1 s of sim time"
    q = np.array([probe.states[t][0] for t in still])
    assert np.abs(q - q[0]).max() == 0.0
    if t_brake in probe.states:  # stopped where the last command took it
        assert np.array_equal(probe.states[t_brake][0], q[0])
    assert nodes.procs["plant_simulator"].poll() is None

    links_before = dict(probe.links)
    nodes.start(victim)  # the graph comes back without restarting the plant
    try:
        probe.spin_until(lambda: probe.plant[-1].startswith("paused"), 30, f"the restarted {victim} to answer")
    except AssertionError as err:
        # where each node of the chain and the sequencer stood, the one that did not answer among them
        links = {topic: (count - links_before[topic][0], *last)
                 for topic, (count, *last) in probe.links.items()}  # (messages since the restart, last tick, empty)
        stood = nodes.tails("plant_simulator", "encoder_quantizer", "joint_controller", "task_sequencer")
        raise AssertionError(f"{err}; the plant said {probe.plant[-3:]}; since the restart {links}\n{stood}") from None
    start = len(probe.statuses)
    probe.send("home")
    home = probe.wait_final("home", start, 60)
    assert home["state"] == "succeeded", home
    probe.send("abort")  # answered after anything the sequencer still had to say of home
    probe.spin_until(lambda: any(s["task"] == "abort" for s in probe.finals(start)), 10, "the answer to abort")
    assert [s["task"] for s in probe.finals(start)] == ["home", "abort"], "more than one final status for one goal"
    assert nodes.procs["plant_simulator"].pid == plant_pid and not nodes.dead()


def test_a_braking_plant_resumes_on_a_hold_stamped_with_any_held_tick(driven_plant):
    """The plant brakes when its controller goes silent and publishes held ticks at wall-clock
    pace; a restarted controller answers them from the first it got, behind the plant. Any
    hold stamped since the brake resumes lockstep (paused where the plant stands); a hold
    stamped before the brake, or a motion command, does not."""
    from sensor_msgs.msg import JointState

    states: dict[int, list] = {}

    def command(tick: int, positions=()) -> None:
        msg = JointState(name=names, position=list(positions))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(tick * 1_000_000, 1_000_000_000)
        driven.pub.publish(msg)

    def answer(tick, msg):
        states[tick] = list(msg.position)
        if tick < 20:
            command(tick, msg.position)  # lockstep for 20 ticks, then silence

    driven = driven_plant(answer, command_timeout=0.1)
    names, statuses = list(driven.plant.joint_names), driven.statuses
    driven.spin_until(lambda: statuses and statuses[-1].startswith("braking"), 30, "the brake")
    assert statuses[-1] == "braking: no command for 0.10 s"
    brake = max(states)
    assert brake == 20  # the last state answered: the plant stands at the tick after it
    driven.spin_until(lambda: max(states) >= brake + 50, 30, "50 held ticks")
    for stale in (lambda: command(brake - 1), lambda: command(brake + 10, states[brake])):
        stale()  # a hold from before the brake, a motion command: still braking
        driven.settle()
        assert driven.plant.phase == "braking" and statuses[-1].startswith("braking"), statuses[-3:]
    command(brake + 10)  # a hold for a held tick, 40 ticks or more behind the plant
    driven.spin_until(lambda: statuses[-1] == "paused: no reference", 30, "the hold to resume lockstep")
    driven.settle()
    stood = max(states)
    # paused: the plant integrates and publishes nothing until a command for its tick comes
    assert driven.plant.phase == "paused" and driven.plant.plant.tick == stood, "time ran on after the hold"
    assert all(states[t] == states[brake] for t in states if t >= brake), "moved while braking"


@pytest.mark.parametrize("bad", ["names", "bytes"])
def test_the_plant_brakes_on_a_command_naming_other_joints_or_no_joint_state(driven_plant, bad):
    """The plant reads commands as CDR bytes: another frame_id is fine, other joint names or
    bytes that are no JointState brake it, with the reason on /plant/status."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    ticks: list[int] = []

    def answer(tick, msg):
        ticks.append(tick)
        cmd = JointState(name=names, position=list(msg.position))
        cmd.header.stamp = msg.header.stamp
        cmd.header.frame_id = "base_link" if tick % 2 else ""
        if tick == 10 and bad == "names":
            cmd.name = names[::-1]
        if tick == 10 and bad == "bytes":
            driven.pub.publish(serialize_message(cmd)[:30])  # cut short
            return
        driven.pub.publish(cmd)

    driven = driven_plant(answer)
    names = list(driven.plant.joint_names)
    driven.spin_until(lambda: driven.statuses and driven.statuses[-1].startswith("braking"), 30, "the brake")
    assert ticks[:11] == list(range(11)), "lockstep up to the bad command, whatever the frame_id"
    expected = (f"braking: command names {names[::-1]} are not {names}" if bad == "names"
                else "braking: rejected command: not a serialized sensor_msgs/JointState")
    assert driven.statuses[-1].startswith(expected), driven.statuses[-1]
