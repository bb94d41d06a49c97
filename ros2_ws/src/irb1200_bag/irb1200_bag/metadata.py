"""A bag's metadata.yaml (`rosbag2_bagfile_information`, version 9): the bag's contents in
the dataclasses the writer, reader and recovery share, and the file read and written.

rosbag2 opens a bag by this file, not by the .mcap; it is written when the bag is closed
(and again by `recover`), atomically.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml

from irb1200_bag import BagError
from irb1200_bag.qos import parse_qos

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
METADATA_FILE = "metadata.yaml"
STORAGE_ID = "mcap"
INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE; also rosbag2's start time of an empty bag
# libyaml's safe loader where PyYAML was built with it: the same data, parsed in C
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


@dataclass
class TopicInfo:
    name: str
    type: str
    offered_qos_profiles: list[dict]
    type_description_hash: str
    message_count: int = 0


@dataclass
class FileInfo:
    path: str  # relative to the bag directory
    start_ns: int
    end_ns: int
    message_count: int


@dataclass
class BagInfo:
    path: Path
    files: list[FileInfo]
    topics: list[TopicInfo]
    ros_distro: str = ROS_DISTRO

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def start_ns(self) -> int:
        return min((f.start_ns for f in self.files if f.message_count), default=INFINITE_NS)

    @property
    def end_ns(self) -> int:
        return max((f.end_ns for f in self.files if f.message_count), default=0)

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0


def _time(ns: int) -> dict:
    return {"nanoseconds_since_epoch": ns}


def metadata(info: BagInfo) -> dict:
    """The `rosbag2_bagfile_information` mapping (version 9)."""
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": info.duration_ns},
        "starting_time": _time(info.start_ns),
        "message_count": info.message_count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": t.offered_qos_profiles,
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in info.topics
        ],
        # MCAP compresses inside the file (chunks); these name rosbag2's own file/message compression
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in info.files],
        "files": [
            {
                "path": f.path,
                "starting_time": _time(f.start_ns if f.message_count else INFINITE_NS),
                "duration": {"nanoseconds": f.end_ns - f.start_ns if f.message_count else 0},
                "message_count": f.message_count,
            }
            for f in info.files
        ],
        "custom_data": None,
        "ros_distro": info.ros_distro,
    }


def _dump(data: dict) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def serialized_metadata(info: BagInfo) -> str:
    """The mapping as the MCAP file's `rosbag2` metadata record holds it (`serialized_metadata`)."""
    return _dump(metadata(info))


def write_metadata(info: BagInfo) -> None:
    """metadata.yaml, replaced atomically so a crash never leaves half a file."""
    target = info.path / METADATA_FILE
    temporary = target.with_suffix(".yaml.tmp")
    temporary.write_text(_dump({"rosbag2_bagfile_information": metadata(info)}))
    os.replace(temporary, target)


def read_metadata(path: str | os.PathLike) -> BagInfo:
    """A bag's metadata.yaml. BagError (naming the file) if missing or not rosbag2 metadata."""
    bag = Path(path)
    file = bag / METADATA_FILE
    if not bag.exists():
        raise BagError(f"{bag}: no such bag directory")
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    if not file.is_file():
        if any(bag.glob("*.mcap")):
            raise BagError(f"{file}: missing (recorder killed?); rebuild it with `irb1200 bag recover {bag}`")
        raise BagError(f"{file}: missing; not a bag directory")
    try:
        data = yaml.load(file.read_text(), Loader=_YAML_LOADER)["rosbag2_bagfile_information"]
        if data["storage_identifier"] != STORAGE_ID:
            raise BagError(f"{file}: storage {data['storage_identifier']!r} is not supported (only mcap)")
        files = []
        for f in data["files"]:
            start = f["starting_time"]["nanoseconds_since_epoch"]
            files.append(FileInfo(f["path"], start, start + f["duration"]["nanoseconds"], f["message_count"]))
        topics = [
            TopicInfo(
                t["topic_metadata"]["name"],
                t["topic_metadata"]["type"],
                parse_qos(t["topic_metadata"].get("offered_qos_profiles")),
                t["topic_metadata"].get("type_description_hash", ""),
                t["message_count"],
            )
            for t in data["topics_with_message_count"]
        ]
    except BagError:
        raise
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise BagError(f"{file}: not valid YAML ({type(err).__name__})") from None
    except (KeyError, TypeError, ValueError) as err:
        raise BagError(f"{file}: not rosbag2 metadata (bad or missing {err})") from None
    return BagInfo(bag, files, topics, data.get("ros_distro", ""))
