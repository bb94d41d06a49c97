# ABB IRB 1200-5/0.9 and its work cell: every number the project uses (SI units, rad).
# docs/design.md §2-§3 is the reference; the URDF and the Pinocchio model are generated from here.
robot:
  name: irb1200
  joint_names: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
  # Standard DH: g_i = Rot_z(theta_i + offset_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)
  dh:
    alpha: [1.5707963267948966, 0.0, 1.5707963267948966, -1.5707963267948966, 1.5707963267948966, 0.0]
    a: [0.0, 0.448, 0.042, 0.0, 0.0, 0.0]
    d: [0.399, 0.0, 0.0, 0.451, 0.0, 0.083]
    offset: [0.0, 1.5707963267948966, 0.0, 0.0, 0.0, 0.0]
  # Body i moves with joint i and is rigidly attached to DH frame i.
  mass: [16.0, 15.0, 4.0, 16.0, 3.0, 0.0]
  # Centre of mass of body i in DH frame i: the midpoint of the DH segment
  # (r_i = 0.5*(-a, -d sin(alpha), -d cos(alpha))); body 5's housing runs along z_5.
  com:
    - [0.0, -0.1995, 0.0]
    - [-0.224, 0.0, 0.0]
    - [-0.021, 0.0, 0.0]
    - [0.0, 0.2255, 0.0]
    - [0.0, 0.0, 0.0415]
    - [0.0, 0.0, 0.0]
  # Rotational inertia about the COM, axes of DH frame i (diagonal). Bodies 4-6: not modelled.
  inertia_diag:
    - [0.2122, 0.2122, 0.1764]
    - [0.2508, 0.0750, 0.1254]
    - [0.0006, 0.0050, 0.0006]
    - [0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0]
  armature: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]   # reflected rotor inertia, kg m^2
  # ABB working range of theta_i, deg (converted to rad on load)
  position_limits_deg: [[-170, 170], [-100, 130], [-200, 70], [-270, 270], [-130, 130], [-400, 400]]
  # Max joint speeds, deg/s (converted to rad/s on load)
  velocity_limits_deg_s: [288, 240, 300, 400, 405, 600]
  # Max joint accelerations, deg/s^2 (converted to rad/s^2 on load). ABB does not publish them:
  # assumed, each axis reaching its top speed in about 0.24 s, as small arms of this class do
  acceleration_limits_deg_s2: [1200, 1000, 1200, 1800, 1800, 2400]
  # Torque saturation of the simulated drives, N m
  effort_limit: [600.0, 600.0, 300.0, 100.0, 100.0, 100.0]
  gravity: [0.0, 0.0, -9.81]
  # Collision (and visual) geometry: simple primitives sized to the IRB 1200-5/0.9's drawings
  # (base footprint ~0.21 m, upper arm 0.448 m, forearm 0.451 m, wrist to flange 0.083 m).
  # Each body's primitives are in DH frame i like its COM (base_link: the world frame);
  # a cylinder runs from one point to another, a box has a centre and a size. The URDF's
  # <collision> elements and the collision scene are both generated from this list.
  geometry:
    base_link:
      - {name: base, cylinder: {radius: 0.11, from: [0.0, 0.0, 0.0], to: [0.0, 0.0, 0.2]}}
    link_1:
      - {name: link_1, cylinder: {radius: 0.09, from: [0.0, -0.199, 0.0], to: [0.0, 0.0, 0.0]}}
      - {name: link_1, cylinder: {radius: 0.085, from: [0.0, 0.0, -0.09], to: [0.0, 0.0, 0.09]}}
    link_2:
      - {name: link_2, cylinder: {radius: 0.06, from: [-0.448, 0.0, 0.0], to: [0.0, 0.0, 0.0]}}
      - {name: link_2, cylinder: {radius: 0.06, from: [0.0, 0.0, -0.07], to: [0.0, 0.0, 0.07]}}
    link_3:
      - {name: link_3, cylinder: {radius: 0.065, from: [0.0, 0.0, -0.1], to: [0.0, 0.0, 0.15]}}
    link_4:
      - {name: link_4, cylinder: {radius: 0.05, from: [0.0, 0.301, 0.0], to: [0.0, 0.07, 0.0]}}
    link_5:
      - {name: link_5, cylinder: {radius: 0.04, from: [0.0, -0.045, 0.0], to: [0.0, 0.045, 0.0]}}
      - {name: link_5, cylinder: {radius: 0.04, from: [0.0, 0.0, 0.0], to: [0.0, 0.0, 0.06]}}
    link_6:
      - {name: link_6, cylinder: {radius: 0.032, from: [0.0, 0.0, -0.023], to: [0.0, 0.0, -0.015]}}
      - {name: gripper, cylinder: {radius: 0.04, from: [0.0, 0.0, -0.015], to: [0.0, 0.0, 0.0]}}
  # Visual colours (RGBA) of the URDF's <visual> elements, by primitive name (default: arm)
  colours:
    arm: [0.93, 0.93, 0.91, 1.0]       # ABB's graphite white
    base: [0.30, 0.30, 0.32, 1.0]
    gripper: [0.15, 0.15, 0.15, 1.0]

payload:
  # The workpiece: a solid cylinder gripped with its axis on tool z.
  shape: cylinder
  height: 0.12
  diameter: 0.06
  mass: 2.0          # the simulator's true value; the estimator is never told it
  com_in_tool: [0.0, 0.0, 0.06]
  # Other loads the identification is tested on (irb1200 mission --payload-mass/--payload-com/
  # --payload-inertia): mass kg, COM in tool0 m, inertia about the COM (ixx iyy izz ixy ixz iyz) kg m^2
  example_loads:
    off_axis: {mass: 1.5, com: [0.025, 0.0, 0.05], inertia: [0.004, 0.003, 0.002, 0.0, 0.0, 0.0]}
    heavy: {mass: 5.0, com: [0.0, 0.01, 0.08], inertia: [0.02, 0.02, 0.008, 0.0, 0.0, 0.0]}
    products: {mass: 3.0, com: [0.01, -0.01, 0.07], inertia: [0.010, 0.008, 0.005, 0.002, 0.001, -0.0015]}

cell:
  desk:
    top_z: 0.35
    size: [0.25, 0.485]       # x, y extent of the desk top; for collisions a solid block from the floor up
    centre_xy: [0.425, -0.2075]   # the wrist passes over its +y edge at the low end of the polishing sweep
  # Slots on the desk top (x, y of a part's base centre, m): parts stand upright in them, the
  # gripper (0.04 m radius) clears a neighbour 0.08 m away. A one-part mission's workpiece
  # stands in the first input slot.
  trays:
    input: [[0.45, 0.0], [0.45, -0.08], [0.45, -0.16], [0.45, -0.24], [0.45, -0.32]]
    output: [[0.36, -0.08], [0.36, -0.16], [0.36, -0.24], [0.36, -0.32], [0.36, -0.40]]   # off the polishing approach's path
    reject: [0.45, -0.40]
    parts: 1                # parts in the input tray at start (its first slots)
  laser:
    position: [0.400, 0.400, 0.600]
    direction: [-1.0, 0.0, 0.0]
    body_size: [0.20, 0.08, 0.08]   # the laser head: a box behind the aperture, against the beam (along, across, across)
  pulley:
    centre: [0.650, 0.200, 0.450]
    axis: [1.0, 0.0, 0.0]
    radius: 0.10
    width: 0.10
    contact_stiffness: 5000.0   # N/m
    contact_damping: 50.0       # N s/m
    friction: 0.3
    belt_length: 0.35         # m: the belt leaves the pulley along belt_direction (a box as wide and high as the pulley)
    belt_direction: [0.0, 1.0, 0.0]
  colours:                    # RGBA of the cell's markers
    desk: [0.55, 0.42, 0.30, 1.0]
    pulley: [0.20, 0.20, 0.22, 1.0]
    belt: [0.45, 0.30, 0.15, 1.0]
    laser: [0.25, 0.35, 0.55, 1.0]
    beam: [1.0, 0.1, 0.1, 0.8]
    workpiece: [0.62, 0.38, 0.22, 1.0]   # rusty steel
    tray: [0.25, 0.45, 0.30, 0.6]        # the input and output trays' slots, marked on the desk top
    reject: [0.75, 0.15, 0.10, 0.6]      # the reject slot
  # Collision checks: a contact the task does not plan is a collision (clearance <= 0).
  collision:
    rest_tolerance: 0.005     # m: a contact a state starts in (the workpiece just gripped on the desk) rests within this,
                              # pressing no deeper than this beyond it (an arm sags ~2 mm under a 5 kg load it does not model yet)
    path_tolerance: 0.0001    # m: conservative advancement along a path stops this close to an obstacle

tasks:
  # Tool (DH frame 6) target poses in the world, 4x4 rows.
  pick_pose:
    - [1.0, 0.0, 0.0, 0.45]
    - [0.0, -1.0, 0.0, 0.0]
    - [0.0, 0.0, -1.0, 0.47]
  laser_pose:
    - [0.0, 1.0, 0.0, 0.32]
    - [0.0, 0.0, 1.0, 0.40]
    - [1.0, 0.0, 0.0, 0.60]
  polish_pose:
    - [0.0, 0.0, 1.0, 0.59]
    - [0.0, -1.0, 0.0, 0.07]
    - [1.0, 0.0, 0.0, 0.45]
  laser_stroke: 0.12        # m, along tool -z
  laser_standoff: 0.10      # m: the laser approach comes in along the beam from this far out
  polish:
    force: 5.0              # N along the contact normal
    arc_deg: 45.0           # sweep ±45° around the pulley axis
    standoff: 0.003         # m short of contact before the approach
    side_entry: 0.15        # m: come in along the pulley axis from this far aside (clear of the pulley)
    approach_time: 1.0      # s: approach at the controller's speed, touch, ramp the force up
    sweep_durations: [1.0, 2.0, 1.0]   # s: 0 -> -arc -> +arc -> 0
    tail_time: 0.4          # s at the end of the sweep: the force ramps down
    release_time: 0.2       # s: the tail's last part, the reference leaves the belt along the normal to the standoff
    retract: 0.01           # m away from the pulley afterwards, along the contact normal
    exit_rise: 0.10         # m: then out along the pulley axis by side_entry, rising this much
  pick_lift: {height: 0.05, duration: 0.5}   # m, s: straight up off the desk after the grip
  segment_duration: 1.0     # s, default duration of one motion segment
  settle_time: 0.1          # s, hold at a segment's end before checking the pose
  abort_stop_time: 0.008    # s: an abort's reference is at rest this long after the abort was issued, then holds settle_time
  grip_tolerance: {position: 0.001, angle_deg: 0.5}   # tool vs g_pick before closing
  rate_gain: {pick: 60.0, identify_load: 60.0, laser: 100.0, polish: 60.0, home: 60.0}   # joint rate law k per task (the report's; identify_load: its approach)
  excitation:               # payload identification motion: [joint, amplitude rad, half-periods]
    duration: 3.0
    joints: [[2, 0.25, 1], [3, 0.30, 2], [5, 0.60, 3]]   # the workpiece rises off the desk
  identification:           # full load identification (identify_load): all six joints torque-driven
    pose_deg: [-52.0, 6.0, -6.0, 0.0, 34.0, 0.0]   # joint angles, clear of the cell
    approach_time: 1.0      # s from the end of the mass excitation to the pose
    duration: 2.0           # s of excitation in each joint-6 configuration
    turn: {angle_deg: 90.0, duration: 0.5}   # joint 6 between the two configurations
    amplitudes: [0.2, 0.15, 0.2, 0.5, 0.6, 0.8]   # rad: each of a joint's two sin^3 terms at most this
    harmonics: [3, 3, 3, 5, 5, 5]   # half-periods per configuration: each term's count drawn from 1..this
    candidates: 10          # seeded random trajectories; the best condition number wins
    seed: 0
  speed_margin: 0.95        # planned joint speeds stay below this share of the limits
  rate: 1000.0              # Hz, control and simulation rate
  cycle:                    # a batch of parts through the cell (the cycle task)
    place_drop: 0.001       # m: a part is let go this far above the desk top and settles onto it
    clear_height: 0.20      # m: parts come to and leave a slot along this vertical, clear of their neighbours
    mass_tolerance: 0.05    # kg: a later part whose estimated mass differs more from the first's goes to the reject slot
  time_optimal:             # time-optimal time parameterization (TOPP-RA) of free-space segments
    torque_margin: 0.8      # planned joint torques (inverse dynamics, load included) stay below this share of effort_limit
    speed_scale: 1.0        # default speed override: scales the velocity and acceleration limits (0 < s <= 1)
    grid_points: 200        # TOPP-RA's stations along a segment (constraints hold at each; the samples are checked)
