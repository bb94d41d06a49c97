"""cell_markers: the cell as visualization_msgs/MarkerArray on /cell/markers (latched).

The desk, the sanding-belt pulley and its belt, the laser head and its beam, from the same
parameter file and shapes as the collision scene (irb1200_description/scene.py), in the
URDF's root frame; and the workpiece: where /plant/status says it stands while it is free,
in tool0 (frame_locked, so it rides with the arm) while it is gripped. Published again
whenever the gripper's state changes.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point
from irb1200_description import params as params_mod
from irb1200_description.frames import quaternion, quaternion_matrix
from irb1200_description.scene import Scene, cell_objects, workpiece_in_tool
from irb1200_plumbing.common import CELL_MARKERS, LATCHED_QOS, PLANT_STATUS, declare, run_node
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

ROOT_FRAME = "base_link"  # the URDF's root: the robot base stands at the world origin (docs/design.md §3)
TOOL_FRAME = "tool0"


def pose_into(marker: Marker, T: np.ndarray) -> None:
    p, o = marker.pose.position, marker.pose.orientation
    p.x, p.y, p.z = (float(x) for x in T[:3, 3])
    o.x, o.y, o.z, o.w = quaternion(T[:3, :3])


def shape_marker(ident: int, ns: str, kind: str, size, T: np.ndarray, rgba) -> Marker:
    m = Marker(ns=ns, id=ident, action=Marker.ADD)
    m.header.frame_id = ROOT_FRAME
    if kind == "cylinder":
        radius, length = size
        m.type = Marker.CYLINDER
        m.scale.x = m.scale.y = 2.0 * radius
        m.scale.z = length
    else:
        m.type = Marker.CUBE
        m.scale.x, m.scale.y, m.scale.z = size
    pose_into(m, T)
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    return m


class CellMarkers(Node):
    def __init__(self, **node_options):
        super().__init__("cell_markers", **node_options)
        p = params_mod.load()
        self.beam_length = declare(self, "beam_length", 0.08, "length of the laser beam marker, m")
        colours = p.cell.colours
        self.markers = []
        for ident, (name, T, kind, size) in enumerate(cell_objects(p)):
            self.markers.append(shape_marker(ident, name, kind, size, T, colours[name]))
        beam = Marker(ns="beam", id=len(self.markers), type=Marker.ARROW, action=Marker.ADD)
        beam.header.frame_id = ROOT_FRAME
        start = p.cell.laser.position
        direction = p.cell.laser.direction
        end = start + self.beam_length * direction / np.linalg.norm(direction)
        beam.points = [Point(x=float(a), y=float(b), z=float(c)) for a, b, c in (start, end)]
        beam.scale.x, beam.scale.y, beam.scale.z = 0.004, 0.008, 0.01  # shaft and head diameters, head length
        rgba = colours["beam"]
        beam.pose.orientation.w = 1.0
        beam.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        self.markers.append(beam)
        pl = p.payload
        self.in_tool = workpiece_in_tool(p)
        on_desk = Scene.desk_grip_pose(p) @ self.in_tool
        self.workpiece = shape_marker(
            len(self.markers), "workpiece", "cylinder", (0.5 * pl.diameter, pl.height), on_desk, colours["workpiece"]
        )
        self.markers.append(self.workpiece)
        self.pub = self.create_publisher(MarkerArray, CELL_MARKERS, LATCHED_QOS)
        self.create_subscription(DiagnosticStatus, PLANT_STATUS, self.on_plant_status, LATCHED_QOS)
        self.shown: tuple | None = None
        self.publish()

    def on_plant_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        held = values.get("holding") == "true"
        where = values.get("workpiece", "")
        if (held, where) == self.shown:
            return
        self.shown = (held, where)
        m = self.workpiece
        if held:
            m.header.frame_id, m.frame_locked = TOOL_FRAME, True
            pose_into(m, self.in_tool)
        elif where:
            try:
                x, y, z, qx, qy, qz, qw = (float(v) for v in where.split())
            except ValueError:
                self.get_logger().error(f"plant status: workpiece {where!r} is not x y z qx qy qz qw")
                return
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = quaternion_matrix((qx, qy, qz, qw)), (x, y, z)
            m.header.frame_id, m.frame_locked = ROOT_FRAME, False
            pose_into(m, T)
        self.publish()

    def publish(self) -> None:
        self.pub.publish(MarkerArray(markers=self.markers))


def main(args=None) -> int:
    return run_node(CellMarkers, args)
