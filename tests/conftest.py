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

# `make test` runs the suite on pytest-xdist's workers (gw0, gw1, ...; none without -n): worker
# WORKER of WORKERS, all of one run sharing SEED (the run's id; a session's pid without xdist).
WORKER_ID = os.environ.get("PYTEST_XDIST_WORKER", "")
WORKER = int(WORKER_ID[2:]) if WORKER_ID else 0
WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
SEED = int(os.environ["PYTEST_XDIST_TESTRUNUID"], 16) if WORKER_ID else os.getpid()

# Domains 0-99 are the graph tests'; 100-232 are leased host-wide (sweep.DomainLease: a sweep's
# runs, the missions' recorder's, test_bag.py's and test_report.py's for as long as their process
# lives), so what runs for long beside the tests never shares a domain with them. A run
# takes 0-99 in turn from a start of its own, each worker every WORKERS-th of them (so no two
# workers ever share one), and a domain comes back to a worker only after 100 // WORKERS others;
# two runs at once start far apart.
_domains = ((SEED % 10) * 10 + WORKER + WORKERS * (k % (100 // WORKERS)) for k in itertools.count())


def next_domain() -> int:
    return next(_domains) % 100


_leases = []


def leased_domain() -> int:
    """A domain of 100-232 that no sweep's run (nor anything else that leases one) on this host
    takes while this process lives: a sweep of another worker may run beside the module's tests."""
    from irb1200_bringup.sweep import DomainLease

    _leases.append(DomainLease().__enter__())  # the kernel ends the lease with this process
    return _leases[-1].domain


_ports = itertools.count()


def free_port() -> int:
    """A TCP port nothing listens on now, on 127.0.0.1, of the ones this worker alone is handed
    (port % WORKERS == WORKER: two workers never get the same one before either listens), below
    the kernel's ephemeral ports and none Fast DDS takes on any domain (it takes 7400 + 250 *
    domain + 0, 1, 10 and up, two a participant)."""
    import socket

    while True:
        port = 10000 + WORKERS * ((SEED + next(_ports)) % (22000 // WORKERS)) + WORKER
        if (port - 7400) % 250 < 150:
            continue
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port


# every process this session (this worker) starts inherits the marker, orphans included; a
# worker's own environment holds the controller's, not its own (the missions' recorder below:
# a session's of its own)
SESSION_MARKER = f"IRB1200_TEST_SESSION={os.getpid()}"
os.environ["IRB1200_TEST_SESSION"] = str(os.getpid())


def session_processes(marker: str = SESSION_MARKER) -> list[tuple[int, str]]:
    """(pid, command line) of the live processes this test session started, at any depth."""
    marker, found = marker.encode(), []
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


# module fixtures too dear to make twice in a run: on xdist's workers the tests that take one
# run on one worker, one after the other (the session's missions are shared otherwise: below)
SHARED = {"report": "report", "raw": "report", "recorded": "bag_recorded"}  # fixture -> xdist group


def pytest_collection_modifyitems(items):
    """What a test needs, from the fixtures it takes: the missions (and so ROS), or a ROS domain;
    on xdist's workers, the group of the dear fixture it shares, and its place in the queue."""
    for item in items:
        names = getattr(item, "fixturenames", ())
        if "missions" in names:
            item.add_marker(pytest.mark.mission)
        if "missions" in names or "ros_env" in names or item.get_closest_marker("mission"):
            item.add_marker(pytest.mark.ros)
        for fixture, group in SHARED.items():
            if fixture in names:
                item.add_marker(pytest.mark.xdist_group(group))
                break
    if WORKER_ID:
        # xdist hands the tests out in this order, to whichever worker has room: the slow ones,
        # the groups, those that start processes or talk DDS, the pure ones, and last the ones
        # that read the missions (the report's group first), which gw0 records meanwhile; each
        # kind in the order of collection
        def weight(item) -> tuple[int, int]:
            grouped = item.get_closest_marker("xdist_group") is not None
            if "missions" in getattr(item, "fixturenames", ()):
                return (4, 0 if grouped else 1)
            if item.get_closest_marker("slow"):
                return (0, 0)
            if grouped:
                return (1, 0)
            return (2, 0) if item.get_closest_marker("ros") or item.get_closest_marker("cli") else (3, 0)

        items.sort(key=weight)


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


def record_missions(root: Path, domains: list[int]) -> dict[str, Path]:
    """Every mission's bag (logs beside it) in root/<name>/, recorded round by round, each on a
    domain of `domains`."""
    assert sorted(sum(ROUNDS, [])) == sorted(MISSIONS) and len(domains) >= len(MISSIONS)
    bags, domains = {}, iter(domains)
    cpus = sorted(os.sched_getaffinity(0))
    for names in ROUNDS:
        procs = {}
        for k, name in enumerate(names):
            out = root / name
            out.mkdir(parents=True)
            env = dict(os.environ, ROS_DOMAIN_ID=str(next(domains)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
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
    left = session_processes()
    assert not left, f"processes left running by the missions: {left}"
    return bags


def recorder_main(root: str, done: str) -> int:
    """`python conftest.py ROOT DONE`: the recorder process that `Recording` starts. Its missions'
    domains are leased for as long as it lives (a session's own come back to it while it runs).
    DONE gets the bags' paths, or why they could not be recorded, at once (a rename)."""
    import json

    try:
        domains = [leased_domain() for _ in MISSIONS]
        made = {"bags": {name: str(bag) for name, bag in record_missions(Path(root), domains).items()}}
    except BaseException as e:
        made = {"error": f"{type(e).__name__}: {e}"}
        for pid, _ in session_processes():
            os.kill(pid, signal.SIGKILL)
    partial = Path(done).with_suffix(".part")
    partial.write_text(json.dumps({"recorded by": WORKER_ID or "the session", **made}))
    partial.rename(done)
    return 0


class Recording:
    """The session's missions, recorded beside the tests by a process of their own that the
    session (on xdist, worker gw0, for all the run's workers) starts at its first test; it
    writes `done` in the run's shared directory at its end. It and its missions are no test's
    processes: their marker is not the session's, and the recorder checks that none of its
    missions outlives it."""

    def __init__(self, shared: Path):
        self.done = shared / "missions.json"
        env = dict(os.environ, IRB1200_TEST_SESSION=f"{os.getpid()}-recorder")  # its missions: its own pid
        with open(shared / "missions.log", "w") as log:
            self.proc = subprocess.Popen([sys.executable, __file__, str(shared / "missions"), str(self.done)],
                                         env=env, stdout=log, stderr=subprocess.STDOUT)
        (shared / "missions.pid").write_text(str(self.proc.pid))

    def stop(self) -> None:
        """At the session's end: a recording no test waited for is ended, its missions killed."""
        if self.proc.poll() is None:
            self.proc.kill()
            for pid, _ in session_processes(f"IRB1200_TEST_SESSION={self.proc.pid}"):
                os.kill(pid, signal.SIGKILL)
        self.proc.wait()


def alive(pid: int) -> bool:
    """Whether a process runs (not exited, nor exited and not yet reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def shared_dir(factory) -> Path:
    """The directory all of this run's workers share (each one's basetemp is in it)."""
    return factory.getbasetemp().parent if WORKER_ID else factory.getbasetemp()


@pytest.fixture(scope="session", autouse=True)
def missions_recording(request, tmp_path_factory):
    """Starts the missions' recording at the session's first test, if a test of the session
    reads them: the tests go on meanwhile; those that read them are queued last."""
    wanted = any("missions" in getattr(item, "fixturenames", ()) for item in request.session.items)
    recording = Recording(shared_dir(tmp_path_factory)) if wanted and WORKER == 0 else None
    yield
    if recording:
        recording.stop()


@pytest.fixture(scope="session")
def missions(tmp_path_factory) -> dict[str, Path]:
    """Every mission's bag (logs beside it), recorded once per test session (on xdist, per run),
    beside the tests that do not read them: waits for the recording to end."""
    import json
    import time

    shared = shared_dir(tmp_path_factory)
    done, pid = shared / "missions.json", shared / "missions.pid"
    deadline = time.monotonic() + 3600  # the recording's own time-outs end it long before
    while not done.is_file():  # written at once (a rename) by the recorder
        assert time.monotonic() < deadline, "the missions' recording never ended"
        if pid.is_file() and not alive(int(pid.read_text())) and not done.is_file():
            pytest.fail(f"the missions' recorder died:\n{(shared / 'missions.log').read_text()[-4000:]}")
        time.sleep(0.2)
    made = json.loads(done.read_text())
    assert "error" not in made, f"the missions, recorded by {made['recorded by']}, failed:\n{made['error']}"
    return {name: Path(bag) for name, bag in made["bags"].items()}


if __name__ == "__main__":
    sys.exit(recorder_main(*sys.argv[1:]))
