"""What a node process takes from its environment before ROS starts in it: Fast DDS's
participant profile (use_discovery_profile) and the CPUs a launcher gives it (take_cpus).
Nothing here imports ROS, so a launcher sets the profile and starts the node processes
before it loads rclpy itself."""

from __future__ import annotations

import os
from pathlib import Path

# Fast DDS participant profiles beside this module (discovery_environment)
PROFILE = "fastdds.xml"
LOCALHOST_PROFILE = "fastdds_localhost.xml"


def discovery_environment(env) -> dict[str, str]:
    """The variables use_discovery_profile sets, given the environment `env`: Fast DDS's
    default profile, the project's (fastdds.xml: its announcements, UDPv4 alone), unless the
    user has a profile of their own or another RMW. rmw_fastrtps's LOCALHOST discovery range
    adds shared memory to any profile's transports, so under LOCALHOST it is
    fastdds_localhost.xml, the same localhost-only discovery on UDPv4, with the range
    SYSTEM_DEFAULT (which rmw_fastrtps leaves to the profile); a process that inherits both
    keeps them."""
    rmw = env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if rmw != "rmw_fastrtps_cpp" or "FASTDDS_DEFAULT_PROFILES_FILE" in env:
        return {}
    general, localhost = (str(Path(__file__).with_name(name)) for name in (PROFILE, LOCALHOST_PROFILE))
    current = env.get("FASTRTPS_DEFAULT_PROFILES_FILE")
    if current not in (None, general, localhost):
        return {}
    scope = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    if scope == "LOCALHOST" or (scope == "SYSTEM_DEFAULT" and current == localhost):
        chosen = {"FASTRTPS_DEFAULT_PROFILES_FILE": localhost, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}
    else:
        chosen = {"FASTRTPS_DEFAULT_PROFILES_FILE": general}
    return chosen if Path(chosen["FASTRTPS_DEFAULT_PROFILES_FILE"]).is_file() else {}


def use_discovery_profile() -> None:
    """Fast DDS with the project's participant profile (discovery_environment: announce for 3
    s, so that nodes started together find each other at once; UDPv4 alone, so that a
    restarted node hears its writers). Call before rclpy.init; child processes inherit it."""
    os.environ.update(discovery_environment(os.environ))


# the CPUs a launcher gives a node process (launcher.start_process), as "0" or "1,2,3": the
# node moves onto them once it is made (take_cpus), so that the graph's start-up, every node
# importing and making itself at once, has every CPU
CPUS_VARIABLE = "IRB1200_CPUS"


def take_cpus() -> None:
    """Move this process onto the CPUs `CPUS_VARIABLE` names, if it is set (move_threads)."""
    names = os.environ.get(CPUS_VARIABLE)
    if names:
        move_threads({int(cpu) for cpu in names.split(",")})


def move_threads(cpus: set[int]) -> None:
    """Move every thread of this process (DDS's among them) onto `cpus`; a thread started
    meanwhile by one not yet moved is moved too, and every thread started later inherits
    the CPUs of the one that starts it."""
    moved: set[int] = set()
    while new := {int(tid) for tid in os.listdir("/proc/self/task")} - moved:
        for tid in new:
            try:
                os.sched_setaffinity(tid, cpus)
            except ProcessLookupError:  # the thread has ended
                pass
        moved |= new
