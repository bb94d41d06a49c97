# payload_estimator's parameters in the cell (ros2 run irb1200_control payload_estimator --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
payload_estimator:
  ros__parameters:
    batch_period: 0.01
    load_decimate: 10
    load_row_window: 401
    load_window: 101
    lowpass_tau: 0.01
    model: mass
    samples: 0
    smoother: savgol
    use_sim_time: true
    window: 201
