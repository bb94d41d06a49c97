"""QoS profiles as rosbag2 stores them, and the QoS recorded offers call for.

rosbag2 keeps each topic's offered profiles (the `offered_qos_profiles` YAML, in metadata.yaml
and in the MCAP channel's metadata) so that a player can offer them again; the recorder and the
player pick their own QoS from them by rosbag2_transport's rules.
"""

from __future__ import annotations

import yaml


def _duration(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_profile(profile) -> dict:
    """A QoS profile (anything shaped like rclpy's QoSProfile) as a rosbag2 v9 YAML mapping."""
    return {
        "history": profile.history.name.lower(),
        "depth": int(profile.depth),
        "reliability": profile.reliability.name.lower(),
        "durability": profile.durability.name.lower(),
        "deadline": _duration(profile.deadline.nanoseconds),
        "lifespan": _duration(profile.lifespan.nanoseconds),
        "liveliness": profile.liveliness.name.lower(),
        "liveliness_lease_duration": _duration(profile.liveliness_lease_duration.nanoseconds),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: list[dict]) -> str:
    """The `offered_qos_profiles` channel metadata: the metadata.yaml list as a YAML document."""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False).strip() if profiles else ""


def parse_qos(value) -> list[dict]:
    """Offered profiles as metadata.yaml or a channel's metadata holds them: a list, or YAML text."""
    if isinstance(value, str):  # metadata versions < 9 stored the YAML as a string
        value = yaml.safe_load(value) if value else []
    return list(value or [])


def _all(profiles: list[dict], key: str, value: str) -> bool:
    return bool(profiles) and all(p[key] == value for p in profiles)


def request_qos(offered: list[dict]) -> tuple[str, str]:
    """(reliability, durability) a subscription asks for to match every offer (rosbag2's rule)."""
    reliability = "reliable" if _all(offered, "reliability", "reliable") else "best_effort"
    durability = "transient_local" if _all(offered, "durability", "transient_local") else "volatile"
    return reliability, durability


def replay_qos(offered: list[dict]) -> tuple[str, str]:
    """(reliability, durability) the player offers: what every recorded publisher offered, else
    (mixed or unknown offers) rosbag2's default, reliable and volatile."""
    offers = {(p["reliability"], p["durability"]) for p in offered}
    if len(offers) == 1:
        reliability, durability = offers.pop()
        if reliability in ("reliable", "best_effort") and durability in ("volatile", "transient_local"):
            return reliability, durability
    return "reliable", "volatile"
