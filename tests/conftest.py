"""Shared test fixtures: every graph a test starts lives on its own ROS domain; the
recorded missions that test_graph.py and test_report.py check are run once per session."""

from __future__ import annotations

import itertools
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from irb1200_description import params as params_mod

DT = 1.0 / params_mod.load().tasks.rate  # the lockstep tick, s
STEP = math.radians(0.1)  # encoder_quantizer's default resolution_deg (docs/design.md §5)

# Domains 0-99 are the graph tests'; 100-149 are test_bag.py's; 150-232 for the rest. A session
# takes them in turn from a start of its own, so a domain comes back only after 100 others (a
# session of `make test` uses fewer) and two sessions at once start far apart.
_domains = (d % 100 for d in itertools.count((os.getpid() % 10) * 10))


def next_domain() -> int:
    return next(_domains)


def free_port() -> int:
    """A TCP port nothing listens on now, on 127.0.0.1."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# every process this session starts inherits the marker, orphans included
SESSION_MARKER = f"IRB1200_TEST_SESSION={os.getpid()}"
os.environ["IRB1200_TEST_SESSION"] = str(os.getpid())


def session_processes() -> list[tuple[int, str]]:
    """(pid, command line) of the live processes this test session started, at any depth."""
    marker, found = SESSION_MARKER.encode(), []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            if int(proc.name) == os.getpid() or marker not in (proc / "environ").read_bytes().split(b"\0"):
                continue
            if (proc / "stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                continue  # exited, not yet reaped
            found.append((int(proc.name), (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:120]))
        except OSError:
            continue  # it exited meanwhile
    return found


@pytest.fixture(autouse=True)
def no_process_outlives_its_test():
    """A process a test started and left running would answer on its domain in a later test:
    it is killed here and the test that left it fails."""
    yield
    left = session_processes()
    for pid, _ in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert not left, f"processes left running by this test (killed now): {left}"


def pytest_collection_modifyitems(items):
    """What a test needs, from the fixtures it takes: the missions (and so ROS), or a ROS domain."""
    for item in items:
        names = getattr(item, "fixturenames", ())
        if "missions" in names:
            item.add_marker(pytest.mark.mission)
        if "missions" in names or "ros_env" in names or item.get_closest_marker("mission"):
            item.add_marker(pytest.mark.ros)


@pytest.fixture(scope="module")
def robot():
    """A fresh model for each test module (a test that attaches a payload detaches it again)."""
    from irb1200_description.model import Robot

    return Robot()


@pytest.fixture
def ros_env(tmp_path):
    """Environment for child processes: a private ROS domain, localhost discovery only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(next_domain())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["TMP"] = str(tmp_path)
    return env


@pytest.fixture
def ros_context(ros_env, monkeypatch):
    """An rclpy context of this process on the test's own domain (ros_env's, so the node
    processes a test starts with ros_env share it), localhost discovery, shut down after."""
    import rclpy
    from rclpy.context import Context

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # read at init
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    yield context
    if context.ok():
        rclpy.shutdown(context=context)


class Spinning:
    """Spin `self.executor` until a condition holds (the time-out only bounds a hang)."""

    executor = None

    def spin_until(self, condition, timeout: float, what: str = "") -> None:
        import time

        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
            self.executor.spin_once(timeout_sec=0.01)


class DrivenPlant(Spinning):
    """A plant_simulator node and a `driver` node on one EventsExecutor in this process: the
    driver answers each /joint_states message with `answer(tick, msg)`, publishing on `pub`
    (/joint_commands), and keeps /plant/status's messages in `statuses`."""

    def __init__(self, context, answer, **parameters):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from irb1200_control.nodes.plant_simulator import PlantSimulator
        from irb1200_plumbing.common import (
            JOINT_COMMANDS,
            JOINT_STATES,
            LATCHED_QOS,
            PLANT_STATUS,
            STATE_QOS,
            stamp_tick,
        )
        from irb1200_plumbing.rclpy_internals import events_executor
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState

        self.executor = events_executor(context=context)
        overrides = {"start_grace": 0.0, **parameters}
        self.plant = PlantSimulator(context=context,
                                    parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.driver = rclpy.create_node("driver", context=context)
        self.statuses: list[str] = []
        self.pub = self.driver.create_publisher(JointState, JOINT_COMMANDS, STATE_QOS)
        dt_ns = self.plant.dt_ns
        self.driver.create_subscription(
            JointState, JOINT_STATES, lambda m: answer(stamp_tick(m.header.stamp, dt_ns), m), STATE_QOS)
        self.driver.create_subscription(DiagnosticStatus, PLANT_STATUS, lambda m: self.statuses.append(m.message),
                                        LATCHED_QOS)
        self.executor.add_node(self.plant)
        self.executor.add_node(self.driver)

    def settle(self) -> None:
        """Until what the driver sent has been handled by the plant, and what the plant sent
        back by the driver: each writer's messages acknowledged by their readers, then the
        executor's queue run to its end (no wall-clock window)."""
        from irb1200_plumbing.common import run_queued
        from rclpy.duration import Duration

        for publisher in (self.pub, self.plant.state_pub, self.plant.status_pub):
            assert publisher.wait_for_all_acked(Duration(seconds=10)), f"{publisher.topic_name} not acknowledged"
            run_queued(self.executor)

    def close(self) -> None:
        for node in (self.plant, self.driver):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown(timeout_sec=0)


@pytest.fixture
def driven_plant(ros_context):
    """driven_plant(answer, **plant parameters) -> a DrivenPlant, closed after the test."""
    made: list[DrivenPlant] = []

    def make(answer, **parameters) -> DrivenPlant:
        made.append(DrivenPlant(ros_context, answer, **parameters))
        return made[-1]

    yield make
    for driven in made:
        driven.close()


def start_node(path, env: dict, params: dict | None = None, log: Path | None = None) -> subprocess.Popen:
    """A node executable as its own process, its parameters as --ros-args (as `irb1200 mission`
    passes them), its output piped (text) or written to a log file."""
    from irb1200_bringup.launcher import ros_args

    args = [str(path), *(ros_args(params) if params else [])]
    if log is None:
        return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with open(log, "w") as out:  # the child has its own copy of the file
        return subprocess.Popen(args, env=env, stdout=out, stderr=out)


IRB1200 = str(Path(sys.executable).parent / "irb1200")
# name -> `irb1200 mission` options. "torque" runs alone as separate processes; the rest run
# in one process each, two missions at a time on two domains: "torque_inprocess" and
# "torque_twin" at once must both give what "torque" gave alone.
MISSIONS = {
    "torque": ("--controller", "torque"),
    "torque_inprocess": ("--controller", "torque", "--inprocess"),
    "torque_twin": ("--controller", "torque", "--inprocess"),
    "angle": ("--controller", "angle", "--inprocess"),
    "rate": ("--controller", "rate", "--inprocess"),
    "known_payload": ("--payload-model", "2.0", "--inprocess"),
    "no_payload_model": ("--payload-model", "none", "--inprocess"),
    "no_friction": ("--belt-friction", "0.0", "--inprocess"),
    # gains set on the controller: a fifth of the stiffness, and a quarter of the force loop's gain
    "soft_gains": ("--set", "joint_controller.kp=400", "--set", "joint_controller.kd=40", "--inprocess"),
    "soft_force": ("--set", "joint_controller.force_kp=0.5", "--inprocess"),
    # a batch of two parts, the second a quarter heavier than the first: placed, then set aside
    "cycle": ("--parts", "2", "--part-masses", "0", "2.5", "--inprocess"),
}
EXAMPLE_LOADS = ("off_axis", "heavy", "products")  # the parameter file's payload.example_loads


MISSIONS.update({name: ("--load", name, "--inprocess") for name in EXAMPLE_LOADS})
ROUNDS = [["torque"], ["torque_inprocess", "torque_twin"], ["angle", "rate"], ["known_payload", "no_payload_model"],
          ["off_axis", "heavy"], ["no_friction", "products"], ["soft_gains", "soft_force"], ["cycle"]]


@pytest.fixture(scope="session")
def missions(tmp_path_factory) -> dict[str, Path]:
    """Every mission's bag (logs beside it), recorded once per test session."""
    assert sorted(sum(ROUNDS, [])) == sorted(MISSIONS)
    bags = {}
    cpus = sorted(os.sched_getaffinity(0))
    for names in ROUNDS:
        procs = {}
        for k, name in enumerate(names):
            out = tmp_path_factory.mktemp(name)
            env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
            cmd = [IRB1200, "mission", "--bag", str(out / "bag"), "--log-dir", str(out / "logs"), *MISSIONS[name]]
            # missions run together get a CPU each (alone on one, a mission pins nothing); else
            # each would pin its executor to the first CPU, and both would share it
            own = {cpus[k % len(cpus)]} if len(names) > 1 else None
            procs[name] = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                           preexec_fn=(lambda cpu=own: os.sched_setaffinity(0, cpu)) if own else None)
            bags[name] = out / "bag"
        for name, proc in procs.items():
            out, _ = proc.communicate(timeout=300)
            assert proc.returncode == 0, f"mission {name} exited {proc.returncode}:\n{out[-4000:]}"
    return bags
