# plant_simulator's parameters in the cell (ros2 run irb1200_control plant_simulator --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
plant_simulator:
  ros__parameters:
    belt_friction: 0.3
    clock_period: 10
    collision_check: true
    command_timeout: 0.5
    gripper_reach: 0.002
    initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    start_grace: 0.3
    substeps: 1
    use_sim_time: false
