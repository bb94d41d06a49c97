# encoder_quantizer's parameters in the cell (ros2 run irb1200_control encoder_quantizer --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
encoder_quantizer:
  ros__parameters:
    resolution_deg: 0.1
    use_sim_time: false
