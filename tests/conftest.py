"""Shared test fixtures: every graph a test starts lives on its own ROS domain."""

from __future__ import annotations

import itertools
import os

import pytest

# Domains 0-99 are free for the graph tests; 100-149 are test_bag.py's; 150-232 for the rest.
_domains = itertools.cycle(range(20 + (os.getpid() % 8) * 10, 20 + (os.getpid() % 8) * 10 + 10))


def next_domain() -> int:
    return next(_domains)


@pytest.fixture
def ros_env(tmp_path):
    """Environment for child processes: a private ROS domain, localhost discovery only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(next_domain())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["TMP"] = str(tmp_path)
    return env
