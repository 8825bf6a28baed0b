# Parameters of the segmenter node, keyed by node name. Values mirror the defaults of
# moransac_core's config dataclasses (PipelineConfig); test_config_mirrors.py holds them equal.
segmenter:
  ros__parameters:
    method: mo-ransac
    pipeline:
      num_points: 32768
      normals_knn: 30
      seed: 0
