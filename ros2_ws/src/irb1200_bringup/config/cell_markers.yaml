# cell_markers's parameters in the cell (ros2 run irb1200_control cell_markers --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
cell_markers:
  ros__parameters:
    beam_length: 0.08
    use_sim_time: false
