# The robot cell: parameters of the grasp_planner node (--params-file config/robot.yaml, as
# launch/moransac.launch.py passes it) and the file moransac_core.robot.load_robot_config
# reads for the core tools and scripts/ur5_hardware_check.py. The values equal the defaults
# of moransac_core.robot.RobotSetup (test_robot_config.py and test_config_mirrors.py hold
# them equal). Poses are UR pose vectors [x, y, z, rx, ry, rz] of the TCP in the robot base
# frame: metres and a rotation vector in radians; [pi, 0, 0] points the tool straight down.
# See docs/UR5_LIVE.md.
/**:
  ros__parameters:
    dry_run: true                 # false, on purpose, to let the arm move and outputs switch
    robot:
      backend: sim                  # sim | ur_rtde
      ip: 192.168.1.10              # the controller
      connect_timeout_s: 5.0        # bound on each ur_rtde constructor
      connect_retries: 2
      retry_delay_s: 0.5
      io_timeout_s: 1.0             # bound on reads, outputs and stops
      move_timeout_margin_s: 5.0    # a move may take its estimated duration plus this
      min_speed_scaling: 0.05       # ... stretched by the slider down to this scaling, then stopped
      rtde_frequency_hz: 125.0      # 125 on a CB3 UR5; up to 500 on e-Series
      use_external_control_urcap: false   # true: a program with the ExternalControl node plays
      ur_cap_port: 50002
      suction_output: standard      # standard (DO 0-7) | tool (tool DO 0-1): the ejector
      suction_output_index: 0
      suction_active_high: true
      blow_off_output_index: -1     # a blow-off valve on the ejector's bank, pulsed after suction off; -1: none
      vacuum_input: digital         # digital (input bits 0-7 std, 8-15 conf, 16-17 tool) | analog
      vacuum_input_index: 0
      vacuum_active_high: true      # analog: vacuum when the reading >= threshold
      vacuum_threshold: 5.0         # analog only, V or mA
      stop_accel_m_s2: 4.0
      cell_check: verify            # verify: refuse to connect unless the controller's TCP and payload
                                    # match these | set: send them at connect | off: trust the pendant
      tcp_offset: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]   # the cup's tip in the flange frame: MEASURE YOURS
      tcp_tolerance_m: 0.001
      payload_kg: 0.5               # cup, holder, camera and hoses
      payload_cog_m: [0.0, 0.0, 0.05]
      payload_tolerance_kg: 0.05
      object_mass_kg: 0.0           # the heaviest object picked: added to the payload while held (0: off)
      watchdog_hz: 1.0              # the control script stops the arm if not kicked this often (0: off)
      isolate_driver: true          # ur_rtde in a worker process: a stalled or crashing driver
                                    # cannot freeze or kill the node
    safety:                         # base frame
      workspace_min_m: [0.25, -0.4, 0.0]
      workspace_max_m: [0.65, 0.4, 0.4]
      table_z_m: 0.0                # the table top (the base stands on it)
      min_height_above_table_m: 0.005
      max_speed_m_s: 0.25
      max_accel_m_s2: 1.2
      max_tool_tilt_deg: 45.0       # from straight down
      cup_radius_m: 0.015           # the suction cup's rim about the TCP, kept above the floor
      tool_body_points_m:           # TCP frame, x, y, z each, kept above the floor; each 8 in turn
                                    # are a box's corners, one shape of the path check
        [-0.045, -0.0875, -0.1125,   # the D435: its 8 corners
         -0.045, -0.0875, -0.0875,
         -0.045, -0.0625, -0.1125,
         -0.045, -0.0625, -0.0875,
         0.045, -0.0875, -0.1125,
         0.045, -0.0875, -0.0875,
         0.045, -0.0625, -0.1125,
         0.045, -0.0625, -0.0875,
         -0.02, -0.02, -0.045,   # the cup holder: its 8 corners
         -0.02, -0.02, -0.025,
         -0.02, 0.02, -0.045,
         -0.02, 0.02, -0.025,
         0.02, -0.02, -0.045,
         0.02, -0.02, -0.025,
         0.02, 0.02, -0.045,
         0.02, 0.02, -0.025]
      path_clearance_m: 0.01        # no point of the cloud this close to the tool along a pick's moves
      arm: ur5                      # the arm whose reach every pose is checked against (IK); none: no check
    pick:
      observe_pose: [0.4, 0.0, 0.35, 3.141592653589793, 0.0, 0.0]
      place_pose: [0.3, -0.32, 0.2, 3.141592653589793, 0.0, 0.0]
      pre_grasp_offset_m: 0.1       # back from the target along the approach
      push_depth_m: 0.005           # past the surface, compressing the cup
      lift_height_m: 0.1            # straight up after vacuum
      move_speed_m_s: 0.2
      approach_speed_m_s: 0.03
      lift_speed_m_s: 0.1
      accel_m_s2: 0.5
      vacuum_timeout_s: 1.5
      vacuum_poll_s: 0.02
      release_s: 0.3
      release_retries: 2            # reconnects tried to switch suction off after a lost link
      max_capture_drift_m: 0.01     # the TCP may not move further than this since the capture
      retreat_on_vacuum_failure: true
      contact: vacuum               # vacuum: suction on at pre-grasp, the seal stops the approach |
                                    # force: a TCP force change stops it | position: push_depth_m past
      contact_overtravel_m: 0.015   # vacuum/force: at most this far past the estimated surface
      contact_force_n: 15.0         # force: the change that means contact (CB3: estimated, noisy)
      blow_off_s: 0.2               # the blow-off pulse, when robot.blow_off_output_index is wired
      release_check: true           # after the release the vacuum must read no seal, else the pick fails
    hand_eye:
      # T_tcp_cam: maps points in the D435's colour optical frame (x right, y down, z forward)
      # into the TCP frame (the suction cup's tip). A placeholder for a wrist mount with the
      # camera looking along the tool, 7.5 cm to the side and 10 cm behind the cup tip; a live
      # pick is refused until a measured calibration is entered and calibrated set true.
      translation_m: [0.0, -0.075, -0.1]
      quaternion_xyzw: [0.0, 0.0, 0.0, 1.0]
      calibrated: false
