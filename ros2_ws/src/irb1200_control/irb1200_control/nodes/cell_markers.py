"""cell_markers: the cell as visualization_msgs/MarkerArray on /cell/markers (latched).

The desk, the sanding-belt pulley and its belt, the laser head and its beam, from the same
parameter file and shapes as the collision scene (irb1200_description/scene.py), in the
URDF's root frame; the trays' slots marked on the desk top; and the parts: where
/plant/status says each stands while it is free, in tool0 (frame_locked, so it rides with
the arm) while it is gripped. Published again whenever a part moves.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point
from irb1200_description import params as params_mod
from irb1200_description.frames import quaternion
from irb1200_description.scene import Scene, cell_objects, parse_parts_text, tray_marks, workpiece_in_tool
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
        for colour, T, size in tray_marks(p):
            self.markers.append(shape_marker(len(self.markers), "trays", "box", size, T, colours[colour]))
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
        self.params = p
        self.part_markers: list[Marker] = []
        self.pub = self.create_publisher(MarkerArray, CELL_MARKERS, LATCHED_QOS)
        self.create_subscription(DiagnosticStatus, PLANT_STATUS, self.on_plant_status, LATCHED_QOS)
        self.shown = ""
        self.show_parts(Scene.start_grip_poses(p))

    def show_parts(self, grip_poses) -> None:
        """A marker per part (namespace "workpiece", one id each): where it stands, or in tool0
        (frame_locked, so it rides with the arm) while it is gripped."""
        pl, colours = self.params.payload, self.params.cell.colours
        in_tool = workpiece_in_tool(self.params)
        while len(self.part_markers) < len(grip_poses):
            self.part_markers.append(shape_marker(len(self.markers) + len(self.part_markers), "workpiece", "cylinder",
                                                  (0.5 * pl.diameter, pl.height), np.eye(4), colours["workpiece"]))
        for m, T in zip(self.part_markers, grip_poses, strict=False):
            if T is None:
                m.header.frame_id, m.frame_locked = TOOL_FRAME, True
                pose_into(m, in_tool)
            else:
                m.header.frame_id, m.frame_locked = ROOT_FRAME, False
                pose_into(m, T @ in_tool)
        del self.part_markers[len(grip_poses):]
        self.publish()

    def on_plant_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        text = values.get("parts", "")
        if text == self.shown:
            return
        try:
            grip_poses = parse_parts_text(self.params, text)
        except ValueError as err:
            self.get_logger().error(f"plant status: {err}")
            return
        self.shown = text
        self.show_parts(grip_poses)

    def publish(self) -> None:
        self.pub.publish(MarkerArray(markers=self.markers + self.part_markers))


def main(args=None) -> int:
    return run_node(CellMarkers, args)
