# foxglove_server's parameters in the cell (ros2 run irb1200_foxglove foxglove_server --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
foxglove_server:
  ros__parameters:
    address: 127.0.0.1
    client_topics: [/task_goal]
    parameter_nodes: [joint_controller, plant_simulator]
    stream_rate: 50.0
    use_sim_time: true
