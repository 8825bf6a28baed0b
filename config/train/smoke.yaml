# A few steps of a tiny network on tiny synthetic frames: for tests and for checking that an
# installation trains at all (seconds on a CPU). Not a recipe for useful weights.
max_steps: 4
seed: 0
threads: 0
device: cpu
progress: false
log_every_steps: 1
checkpoint_every_steps: 2
model:
  use_rgb: true
  sa_centroids: [256, 64, 16]
  sa_neighbours: [16, 16, 16]
  sa_radius_units: [0.5, 1.0, 2.0]
  sa_mlps: [[32, 32, 64], [64, 64, 128], [64, 64, 128]]
  fp_mlps: [[128, 128], [128, 64], [64, 64]]
  feature_dim: 64
  vote_hidden: 64
data:
  num_points: 1024
  normals_knn: 20
  min_valid_points: 256
  batch_size: 2
  num_workers: 0
  sources:
    - kind: synthetic
      seed_start: 1000
      frames_per_seed: 100
      frames_per_epoch: 100
      synthetic: &tiny_camera
        image_width_px: 160
        image_height_px: 120
        fx_px: 153.75
        fy_px: 153.75
        cx_px: 80.0
        cy_px: 60.0
        curved_mesh_segments: 16
loss:
  k_min: 8
  k_max: 32
  alpha_units: 3.0
  ransac_threshold_m: 0.008
  ransac_iterations: 16
optim:
  lr: 1.0e-3
  weight_decay: 1.0e-5
validation:
  every_steps: 2
  num_frames: 2
  k: 16
  synthetic: *tiny_camera
