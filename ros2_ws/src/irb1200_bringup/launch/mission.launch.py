"""ros2 launch irb1200_bringup mission.launch.py [controller:=torque] [payload_model:=estimate] [ARG:=VALUE ...]:
the cell as cell.launch.yaml starts it (its arguments too), and the mission's goal, the one
`irb1200 mission` sends (mission.goal_text), sent by `irb1200 goal` once the task sequencer
listens. The launch ends when the goal does; the goal's statuses are printed as they come.
"""

from argparse import Namespace

from irb1200_bringup.cell import CONTROLLERS
from irb1200_bringup.mission import goal_text
from irb1200_tasks.goals import DEFAULT_CONTROLLER
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    IncludeLaunchDescription,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.launch_description_sources import AnyLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import ExecutableInPackage, FindPackageShare


def send_goal(context):
    args = Namespace(controller=LaunchConfiguration("controller").perform(context),
                     payload_model=LaunchConfiguration("payload_model").perform(context))
    sender = ExecuteProcess(cmd=[ExecutableInPackage("irb1200", "irb1200_bringup"), "goal", goal_text(args)],
                            name="mission_goal", output="screen")
    ended = OnProcessExit(target_action=sender, on_exit=[EmitEvent(event=Shutdown(reason="the mission's goal ended"))])
    return [sender, RegisterEventHandler(ended)]


def generate_launch_description():
    cell = PathJoinSubstitution([FindPackageShare("irb1200_bringup"), "launch", "cell.launch.yaml"])
    return LaunchDescription([
        # before the cell's own declaration (which keeps a value already set): the goal names it too
        DeclareLaunchArgument("controller", default_value=DEFAULT_CONTROLLER, choices=list(CONTROLLERS),
                              description="the mission's control law"),
        DeclareLaunchArgument("payload_model", default_value="estimate",
                              description="what the controller's model carries: estimate, none, or a mass in kg"),
        # before the cell's own declaration, which keeps a value already set: a mission runs as fast as it can
        DeclareLaunchArgument("real_time_factor", default_value="0.0",
                              description="sim seconds per wall second; 0.0 = as fast as possible"),
        IncludeLaunchDescription(AnyLaunchDescriptionSource(cell)),
        OpaqueFunction(function=send_goal),
    ])
