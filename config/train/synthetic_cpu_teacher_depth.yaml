# The depth-only twin of synthetic_cpu_teacher.yaml (MO-RANSAC (Depth), variant 'depth'): the
# same regime, labels and network widths on 6-D points (xyz, normal), fewer steps.
#
#   moransac train --config config/train/synthetic_cpu_teacher_depth.yaml --out out/train/teacher_v1_depth
#
# See synthetic_cpu_teacher.yaml for the regime (inference must run with network_scope: cloud
# and max_network_points: 8192), the labels, the seeds and the forward-time budget (the 6-D
# input only changes the first layer's width).
max_steps: 1600
seed: 0
threads: 1
device: cpu
precision: fp32             # the 60 ms forward budget was measured in fp32
progress: true
log_every_steps: 1
checkpoint_every_steps: 100
keep_checkpoints: true
model:             # as synthetic_cpu_teacher.yaml, on 6-D points
  use_rgb: false
  sa_centroids: [1024, 256, 64, 16]
  sa_mlps: [[32, 32, 64], [64, 64, 128], [128, 128, 256], [128, 128, 256]]
data:
  regime: inference
  num_points: 8192            # N of the network pass (inference's max_network_points)
  cloud_points: 32768         # PipelineConfig.num_points
  num_parts: 3                # MORansacConfig.num_parts
  seeds_per_part: 64          # MORansacConfig.seeds_per_part
  kmeans_fit_points: 8192
  kmeans_n_init: 1
  normals_knn: 30
  min_valid_points: 2048
  batch_size: 2
  num_workers: 1
  prefetch_factor: 2
  sources:
    - kind: synthetic
      seed_start: 1000
      frames_per_seed: 1000
      frames_per_epoch: 1000
augment:
  roll_deg_max: 15.0
  mirror_probability: 0.5
  colour_gain_jitter: 0.15
  brightness_jitter: 0.08
  colour_noise_std: 0.01
loss:
  label_source: ground_truth
  alpha_units: 3.0            # 0.3 m of L1 distance at the default coord_unit_m = 0.1 m
  seed_gradient: true
  k_min: 8                    # k_min/k_max only shape the paper-regime validation figures
  k_max: 196
optim:
  lr: 3.0e-3
  weight_decay: 1.0e-5
  lr_schedule: cosine
  warmup_steps: 50
  min_lr_fraction: 0.05
  grad_clip_norm: 0.0
validation:
  every_steps: 100
  seed_start: 900
  num_frames: 5
  k: 64
