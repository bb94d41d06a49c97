"""Message definitions and RIHS01 type hashes, from the installed interface files.

A bag's schemas must hold the definition text rosbag2 builds, and its channels the type hash
rosidl generated, for other ROS tools to read the types as theirs. Both come from the .msg and
.json files, without rclpy (only `message_class` imports a generated class).
"""

from __future__ import annotations

import importlib
import json
import os
import re
import sys
from pathlib import Path

from irb1200_bag import BagError

# rosbag2_storage_mcap's message_definition_cache.cpp, to build the same text
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string".split()
)
_DELIMITER = "=" * 80 + "\n"


def share_directory(package: str) -> Path:
    """The package's share directory: from the ament index if set up, else the venv's share/."""
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            return Path(get_package_share_directory(package))
        except PackageNotFoundError:
            pass
    return Path(sys.prefix) / "share" / package


def _split_type(type_name: str) -> tuple[str, str, str]:
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise BagError(f"{type_name}: not a ROS interface type name (pkg/msg/Name)")
    package, kind, name = match.groups()
    return package, kind or "msg", name


def _interface_file(type_name: str, suffix: str) -> Path:
    package, kind, name = _split_type(type_name)
    path = share_directory(package) / kind / f"{name}{suffix}"
    if not path.is_file():
        raise BagError(f"{path}: no {suffix} file for {type_name}")
    return path


def _dependencies(text: str, package: str) -> list[str]:
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        type_name = match.group(1)
        if type_name in _PRIMITIVES:
            continue
        found.add(type_name if "/" in type_name else f"{package}/{type_name}")
    return sorted(found)  # rosbag2 keeps them in a std::set


def message_definition(type_name: str) -> str:
    """The concatenated .msg text rosbag2 stores as a `ros2msg` schema."""
    seen: set[str] = set()

    def text_with_dependencies(name: str, depth: int) -> str:
        if depth == 0:
            raise BagError(f"{type_name}: message definition nests too deep")
        text = _interface_file(name, ".msg").read_text()
        for dependency in _dependencies(text, _split_type(name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                text += "\n" + _DELIMITER + f"MSG: {dependency}\n" + text_with_dependencies(dependency, depth - 1)
        return text

    return text_with_dependencies(type_name, 50)


def message_class(type_name: str):
    """The generated Python class of a message type (imports its package, which needs ROS)."""
    package, kind, name = _split_type(type_name)
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def type_hash(type_name: str) -> str:
    """The type's RIHS01 hash, as rosidl generated it into share/<pkg>/msg/<Name>.json."""
    path = _interface_file(type_name, ".json")
    package, kind, name = _split_type(type_name)
    full_name = f"{package}/{kind}/{name}"
    for entry in json.loads(path.read_text())["type_hashes"]:
        if entry["type_name"] == full_name:
            return entry["hash_string"]
    raise BagError(f"{path}: no type hash for {full_name}")


STAMP_TYPES = ("std_msgs/Header", "builtin_interfaces/Time")


def opens_with_stamp(type_name: str) -> bool:
    """Whether a message type's first field is a std_msgs/Header or a builtin_interfaces/Time
    (rosgraph_msgs/Clock): then its serialized form opens with that stamp."""
    for line in _interface_file(type_name, ".msg").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            return line.split()[0] in STAMP_TYPES
    return False
