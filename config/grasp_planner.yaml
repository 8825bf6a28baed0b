# Parameters of the grasp_planner node (moransac_core.grasp.GraspTargetConfig defaults);
# test_config_mirrors.py holds them equal.
grasp_planner:
  ros__parameters:
    target:
      min_cluster_points: 200
      max_tilt_deg: 30.0
      min_height_m: 0.01
