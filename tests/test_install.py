"""After `make`, every console script is where `ros2 run` looks and in .venv/bin, and runs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from importlib.metadata import distribution
from pathlib import Path

import pytest
import rclpy
from conftest import start_node
from irb1200_bringup.registry import NODES, RECORDER, SERVER, VIEW, graph, start_gate
from irb1200_plumbing.common import CELL_MARKERS, JOINT_STATES

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
INSTALL = ROOT / "ros2_ws" / "install"
BIN = Path(sys.executable).parent
PACKAGES = sorted(p.parent.name for p in SRC.glob("irb1200_*/package.xml"))
# executables that are not ROS nodes answer --help and exit
COMMANDS = {"irb1200", "irb1200_urdf"}


def console_scripts() -> list[tuple[str, str]]:
    """(package, executable) of every console script the installed packages declare."""
    return [(pkg, ep.name) for pkg in PACKAGES for ep in distribution(pkg).entry_points.select(group="console_scripts")]


def test_every_node_of_the_registry_is_an_executable_of_its_package():
    for node in NODES:
        found = distribution(node.package).entry_points.select(group="console_scripts", name=node.name)
        assert [ep.value for ep in found] == [f"{node.module}:main"], f"ros2 run {node.package} {node.name}"
    assert {exe for _, exe in console_scripts()} == {n.name for n in NODES} | COMMANDS | {"bag_player"}


def test_the_graph_and_the_plants_start_gate_follow_the_nodes_roles():
    """graph() leaves out what is not asked for; the start gate waits on every topic the
    graph writes for each of its readers, a recorder and a live view's server reading all."""
    assert [n.name for n in graph()] == [n.name for n in NODES if n.role != SERVER]
    assert [n.role for n in graph(server=True)] == [n.role for n in NODES]
    assert {VIEW, RECORDER} & {n.role for n in graph(view=False, recorder=False)} == set()
    # /joint_states: the encoder, the sequencer, the state publisher, then the recorder and the server
    assert start_gate(graph(recorder=False))[JOINT_STATES] == 3
    assert start_gate(graph())[JOINT_STATES] == 4
    assert start_gate(graph(server=True))[JOINT_STATES] == 5
    # the markers are the recorder's alone to read; without it no one waits for them
    assert start_gate(graph())[CELL_MARKERS] == 1 and CELL_MARKERS not in start_gate(graph(recorder=False))


def test_package_manifests_are_ament_python():
    from catkin_pkg.package import parse_package

    for pkg in PACKAGES:
        manifest = parse_package(str(SRC / pkg / "package.xml"))  # raises on an invalid e-mail
        assert manifest.package_format == 3
        assert manifest.get_build_type() == "ament_python"
        assert (SRC / pkg / "resource" / pkg).is_file()
        assert f"$base/lib/{pkg}" in (SRC / pkg / "setup.cfg").read_text()


@pytest.mark.parametrize("pkg,exe", console_scripts())
def test_executable_installed_for_ros2_run_and_venv(pkg, exe):
    assert (INSTALL / pkg / "lib" / pkg / exe).is_file(), f"ros2 run {pkg} {exe} would not find it"
    assert (BIN / exe).is_file()


@pytest.mark.cli
def test_commands_run():
    for pkg, exe in console_scripts():
        if exe in COMMANDS:
            out = subprocess.run([str(INSTALL / pkg / "lib" / pkg / exe), "--help"], capture_output=True, text=True)
            assert out.returncode == 0, out.stderr
            assert "usage" in out.stdout.lower()


def test_nodes_start_and_stop_cleanly(ros_env, ros_context):
    nodes = [(pkg, exe) for pkg, exe in console_scripts() if exe not in COMMANDS]
    assert len(nodes) == len(NODES) + 1, nodes  # the registry's and bag_player
    procs = {}
    for pkg, exe in nodes:
        if exe == "bag_player":
            continue  # needs a bag to play; covered by tests/test_bag.py
        # the recorder's bag in the test's directory, the server on a port of its own
        params = {"bag_recorder": {"output": f"{ros_env['TMP']}/install_bag"},
                  "foxglove_server": {"port": 0}}.get(exe)
        procs[exe] = start_node(INSTALL / pkg / "lib" / pkg / exe, ros_env, params)
    # until every node is in the graph (it is up and spinning), as a probe on their domain sees it
    probe = rclpy.create_node("install_probe", context=ros_context)
    deadline = time.monotonic() + 60
    while not set(procs) <= set(probe.get_node_names()):
        for exe, proc in procs.items():
            assert proc.poll() is None, f"{exe} exited early: {proc.communicate()[1]}"
        assert time.monotonic() < deadline, f"nodes seen: {probe.get_node_names()}"
        time.sleep(0.05)
    probe.destroy_node()
    for exe, proc in procs.items():
        assert proc.poll() is None, f"{exe} exited early: {proc.communicate()[1]}"
        proc.send_signal(signal.SIGINT)
    for exe, proc in procs.items():
        try:
            out, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGUSR1)  # the node prints where every thread is (common.init_ros)
            time.sleep(1.0)
            proc.kill()
            pytest.fail(f"{exe} still running 20 s after SIGINT; its threads:\n{proc.communicate()[1][-6000:]}")
        assert proc.returncode == 0, f"{exe} exited {proc.returncode}: {err}"
        assert "Traceback" not in err, f"{exe}: {err}"


def test_discovery_profile_is_the_projects_unless_the_user_brings_one(monkeypatch):
    from irb1200_plumbing.environment import use_discovery_profile

    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION",
                "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.delenv(var, raising=False)
    use_discovery_profile()
    profile = Path(os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"])
    assert profile.is_file() and "<initialAnnouncements>" in profile.read_text()
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", "/theirs.xml")
    use_discovery_profile()
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/theirs.xml"
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE")
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    use_discovery_profile()
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ


def test_discovery_profile_is_udpv4_alone_and_localhost_keeps_it_so():
    """rmw_fastrtps's LOCALHOST adds shared memory to any profile, so the project's LOCALHOST is
    its own localhost profile under SYSTEM_DEFAULT; a child that inherits both keeps them."""
    from irb1200_plumbing.environment import discovery_environment

    general = discovery_environment({})
    profile = Path(general["FASTRTPS_DEFAULT_PROFILES_FILE"])
    assert general == {"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)}
    local = discovery_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert local["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    localhost = Path(local["FASTRTPS_DEFAULT_PROFILES_FILE"])
    for path in (profile, localhost):
        text = path.read_text()
        assert "<initialAnnouncements>" in text and "<useBuiltinTransports>false</useBuiltinTransports>" in text
        assert "<type>UDPv4</type>" in text and "<type>SHM</type>" not in text
    assert "<address>127.0.0.1</address>" in localhost.read_text()
    assert discovery_environment(local) == local  # a child process of one that set them
    assert discovery_environment({**local, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}) == local
    assert discovery_environment({**local, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) == general
    assert discovery_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}) == general
    theirs = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/theirs.xml", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert discovery_environment(theirs) == {}
    assert discovery_environment({"FASTDDS_DEFAULT_PROFILES_FILE": "/theirs.xml"}) == {}
    cyclone = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert discovery_environment(cyclone) == {}


def test_a_node_process_takes_the_cpus_its_launcher_names_with_every_thread(monkeypatch):
    """launcher.start_process names a node's CPUs in IRB1200_CPUS; the node moves onto them
    once made (common.run_node), its threads started before (DDS's) as well."""
    from irb1200_plumbing.environment import CPUS_VARIABLE, take_cpus

    every = os.sched_getaffinity(0)
    first = {min(every)}
    release = threading.Event()
    started = threading.Event()
    tids = []

    def worker():
        tids.append(threading.get_native_id())
        started.set()
        release.wait(10)

    thread = threading.Thread(target=worker)
    thread.start()
    started.wait(10)
    try:
        monkeypatch.delenv(CPUS_VARIABLE, raising=False)
        take_cpus()
        assert os.sched_getaffinity(tids[0]) == every  # no variable: where it was
        monkeypatch.setenv(CPUS_VARIABLE, ",".join(map(str, sorted(first))))
        take_cpus()
        assert os.sched_getaffinity(0) == first and os.sched_getaffinity(tids[0]) == first
    finally:
        release.set()
        thread.join()
        os.sched_setaffinity(0, every)
