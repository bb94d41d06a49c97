# task_sequencer's parameters in the cell (ros2 run irb1200_tasks task_sequencer --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
task_sequencer:
  ros__parameters:
    batch_period: 0.01
    controller_node: joint_controller
    stall_timeout: 5.0
    use_sim_time: true
