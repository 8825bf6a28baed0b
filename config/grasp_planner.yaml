# Parameters of the grasp_planner node: target.* (moransac_core.grasp.GraspConfig), clear.*
# (moransac_core.robot.clearing.ClearConfig) and frames.* (moransac_core.robot.frames.FramesConfig:
# the TF frame ids, see docs/UR5_LIVE.md "Frames and TF") defaults; the robot cell (dry_run,
# robot.*, safety.*, pick.*, hand_eye.*) is in config/robot.yaml, passed as a second --params-file.
# test_config_mirrors.py holds them equal.
/**:
  ros__parameters:
    target:
      strategy: highest_centroid
      cup_radius_m: 0.015
      min_cluster_points: 200
      max_tilt_deg: 30.0
      min_height_m: 0.01
      max_plane_rms_m: 0.004
      over_table_only: true
      edge_margin_m: 0.003
      max_footprint_rms_m: 0.0025
      max_rim_step_m: 0.003
      height_scale_m: 0.05
      height_weight: 1.0
      edge_weight: 0.5
      flatness_weight: 0.25
      angle_weight: 0.25
      max_candidates_per_cluster: 8
    clear:
      failures_to_skip: 2
      same_object_radius_m: 0.03
      max_failures: 6
      max_picks: 30
      fresh_cloud_timeout_s: 10.0
      capture_latency_s: 2.0
    frames:
      base_frame: base
      tcp_frame: moransac_tcp
      camera_frame: camera_color_optical_frame
      publish_tf: true
      tf_publish_hz: 10.0
