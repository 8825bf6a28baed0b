# DPC trained in exactly the regime inference runs it in, with exact labels: the recipe of
# issue 12 ("a learned part that matters"), sized for under an hour and a half on a 2-core CPU.
#
#   moransac train --config config/train/synthetic_cpu_teacher.yaml --out out/train/teacher_v1
#
# Regime (data.regime: inference): every sample is a 32768-point cloud of the frame (as
# PipelineConfig builds it), split into 3 parts by the inference's own K-means (split_parts),
# N = 8192 of its points fed to the network in one pass (inference: network_scope 'cloud',
# max_network_points 8192), 64 FPS seeds per part and eq. 1 within each part; the loss is on
# the 8192 sampled points. Inference must run with network_scope: cloud and
# max_network_points: 8192 to see what this network was trained on.
#
# Labels (loss.label_source: ground_truth): the inliers of a cluster are its points on the
# seed's plane instance (one per object face) of the synthetic frame; a frame without labels
# (a real one) falls back to the teacher, the network-free pipeline (fps-postprocess with its
# boundary tests), computed once per frame and cached in <out>/teacher_cache.
#
# Network: N and the model were chosen for a forward pass <= 60 ms fp32 on the 2-core
# development machine (2 torch threads, median of 7, MORansacSegmenter.forward_seconds):
# the default DPCConfig took 91-116 ms at 8192 and 81-870 ms at 4096 (noisy: the 2048
# first-level centroids dominate, N hardly matters); the default widths with centroids
# [1024, 256, 64, 16] took 50-75 ms; this one (first two levels at half width) 35-40 ms at
# 8192 and 30-35 ms at 4096 (out/timing/).
#
# Margin alpha: 1 unit (0.1 m L1), not the paper recipe's 3. In this regime a part of a
# tabletop frame holds 64 seeds about 5 cm apart. With alpha = 3 (0.3 m, six seed spacings) a
# first run (out/train/teacher_v1_alpha3_aborted, 800 steps) grew votes of 2 units (L1) mean
# and its eq.-1 clusters got less pure than plain FPS (val_regime_purity 0.904 -> 0.88): an
# outlier is free once it is alpha from every seed's vote, which is reached by voting it off
# the surface. With alpha = 1 an outlier needs to move only into a neighbouring cluster.
#
# Training frames come from synthetic series seeds 1000, 1001, ... (never the evaluation seed
# 1, the validation seeds 900..909 or the small seeds of the tests). Real frames: none of
# data/arc_tote, apc_shelf, single_boxes has a reader in moransac_core/io/datasets.py yet, so
# none is used; with a reader (or once converted to .npz frames) append e.g.
#     - {kind: frames, path: /work/shared/data/arc_tote_npz, repeat: 20}
# and those frames train on teacher labels. data/lab_tabletop would work today, but it is
# the held-out real proxy (planarity/coverage checks), so it is left out.
max_steps: 2600
seed: 0
threads: 1
device: cpu
precision: fp32             # the 60 ms forward budget was measured in fp32
progress: true
log_every_steps: 1
checkpoint_every_steps: 100
keep_checkpoints: true
model:             # DPCConfig: the default widths, fewer centroids, lighter first two levels
  use_rgb: true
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
  alpha_units: 1.0            # 0.1 m of L1 distance, about two seed spacings (see below)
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
