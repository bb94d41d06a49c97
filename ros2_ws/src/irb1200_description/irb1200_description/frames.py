"""robot_state_publisher's job without ROS: a URDF's joint tree as tf transforms.

Every URDF joint is a transform from its parent link to its child link (tf's convention:
the child frame's pose in the parent frame): the joint's <origin>, then for a revolute or
continuous joint a rotation by its position about <axis>, for a prismatic one a translation
along it. Fixed joints go on /tf_static once, the moving ones on /tf with each state.
Transforms come as (parent, child, translation xyz, rotation quaternion x y z w).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

MOVING = ("revolute", "continuous", "prismatic")

Transform = tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (w >= 0)."""
    m = R
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    return float(x), float(y), float(z), float(w)


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    R: np.ndarray  # the origin's rotation
    axis: np.ndarray


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(x) for x in (text or default).split()], dtype=float)


def parse_joints(urdf: str) -> list[UrdfJoint]:
    """The joints of a URDF document, in document order."""
    root = ET.fromstring(urdf)
    if root.tag != "robot":
        raise ValueError("not a URDF: the root element is not <robot>")
    joints = []
    for j in root.findall("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        a = _floats(axis.get("xyz") if axis is not None else None, "1 0 0")
        joints.append(
            UrdfJoint(
                name=j.get("name"),
                kind=j.get("type"),
                parent=j.find("parent").get("link"),
                child=j.find("child").get("link"),
                xyz=_floats(origin.get("xyz") if origin is not None else None, "0 0 0"),
                R=rpy_matrix(*_floats(origin.get("rpy") if origin is not None else None, "0 0 0")),
                axis=a / np.linalg.norm(a),
            )
        )
    return joints


@dataclass(frozen=True)
class Visual:
    link: str
    kind: str  # "cylinder" | "box" (other URDF shapes are skipped)
    size: tuple[float, ...]  # cylinder: (radius, length); box: (x, y, z)
    pose: np.ndarray  # 4x4 in the link frame
    rgba: tuple[float, float, float, float]


def parse_visuals(urdf: str) -> list[Visual]:
    """The cylinders and boxes of a URDF's <visual> elements, with their materials' colours."""
    root = ET.fromstring(urdf)
    colours = {}
    for m in root.iter("material"):
        colour = m.find("color")
        if m.get("name") and colour is not None:
            colours[m.get("name")] = tuple(_floats(colour.get("rgba"), "0.5 0.5 0.5 1"))
    out = []
    for link in root.findall("link"):
        for v in link.findall("visual"):
            origin = v.find("origin")
            T = np.eye(4)
            T[:3, :3] = rpy_matrix(*_floats(origin.get("rpy") if origin is not None else None, "0 0 0"))
            T[:3, 3] = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
            material = v.find("material")
            rgba = (0.7, 0.7, 0.7, 1.0)
            if material is not None:
                inline = material.find("color")
                rgba = tuple(_floats(inline.get("rgba"), "") if inline is not None else colours.get(
                    material.get("name"), rgba))
            shape = v.find("geometry")
            cyl, box = shape.find("cylinder"), shape.find("box")
            if cyl is not None:
                out.append(Visual(link.get("name"), "cylinder", (float(cyl.get("radius")), float(cyl.get("length"))),
                                  T, rgba))
            elif box is not None:
                out.append(Visual(link.get("name"), "box", tuple(_floats(box.get("size"), "")), T, rgba))
    return out


def quaternion_multiply(a, b) -> tuple[float, float, float, float]:
    """Hamilton product a * b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


class FrameTree:
    def __init__(self, urdf: str):
        joints = parse_joints(urdf)
        self.fixed = [j for j in joints if j.kind == "fixed"]
        self.moving = [j for j in joints if j.kind in MOVING]
        children = [j.child for j in joints]
        self.root = next(j.parent for j in joints if j.parent not in children)
        # per moving joint, on Python floats (a state publisher computes these many times a
        # second): the origin's translation and quaternion, and the axis in the parent frame
        self._moving = [
            (j.parent, j.child, j.kind, tuple(j.xyz.tolist()), quaternion(j.R), tuple(j.axis.tolist()),
             tuple((j.R @ j.axis).tolist()))
            for j in self.moving
        ]

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.moving]

    def static_transforms(self) -> list[Transform]:
        return [(j.parent, j.child, tuple(j.xyz.tolist()), quaternion(j.R)) for j in self.fixed]

    def moving_transforms(self, positions: dict[str, float]) -> list[Transform]:
        """The moving joints' transforms at these positions (KeyError names a missing joint):
        the origin, then a rotation by the position about the axis (revolute, continuous) or
        a translation along it (prismatic)."""
        out = []
        for j, (parent, child, kind, xyz, q0, axis, axis_in_parent) in zip(self.moving, self._moving, strict=True):
            x = float(positions[j.name])
            if kind == "prismatic":
                out.append((parent, child, tuple(p + x * a for p, a in zip(xyz, axis_in_parent, strict=True)), q0))
            else:
                s, c = math.sin(0.5 * x), math.cos(0.5 * x)
                turn = (axis[0] * s, axis[1] * s, axis[2] * s, c)
                out.append((parent, child, xyz, quaternion_multiply(q0, turn)))
        return out


def compose(transforms: list[Transform], source: str, target: str) -> np.ndarray:
    """The 4x4 pose of `target` in `source`, chaining the transforms from the root down
    (what a tf listener's lookup does on a tree)."""
    parent_of = {child: (parent, xyz, q) for parent, child, xyz, q in transforms}

    def to_root(frame: str) -> tuple[list[str], np.ndarray]:
        T, chain = np.eye(4), [frame]
        while frame in parent_of:
            parent, xyz, (x, y, z, w) = parent_of[frame]
            step = np.eye(4)
            step[:3, :3] = quaternion_matrix((x, y, z, w))
            step[:3, 3] = xyz
            T = step @ T
            frame = parent
            chain.append(frame)
        return chain, T

    chain_s, T_s = to_root(source)
    chain_t, T_t = to_root(target)
    if chain_s[-1] != chain_t[-1]:
        raise KeyError(f"{source} and {target} are not in one tree")
    return np.linalg.inv(T_s) @ T_t


def quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
