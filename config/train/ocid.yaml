# The paper's recipe (Sec. IV-A): OCID, 10 epochs, Adam with lr 1e-5 and weight decay 1e-5,
# 32768 points per cloud, K drawn from [8, 196], alpha = 3. For users with the dataset and a
# GPU (multi-GPU: torchrun --nproc_per_node G -m ...; the batch is per process).
#
#   moransac train --config config/train/ocid.yaml --out out/train/ocid
#
# OCID has 2390 frames here when read whole; the paper trained on 2080 and tested on 300,
# randomly split. holdout_every: 8 leaves out every 8th frame (about 300) deterministically,
# so that the held-out frames can be evaluated after training. The frames are converted once
# into out/train/ocid/frame_cache/ (compressed .npz, about 1 GB). OCID labels are not needed.
epochs: 10
max_steps: null
seed: 0
threads: 0
device: auto
precision: auto              # bf16 on GPUs with bfloat16 (Ampere and later) and CPUs with AMX or AVX512_BF16
progress: true
log_every_steps: 10
checkpoint_every_steps: 500
model: {}
data:
  num_points: 32768
  normals_knn: 30
  min_valid_points: 4096
  batch_size: 4
  num_workers: 6
  prefetch_factor: 2
  sources:
    - kind: frames
      path: data/OCID-dataset
      holdout_every: 8
augment:                    # the paper names none: off
  roll_deg_max: 0.0
  mirror_probability: 0.0
  colour_gain_jitter: 0.0
  brightness_jitter: 0.0
  colour_noise_std: 0.0
loss:
  k_min: 8
  k_max: 196
  alpha_units: 3.0
  ransac_threshold_m: 0.008
  ransac_iterations: 64
optim:
  lr: 1.0e-5
  weight_decay: 1.0e-5
  lr_schedule: constant
validation:
  every_steps: 500
  seed_start: 900
  num_frames: 10
  num_points: 32768
  k: 64
