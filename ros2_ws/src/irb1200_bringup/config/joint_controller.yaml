# joint_controller's parameters in the cell (ros2 run irb1200_control joint_controller --ros-args --params-file THIS),
# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. What each does: docs/interfaces.md.
joint_controller:
  ros__parameters:
    approach_speed: 0.005
    contact_threshold: 0.2
    estimator_bandwidth: 150.0
    force_ki: 30.0
    force_kp: 2.0
    force_ramp: 0.2
    force_reference: 5.0
    kd: 100.0
    kp: 2500.0
    law: angle
    normal_damping: 40.0
    payload_com: [0.0, 0.0, 0.06]
    payload_inertia: [0.00285, 0.00285, 0.0009, 0.0, 0.0, 0.0]
    payload_mass: 0.0
    rate_feedforward: false
    rate_gain: 60.0
    reference_period: 20
    segment_gains: '{}'
    torque_joints: 3
    use_sim_time: true
    velocity_estimator: observer
