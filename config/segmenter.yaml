# Parameters of the segmenter node, keyed `/**` so that a namespaced or renamed node
# (-r __ns:=/robot1, -r __node:=...) still reads them. Values mirror the defaults the node
# declares from moransac_core's config dataclasses (PipelineConfig, MergeConfig,
# PairJoinConfig, MORansacConfig); test_config_mirrors.py holds them equal. Topics are
# remapped, not set here.
/**:
  ros__parameters:
    method: mo-ransac
    model_path: ''
    device: auto
    runtime: auto
    precision: auto
    reliability: reliable
    image_transport: raw
    depth_image_transport: raw
    diagnostics_period_s: 1.0
    sync:
      tolerance_s: 0.0
    pipeline:
      num_points: 32768
      normals_knn: 30
      seed: 0
      normals: image
    merge:
      graph_neighbours: 16
      max_gap_m: 0.2
      plane_distance_m: 0.008
      min_plane_fraction: 0.8
    pair_join:
      enabled: auto
      join_probability: 0.7
      part_probability: 0.2
      max_union_sigmas: 3.0
