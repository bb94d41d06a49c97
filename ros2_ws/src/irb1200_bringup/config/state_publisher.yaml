# state_publisher's parameters in the cell (ros2 run irb1200_control state_publisher --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
state_publisher:
  ros__parameters:
    batch_period: 0.02
    publish_frequency: 50.0
    robot_description: ''
    use_sim_time: true
