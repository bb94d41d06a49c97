"""Load the robot and cell parameter file (config/irb1200.yaml) into plain numpy values."""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import os
import sys
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

PACKAGE = "irb1200_description"
# libyaml's safe loader where PyYAML was built with it: the same data, parsed in C (every node
# process reads the config at start)
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def share_dir(package: str = PACKAGE, source_file: str | None = None) -> Path:
    """The package's share directory: ament index, the venv prefix, or the source tree.

    The ament index answers in a sourced colcon workspace; `sys.prefix/share` holds the
    data files of a pip install; an editable install reads from the source checkout.
    """
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(package)))
    except Exception:  # noqa: BLE001 - no index or package not indexed: try the others
        pass
    candidates.append(Path(sys.prefix) / "share" / package)
    here = Path(source_file or __file__).resolve().parents[1]
    candidates.append(here)
    for path in candidates:
        if (path / "package.xml").is_file():
            return path
    raise FileNotFoundError(f"share directory of {package} not found (looked in {candidates})")


def default_config_path() -> Path:
    return Path(os.environ.get("IRB1200_CONFIG", share_dir() / "config" / "irb1200.yaml"))


log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Primitive:
    """A collision/visual primitive of a body: a cylinder from one point to another, or a box."""

    name: str
    kind: str  # "cylinder" | "box"
    size: tuple[float, ...]  # cylinder: (radius, length); box: (x, y, z)
    pose: np.ndarray  # 4x4 in the body's frame; a cylinder's axis is the pose's z

    @classmethod
    def cylinder(cls, name: str, radius: float, start, end) -> Primitive:
        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        axis = end - start
        length = float(np.linalg.norm(axis))
        if radius <= 0 or length <= 0:
            raise ValueError(f"cylinder {name!r} needs a positive radius and length")
        return cls(name, "cylinder", (float(radius), length), frame_along(axis / length, 0.5 * (start + end)))

    @classmethod
    def box(cls, name: str, size, centre) -> Primitive:
        size = tuple(float(x) for x in size)
        if len(size) != 3 or min(size) <= 0:
            raise ValueError(f"box {name!r} needs three positive sizes")
        pose = np.eye(4)
        pose[:3, 3] = centre
        return cls(name, "box", size, pose)

    def bounding_radius(self) -> float:
        """The farthest any point of it lies from its body frame's origin (a bound)."""
        centre = float(np.linalg.norm(self.pose[:3, 3]))
        if self.kind == "cylinder":
            radius, length = self.size
            return centre + math.hypot(radius, 0.5 * length)
        return centre + 0.5 * math.sqrt(sum(x * x for x in self.size))


def frame_along(z: np.ndarray, origin) -> np.ndarray:
    """A pose whose z axis is the unit vector z, at origin."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, origin
    return T


def parse_primitive(entry: dict) -> Primitive:
    name = str(entry["name"])
    if "cylinder" in entry:
        c = entry["cylinder"]
        return Primitive.cylinder(name, float(c["radius"]), c["from"], c["to"])
    if "box" in entry:
        b = entry["box"]
        return Primitive.box(name, b["size"], b["centre"])
    raise ValueError(f"geometry {name!r} is neither a cylinder nor a box")


@dataclass(frozen=True)
class RobotParams:
    joint_names: tuple[str, ...]
    alpha: np.ndarray
    a: np.ndarray
    d: np.ndarray
    offset: np.ndarray
    mass: np.ndarray
    com: np.ndarray  # (6, 3) in DH frame i
    inertia: np.ndarray  # (6, 3, 3) about the COM, DH frame i axes
    armature: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    tau_max: np.ndarray
    gravity: np.ndarray
    geometry: dict  # link name -> tuple of Primitive (base_link: world frame; link_i: DH frame i)
    colours: dict  # primitive name (or "arm", the default) -> RGBA

    def colour(self, primitive: str) -> tuple[float, ...]:
        return tuple(self.colours.get(primitive, self.colours["arm"]))

    @property
    def n(self) -> int:
        return len(self.joint_names)


@dataclass(frozen=True)
class PayloadParams:
    height: float
    diameter: float
    mass: float
    com_in_tool: np.ndarray
    example_loads: dict  # name -> {mass, com, inertia (ixx iyy izz ixy ixz iyz)}

    def example_load(self, name: str):
        """One of `example_loads` as load data."""
        from .load import Load

        raw = self.example_loads[name]
        return Load.from_values(raw["mass"], raw["com"], raw["inertia"])

    def inertia_per_kg(self) -> np.ndarray:
        """Rotational inertia of the solid cylinder about its COM, tool axes, per kg."""
        r, h = 0.5 * self.diameter, self.height
        lateral = (3.0 * r * r + h * h) / 12.0
        return np.diag([lateral, lateral, 0.5 * r * r])

    def load(self, mass: float | None = None):
        """The workpiece as load data (a solid cylinder on the grip's COM), `mass` kg if given."""
        from .load import Load

        m = self.mass if mass is None else float(mass)
        return Load(m, self.com_in_tool.copy(), m * self.inertia_per_kg())


@dataclass(frozen=True)
class Desk:
    top_z: float
    size: np.ndarray  # x, y extent of the top
    centre_xy: np.ndarray


@dataclass(frozen=True)
class Trays:
    input: np.ndarray  # (slots, 2): x, y of a part's base centre on the desk top
    output: np.ndarray
    reject: np.ndarray  # x, y
    parts: int  # parts in the input tray at start


@dataclass(frozen=True)
class Laser:
    position: np.ndarray
    direction: np.ndarray
    body_size: np.ndarray  # along, across, across the beam


@dataclass(frozen=True)
class Pulley:
    centre: np.ndarray
    axis: np.ndarray
    radius: float
    width: float
    contact_stiffness: float  # N/m
    contact_damping: float  # N s/m
    friction: float
    belt_length: float
    belt_direction: np.ndarray


@dataclass(frozen=True)
class Collision:
    rest_tolerance: float
    path_tolerance: float


@dataclass(frozen=True)
class CellParams:
    desk: Desk
    trays: Trays
    laser: Laser
    pulley: Pulley
    colours: dict[str, tuple[float, ...]]  # object name -> RGBA
    collision: Collision


@dataclass(frozen=True)
class Polish:
    force: float
    arc_deg: float
    standoff: float
    side_entry: float
    approach_time: float
    sweep_durations: tuple[float, ...]
    tail_time: float
    release_time: float
    retract: float
    exit_rise: float


@dataclass(frozen=True)
class PickLift:
    height: float
    duration: float


@dataclass(frozen=True)
class GripTolerance:
    position: float
    angle_deg: float


@dataclass(frozen=True)
class ExcitedJoint:
    joint: int  # 1-based
    amplitude: float  # rad
    half_periods: int


@dataclass(frozen=True)
class Excitation:
    duration: float
    joints: tuple[ExcitedJoint, ...]  # each [joint, amplitude, half-periods] in the file


@dataclass(frozen=True)
class Turn:
    angle_deg: float
    duration: float


@dataclass(frozen=True)
class Identification:
    pose_deg: np.ndarray
    approach_time: float
    duration: float
    turn: Turn
    amplitudes: np.ndarray
    harmonics: tuple[int, ...]
    candidates: int
    seed: int


@dataclass(frozen=True)
class Cycle:
    place_drop: float  # m
    clear_height: float  # m
    mass_tolerance: float  # kg


@dataclass(frozen=True)
class TimeOptimal:
    torque_margin: float  # share of the effort limits
    speed_scale: float  # default speed override, 0 < s <= 1
    grid_points: int


@dataclass(frozen=True)
class TaskParams:
    pick_pose: np.ndarray  # 3 x 4 rows of the tool's pose in the world
    laser_pose: np.ndarray
    polish_pose: np.ndarray
    laser_stroke: float
    laser_standoff: float
    polish: Polish
    pick_lift: PickLift
    segment_duration: float
    settle_time: float
    abort_stop_time: float
    grip_tolerance: GripTolerance
    rate_gain: dict[str, float]  # task name -> the joint rate law's gain
    excitation: Excitation
    identification: Identification
    speed_margin: float
    rate: float  # Hz
    cycle: Cycle
    time_optimal: TimeOptimal


def typed(cls, raw, where: str):
    """`raw` (a mapping from the YAML file, or a list of the fields in order) as the dataclass
    `cls`: every field there, nothing else (a misspelt key fails here, naming it), each value
    of its field's type."""
    hints = typing.get_type_hints(cls)
    if isinstance(raw, list | tuple):
        if len(raw) != len(hints):
            raise ValueError(f"{where} must list {', '.join(hints)}, got {raw!r}")
        raw = dict(zip(hints, raw, strict=True))
    if not isinstance(raw, dict):
        raise ValueError(f"{where} must be a mapping, got {raw!r}")
    unknown, missing = set(raw) - set(hints), set(hints) - set(raw)
    if unknown or missing:
        raise ValueError(f"{where}: " + "; ".join(
            part for part in (unknown and f"unknown {', '.join(sorted(unknown))}",
                              missing and f"missing {', '.join(sorted(missing))}") if part))
    return cls(**{name: _value(hint, raw[name], f"{where}.{name}") for name, hint in hints.items()})


def _value(hint, value, where: str):
    try:
        if dataclasses.is_dataclass(hint):
            return typed(hint, value, where)
        if hint is np.ndarray:
            array = np.array(value, dtype=float)
            array.flags.writeable = False  # shared by every reader of the file
            return array
        if hint is float:
            return float(value)
        if hint is int:
            if isinstance(value, bool) or int(value) != value:
                raise ValueError("not an integer")
            return int(value)
        origin, args = typing.get_origin(hint), typing.get_args(hint)
        if origin is tuple:
            return tuple(_value(args[0], x, f"{where}[{i}]") for i, x in enumerate(value))
        if origin is dict:
            return {str(k): _value(args[1], v, f"{where}.{k}") for k, v in value.items()}
    except (TypeError, ValueError) as err:
        if str(err).startswith(where):
            raise
        raise ValueError(f"{where}: {value!r} is not a {getattr(hint, '__name__', hint)} ({err})") from None
    raise TypeError(f"{where}: no reader for {hint}")


@dataclass(frozen=True)
class Params:
    robot: RobotParams
    payload: PayloadParams
    cell: CellParams
    tasks: TaskParams
    path: Path

    def pose(self, name: str) -> np.ndarray:
        """A task pose from the file (`pick_pose`, ...) as a 4x4 homogeneous matrix."""
        T = np.eye(4)
        T[:3, :] = getattr(self.tasks, name)
        return T


def check_inertia(I: np.ndarray, body: int) -> None:
    """Warn when principal moments violate the triangle inequality (no real body has them)."""
    moments = np.linalg.eigvalsh(I)
    if np.all(moments == 0.0):
        return
    for k in range(3):
        others = moments.sum() - moments[k]
        if moments[k] > others + 1e-12:
            log.warning(
                "inertia of body %d breaks the triangle inequality (%.4f > %.4f); "
                "kept as given for comparison with the report",
                body,
                moments[k],
                others,
            )
            return


def _robot(raw: dict) -> RobotParams:
    arr = functools.partial(np.asarray, dtype=float)
    limits = np.radians(arr(raw["position_limits_deg"]))
    inertia = np.array([np.diag(diag) for diag in arr(raw["inertia_diag"])])
    for i, I in enumerate(inertia, start=1):
        check_inertia(I, i)
    dh = raw["dh"]
    return RobotParams(
        joint_names=tuple(raw["joint_names"]),
        alpha=arr(dh["alpha"]),
        a=arr(dh["a"]),
        d=arr(dh["d"]),
        offset=arr(dh["offset"]),
        mass=arr(raw["mass"]),
        com=arr(raw["com"]),
        inertia=inertia,
        armature=arr(raw["armature"]),
        q_min=limits[:, 0],
        q_max=limits[:, 1],
        v_max=np.radians(arr(raw["velocity_limits_deg_s"])),
        a_max=np.radians(arr(raw["acceleration_limits_deg_s2"])),
        tau_max=arr(raw["effort_limit"]),
        gravity=arr(raw["gravity"]),
        geometry={link: tuple(parse_primitive(e) for e in entries) for link, entries in raw["geometry"].items()},
        colours={name: tuple(float(x) for x in rgba) for name, rgba in raw["colours"].items()},
    )


@functools.lru_cache(maxsize=8)
def _load_cached(path: str) -> Params:
    with open(path, encoding="utf-8") as f:
        raw = yaml.load(f, Loader=_YAML_LOADER)
    pl = raw["payload"]
    payload = PayloadParams(
        height=float(pl["height"]),
        diameter=float(pl["diameter"]),
        mass=float(pl["mass"]),
        com_in_tool=np.asarray(pl["com_in_tool"], dtype=float),
        example_loads=dict(pl.get("example_loads", {})),
    )
    cell, tasks = typed(CellParams, raw["cell"], "cell"), typed(TaskParams, raw["tasks"], "tasks")
    if not 0 <= cell.trays.parts <= len(cell.trays.input):
        raise ValueError(f"cell.trays.parts: {cell.trays.parts} parts in {len(cell.trays.input)} input slots")
    return Params(_robot(raw["robot"]), payload, cell, tasks, Path(path))


def load(path: str | os.PathLike | None = None) -> Params:
    """Parse the parameter file once per path; the arrays are shared, treat them as read-only."""
    return _load_cached(str(Path(path) if path else default_config_path()))
