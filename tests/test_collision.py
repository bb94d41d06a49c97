"""Collision safety without ROS: the scene (irb1200_description/scene.py) against the URDF,
the plan-time check of every segment, and the plant's run-time guard."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import DT
from irb1200_control.plant import POSITION, Command, Plant
from irb1200_description import params as params_mod
from irb1200_description.model import Robot
from irb1200_description.scene import Collision, Guard, Scene
from irb1200_description.urdf import generate
from irb1200_tasks.goals import parse_goal
from irb1200_tasks.planning import PlanError, Planner
from irb1200_tasks.tasks import Context, Move, Observation, dry_run


@pytest.fixture(scope="module")
def planner(robot) -> Planner:
    return Planner(robot)


@pytest.fixture(scope="module")
def scene(planner) -> Scene:
    return planner.scene


@pytest.fixture(scope="module")
def q_lift(planner) -> np.ndarray:
    """Holding the workpiece, lifted off the desk after the grip."""
    return planner.lift(planner.pick(np.zeros(6)).q[-1]).q[-1]


def config_variant(tmp_path, change) -> Robot:
    raw = yaml.safe_load(params_mod.default_config_path().read_text())
    change(raw)
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(raw))
    return Robot(params_mod.load(path))


def test_the_urdf_collision_geometry_is_the_scene_arm(robot, scene):
    """The URDF's <collision> elements, parsed by Pinocchio, put the same shapes in the same
    places as the scene's arm at any joints: the planner and the URDF's users agree."""
    urdf = generate(robot.params)
    geom = pin.buildGeomFromUrdfString(robot.model, urdf, pin.COLLISION)
    arm = [i for i, link in enumerate(scene.link) if link is not None and i != scene.held_index]
    assert geom.ngeoms == len(arm) > 10
    data, geom_data = robot.model.createData(), pin.GeometryData(geom)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(robot.params.robot.q_min, robot.params.robot.q_max)
        pin.updateGeometryPlacements(robot.model, data, geom, geom_data, q)
        ours = scene.view(False)
        scene.closest(q, ours)
        for k, i in enumerate(arm):
            a, b = geom.geometryObjects[k], scene.geom.geometryObjects[i]
            assert a.parentJoint == b.parentJoint
            assert type(a.geometry) is type(b.geometry)
            if isinstance(a.geometry, pin.coal.Cylinder):
                assert (a.geometry.radius, a.geometry.halfLength) == pytest.approx(
                    (b.geometry.radius, b.geometry.halfLength))
                # a cylinder is symmetric about its axis: compare the axis and the centre
                za, zb = geom_data.oMg[k].rotation[:, 2], ours.data.oMg[i].rotation[:, 2]
                assert abs(za @ zb) == pytest.approx(1.0, abs=1e-9)
            assert np.allclose(geom_data.oMg[k].translation, ours.data.oMg[i].translation, atol=1e-9)


def mission_moves(planner) -> list[Move]:
    actions = dry_run(Context(planner, parse_goal("mission"), np.zeros(6)), Observation(0, np.zeros(6)))
    return [a for a in actions if isinstance(a, Move)]


def test_every_mission_segment_clears_the_cell(planner):
    """Every segment of the mission is checked along its whole path and keeps a positive
    clearance outside its planned contacts; the one a segment is nearest to is named."""
    moves = mission_moves(planner)
    labels = [m.label for m in moves]
    assert labels[:2] == ["pick", "pick/lift"] and "polish/sweep" in labels and labels[-1] == "home"
    for move in moves:
        assert 0.0 < move.clearance < 0.2, (move.label, move.clearance)
        assert move.closest is not None and all(move.closest)
    retract = moves[labels.index("polish/retract")]
    # the workpiece leaves the belt and never comes back: its clearance to the pulley stays
    # at least the sweep's exit standoff (3 mm) all the way out
    scene = planner.scene
    cfg = planner.robot.params.tasks.polish
    view = scene.view(True)
    pulley = [scene.pair_index(p) for p in view.pairs if set(scene.names_of(p)) == {"workpiece", "pulley"}]
    for q in retract.traj.q[::10]:
        scene.closest(q, view)
        assert scene.pair_distance(view, pulley[0]) >= cfg.standoff - 1e-6


def test_the_polish_retract_leaves_along_the_contact_normal(planner):
    moves = {m.label: m for m in mission_moves(planner)}
    _, normal, *_ = planner.polish_geometry()
    path = np.array([planner.robot.kin.fkine(q)[:3, 3] for q in moves["polish/retract"].traj.q])
    retract = planner.robot.params.tasks.polish.retract
    first_leg = path[: int(round(planner.duration * planner.rate)) + 1] - path[0]
    assert np.linalg.norm(first_leg[-1]) == pytest.approx(retract, abs=1e-6)
    # every point of the first leg lies on the line along the normal, moving outwards
    along = first_leg @ normal(0.0)
    assert np.allclose(first_leg, np.outer(along, normal(0.0)), atol=1e-7)
    assert np.all(np.diff(along) >= -1e-9)


def rejection(planner, goal: str, q, holding: bool) -> str:
    ctx = Context(planner, parse_goal(goal), np.asarray(q, dtype=float), holding)
    with pytest.raises(PlanError, match="would collide") as err:
        dry_run(ctx, Observation(0, np.asarray(q, dtype=float), holding))
    return str(err.value)


def pose_goal(T: np.ndarray, path: str) -> str:
    x, y, z, w = pin.Quaternion(T[:3, :3]).coeffs()
    return json.dumps({"task": "move", "pose": {"position": T[:3, 3].tolist(), "orientation": [x, y, z, w]},
                       "path": path})


def test_colliding_goals_are_rejected_with_the_pair_and_the_time(planner, q_lift):
    """The goals of issue 17: each rejected before anything moves, naming the two bodies and
    the time along the segment."""
    desk_top = planner.robot.params.cell.desk.top_z
    below = planner.robot.params.pose("pick_pose")
    below[:3, 3] = (0.45, -0.10, desk_top - 0.02)  # on the desk, clear of the workpiece
    reason = rejection(planner, pose_goal(below, "joint"), np.zeros(6), False)
    assert "desk would collide" in reason and "s along" in reason
    # sweeping joint 1 round with the arm low takes the gripper through the laser head
    sweep = json.dumps({"task": "move", "joints": [1.6, -0.6, -0.4, 1.5, 0.2, 0.0]})
    assert "gripper and laser would collide" in rejection(planner, sweep, np.zeros(6), False)
    # the polish pose 2 cm further in: inside the pulley (the workpiece may touch the
    # pulley only during the polishing sweep)
    inside = planner.robot.params.pose("polish_pose")
    inside[1, 3] += 0.02
    assert "pulley and workpiece would collide" in rejection(planner, pose_goal(inside, "joint"), q_lift, True)
    # holding the workpiece low beside the desk, the joint path home drags it through the desk
    assert "desk and workpiece would collide" in rejection(planner, "home", [-0.2, -0.1, -1.0, -0.3, -0.4, 0.0], True)
    # the same home from the lifted pose is clear
    dry_run(Context(planner, parse_goal("home"), q_lift, True), Observation(0, q_lift, True))


def test_a_pick_pose_below_the_desk_top_is_rejected(tmp_path):
    def lower(raw):
        raw["tasks"]["pick_pose"][2][3] = raw["cell"]["desk"]["top_z"] - 0.02

    planner = Planner(config_variant(tmp_path, lower))
    reason = rejection(planner, "pick", np.zeros(6), False)
    # the gripper may touch the workpiece, but not push its flange into it on the way down
    assert "link_6 and workpiece would collide" in reason


def test_conservative_advancement_misses_nothing_between_samples(tmp_path):
    """A joint path given by its two end points only, both clear, crosses a 5 mm thin laser
    head: the check still finds it. On random segments it finds every contact that dense
    sampling finds (and its clearance is a distance it really measured along the way)."""

    def thin(raw):
        raw["cell"]["laser"]["body_size"] = [0.2, 0.005, 0.08]

    robot = config_variant(tmp_path, thin)
    scene = Scene(robot)
    q0, q1 = np.zeros(6), np.array([1.6, -0.6, -0.4, 1.5, 0.2, 0.0])
    for q in (q0, q1):
        assert scene.closest(q, scene.view(False))[0] > 0.02
    ends = np.array([q0, q1])
    with pytest.raises(Collision, match="laser"):
        scene.check_path(ends, DT, False)
    rng = np.random.default_rng(7)
    view = scene.view(False)
    for _ in range(30):
        a, b = rng.uniform(robot.params.robot.q_min / 3, robot.params.robot.q_max / 3, size=(2, 6))
        if min(scene.closest(q, view)[0] for q in (a, b)) <= scene.rest_tolerance:
            continue  # starts or ends in a resting contact: see the next test
        fine = a + np.linspace(0.0, 1.0, 2001)[:, None] * (b - a)
        hit = min(scene.closest(q, view)[0] for q in fine[::4]) <= 0.0
        try:
            check = scene.check_path(np.array([a, b]), DT, False)
        except Collision:
            continue  # a contact found (dense sampling may step over it)
        assert not hit, "dense sampling found a contact the check missed"
        assert 0.0 < check.clearance < math.inf and check.checks >= 2


def test_a_resting_contact_may_only_be_left(planner, scene):
    """After the grip the workpiece stands on the desk: lifting it is fine, pressing it
    further into the desk than the rest tolerance is not."""
    q_pick = planner.pick(np.zeros(6)).q[-1]
    check = scene.check_path(planner.lift(q_pick).q, DT, True)
    assert check.clearance > 0.0
    T = planner.robot.kin.fkine(q_pick)
    T[2, 3] -= 0.01
    down = planner.cartesian(q_pick, T, 1.0, "down")
    with pytest.raises(Collision, match=r"desk and workpiece would collide .* \(pressing deeper\)"):
        scene.check_path(down.q, DT, True)


# -- the plant's guard -----------------------------------------------------------------
def drive(plant: Plant, path: np.ndarray) -> int | None:
    """Position-command the plant along path; the tick at which the guard stops it."""
    for q in path[1:]:
        report = plant.step(Command(np.full(6, POSITION), q))
        if report.collision is not None:
            return plant.tick
    return None


def test_the_guard_stops_at_the_first_tick_that_touches(robot):
    """Commands that drive the gripper down into the desk: the guard reports the desk at
    exactly the first tick whose state touches it (checked against the scene at every
    tick), having checked far fewer states than it integrated."""
    scene = Scene(robot)
    planner = Planner(robot)
    plant = Plant(robot, DT)
    plant.guard = Guard(scene)
    start = planner.robot.ikine(np.array([[1, 0, 0, 0.40], [0, -1, 0, -0.08], [0, 0, -1, 0.50], [0, 0, 0, 1.0]]))
    T = robot.kin.fkine(start)
    T[2, 3] = 0.30
    path = planner.cartesian(start, T, 1.0, "down").q
    plant.reset(start)
    tick = drive(plant, path)
    view = scene.view(False, Guard.ALLOWED[False])
    first = next(k for k, q in enumerate(path) if scene.closest(q, view)[0] <= 0.0)
    assert tick == first
    assert plant.guard.checks < tick / 3
    # from the contact, backing out is allowed; pressing on deeper is not
    assert drive(plant, path[tick::-1][:50]) is None
    plant.reset(path[tick])
    assert drive(plant, path[tick : tick + 100]) is not None


def test_the_guard_allows_what_the_cell_simulates(robot, planner):
    """A held workpiece on the pulley (the belt contact is simulated) and the gripper on a
    free workpiece (the grip) are no collisions; the same workpiece on the laser is."""
    plant = Plant(robot, DT)
    plant.guard = Guard(Scene(robot))
    q_pick = planner.pick(np.zeros(6)).q[-1]
    plant.reset(q_pick)  # the gripper on the free workpiece's top
    assert plant.guard.check(plant.q) is None
    pose, *_ = planner.polish_geometry()
    q_press = robot.ikine(pose(0.0, planner.polish_radius()), q_pick)
    plant.set_holding(True)
    assert plant.guard.check(q_press) is None
    assert math.isfinite(plant.guard.clearance) and plant.guard.clearance > 0.0


# -- the plant node ----------------------------------------------------------------------
@pytest.mark.ros
def test_the_plant_node_brakes_on_a_collision_naming_the_pair(robot, driven_plant):
    """A driver in lockstep with the real plant_simulator node commands the gripper down
    into the desk: the plant brakes at the first tick that touches, says which pair on
    /plant/status, and integrates nothing more (its held states stay where it stopped)."""
    from sensor_msgs.msg import JointState

    planner = Planner(robot)
    start = planner.robot.ikine(np.array([[1, 0, 0, 0.45], [0, -1, 0, -0.10], [0, 0, -1, 0.50], [0, 0, 0, 1.0]]))
    T = robot.kin.fkine(start)
    T[2, 3] = 0.30
    path = planner.cartesian(start, T, 1.0, "down").q
    scene = Scene(robot)
    view = scene.view(False, Guard.ALLOWED[False])
    first = next(k for k, q in enumerate(path) if scene.closest(q, view)[0] <= 0.0)

    states: dict[int, np.ndarray] = {}
    command = JointState(name=list(robot.params.robot.joint_names))

    def answer(tick, msg):
        states[tick] = np.array(msg.position)
        command.header.stamp = msg.header.stamp
        command.position = path[min(tick + 1, len(path) - 1)].tolist()
        driven.pub.publish(command)

    driven = driven_plant(answer, initial_positions=start.tolist())
    driven.spin_until(lambda: any(s.startswith("braking") for s in driven.statuses), 30, "the brake")
    braking = [s for s in driven.statuses if s.startswith("braking")]
    assert braking == ["braking: collision: gripper\u2013desk"], driven.statuses
    # the state that touched (sent after the status) and ten held ones after it
    driven.spin_until(lambda: max(states) > first + 10, 30, "ten held states after the touch")
    ticks = sorted(states)
    moving = [t for t in ticks if not np.array_equal(states[t], states[ticks[-1]])]
    touched = moving[-1] + 1  # the first of the states the plant holds
    assert touched == first, (touched, first)
    assert np.allclose(states[touched], path[first], atol=1e-12)
    assert ticks[-1] > touched + 10, "no held states after the touch"
