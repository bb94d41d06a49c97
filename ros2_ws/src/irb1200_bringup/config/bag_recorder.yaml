# bag_recorder's parameters in the cell (ros2 run irb1200_bag bag_recorder --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
bag_recorder:
  ros__parameters:
    compression: zstd
    use_sim_time: true
