# The IRB 1200 work cell as `irb1200 up` starts it: ros2 launch irb1200_bringup cell.launch.yaml [ARG:=VALUE ...]
# (ros2 launch irb1200_bringup cell.launch.yaml --show-args lists them). Written by `irb1200 launch-files`
# from the node registry (irb1200_bringup/registry.py); tests/test_launch_files.py fails when they differ.
launch:
- arg:
    name: config_dir
    default: $(find-pkg-share irb1200_bringup)/config
    description: directory of the nodes' parameter files, <node>.yaml (copy the package's to change them)
- arg:
    name: load
    default: workpiece
    description: 'the workpiece the plant carries: the config''s cylinder or one of its payload.example_loads (payload_mass,
      payload_com, payload_inertia change it further)'
    choice:
    - value: workpiece
    - value: off_axis
    - value: heavy
    - value: products
- let:
    name: load_payload_mass
    value: '2.0'
- let:
    name: load_payload_mass
    value: '1.5'
    if: $(equals $(var load) off_axis)
- let:
    name: load_payload_mass
    value: '5.0'
    if: $(equals $(var load) heavy)
- let:
    name: load_payload_mass
    value: '3.0'
    if: $(equals $(var load) products)
- let:
    name: load_payload_com
    value: '[0.0, 0.0, 0.06]'
- let:
    name: load_payload_com
    value: '[0.025, 0.0, 0.05]'
    if: $(equals $(var load) off_axis)
- let:
    name: load_payload_com
    value: '[0.0, 0.01, 0.08]'
    if: $(equals $(var load) heavy)
- let:
    name: load_payload_com
    value: '[0.01, -0.01, 0.07]'
    if: $(equals $(var load) products)
- let:
    name: load_payload_inertia
    value: '[0.00285, 0.00285, 0.0009, 0.0, 0.0, 0.0]'
- let:
    name: load_payload_inertia
    value: '[0.004, 0.003, 0.002, 0.0, 0.0, 0.0]'
    if: $(equals $(var load) off_axis)
- let:
    name: load_payload_inertia
    value: '[0.02, 0.02, 0.008, 0.0, 0.0, 0.0]'
    if: $(equals $(var load) heavy)
- let:
    name: load_payload_inertia
    value: '[0.01, 0.008, 0.005, 0.002, 0.001, -0.0015]'
    if: $(equals $(var load) products)
- arg:
    name: payload_mass
    default: $(var load_payload_mass)
    description: true workpiece mass on the plant, kg
- arg:
    name: payload_com
    default: $(var load_payload_com)
    description: 'true workpiece COM in tool0, m: [X, Y, Z]'
- arg:
    name: payload_inertia
    default: $(var load_payload_inertia)
    description: 'true workpiece inertia about its COM, tool0 axes, kg m^2: [IXX, IYY, IZZ, IXY, IXZ, IYZ] (not scaled with
      payload_mass, as irb1200 up scales the cylinder''s)'
- arg:
    name: controller
    default: torque
    description: the control law of goals that name none
    choice:
    - value: angle
    - value: rate
    - value: torque
- arg:
    name: real_time_factor
    default: '1.0'
    description: sim seconds per wall second; 0.0 = as fast as possible
- arg:
    name: parts
    default: '1'
    description: parts in the input tray at start (its first slots; a cycle goal takes them)
- arg:
    name: part_masses
    default: '[0.0]'
    description: 'true masses of the first parts, kg (0: the workpiece''s): [M1, M2, ...]'
- arg:
    name: record
    default: 'false'
    description: record everything to a bag (the bag_recorder node)
    choice:
    - value: 'true'
    - value: 'false'
- arg:
    name: bag
    default: ''
    description: 'bag directory to write (must not exist); empty: rosbag2_<date>-<time> here'
- arg:
    name: foxglove
    default: 'false'
    description: serve the graph to Foxglove (the foxglove_server node)
    choice:
    - value: 'true'
    - value: 'false'
- arg:
    name: foxglove_port
    default: '8765'
    description: the Foxglove server's port on 127.0.0.1
- let:
    name: start_gate
    value: '[/joint_states=3, /ft_sensor/wrench=1, /plant/status=3, /encoder/joint_states=2, /joint_commands=2, /payload/status=1,
      /payload/inertia=1, /joint_controller/joint_trajectory=2, /gripper/command=1, /task_status=1]'
- let:
    name: start_gate
    value: '[/clock=1, /joint_states=4, /ft_sensor/wrench=2, /plant/status=4, /encoder/joint_states=3, /joint_commands=3,
      /joint_controller/reference=1, /payload/mass=1, /payload/estimate=1, /payload/status=2, /payload/inertia=2, /joint_controller/joint_trajectory=3,
      /gripper/command=2, /task_status=2, /robot_description=1, /tf_static=1, /tf=1, /cell/markers=1]'
    if: $(var record)
- let:
    name: start_gate
    value: '[/clock=1, /joint_states=4, /ft_sensor/wrench=2, /plant/status=4, /encoder/joint_states=3, /joint_commands=3,
      /joint_controller/reference=1, /payload/mass=1, /payload/estimate=1, /payload/status=2, /payload/inertia=2, /joint_controller/joint_trajectory=3,
      /gripper/command=2, /task_status=2, /robot_description=1, /tf_static=1, /tf=1, /cell/markers=1]'
    if: $(var foxglove)
- let:
    name: start_gate
    value: '[/clock=2, /joint_states=5, /ft_sensor/wrench=3, /plant/status=5, /encoder/joint_states=4, /joint_commands=4,
      /joint_controller/reference=2, /payload/mass=2, /payload/estimate=2, /payload/status=3, /payload/inertia=3, /joint_controller/joint_trajectory=4,
      /gripper/command=3, /task_status=3, /robot_description=2, /tf_static=2, /tf=2, /cell/markers=2]'
    if: $(and $(var record) $(var foxglove))
- node:
    pkg: irb1200_control
    exec: plant_simulator
    param:
    - from: $(var config_dir)/plant_simulator.yaml
    - name: payload_mass
      value: $(var payload_mass)
    - name: payload_com
      value: $(var payload_com)
    - name: payload_inertia
      value: $(var payload_inertia)
    - name: real_time_factor
      value: $(var real_time_factor)
    - name: parts
      value: $(var parts)
    - name: part_masses
      value: $(var part_masses)
    - name: wait_for_subscribers
      value: $(var start_gate)
- node:
    pkg: irb1200_control
    exec: encoder_quantizer
    param:
    - from: $(var config_dir)/encoder_quantizer.yaml
- node:
    pkg: irb1200_control
    exec: joint_controller
    param:
    - from: $(var config_dir)/joint_controller.yaml
- node:
    pkg: irb1200_control
    exec: payload_estimator
    param:
    - from: $(var config_dir)/payload_estimator.yaml
- node:
    pkg: irb1200_tasks
    exec: task_sequencer
    param:
    - from: $(var config_dir)/task_sequencer.yaml
    - name: default_controller
      value: $(var controller)
- node:
    pkg: irb1200_control
    exec: state_publisher
    param:
    - from: $(var config_dir)/state_publisher.yaml
- node:
    pkg: irb1200_control
    exec: cell_markers
    param:
    - from: $(var config_dir)/cell_markers.yaml
- node:
    pkg: irb1200_bag
    exec: bag_recorder
    param:
    - from: $(var config_dir)/bag_recorder.yaml
    - name: output
      value: $(var bag)
    if: $(var record)
- node:
    pkg: irb1200_foxglove
    exec: foxglove_server
    param:
    - from: $(var config_dir)/foxglove_server.yaml
    - name: port
      value: $(var foxglove_port)
    if: $(var foxglove)
