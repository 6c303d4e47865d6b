# @package _global_
# Tests: seconds per stage. Particle counts x 1/27 (particle size x 3, same volume).
scale:
  name: tiny
  trajectories_per_setting: ${oc.select:scenario.trajectories_per_setting.tiny,2}   # a scene may set its own
  frames: 12
  views: 6
  resolution: 32
  particle_count_factor: 0.037037   # 1/27
  substep_factor: 1.0
  shape_points: 48               # points sampled on each known shape's surface
  grid_resolution_factor: 0.5
  fps_ratio_factor: 1.0
  gt_max_particles: 2000          # particles per episode of the ground-truth-particle baseline
perception:
  field:
    width: 32
    n_blocks: 2
    n_freqs: 4
  renderer:
    n_samples: 16
  optimizer:
    lr: 1.0e-3
  data:
    frames_per_batch: 2
    rays_per_frame: 128
    train_frames_per_epoch: 8
    val_frames: 2
    val_rays: 128
    preload: true
    num_workers: 0
  train:
    max_epochs: 2
    max_steps: null
  readout:
    threshold: 0.9              # a few-step NeRF: as at small scale (conf/scale/small.yaml)
dynamics:
  graph:
    # Coarser scales have fewer, coarser points: the paper's delta would leave most points
    # without neighbours (supplement 2.2 picks delta for 20-30), so it is doubled here
    # (a factor of its own: the delta ablations still scale it by their delta_scale).
    scale_delta_factor: 2.0
  data:
    horizon: 3
    val_horizon: 6
  optimizer:
    lr: 1.0e-3                      # few epochs: a larger step than the paper's 1e-4
  epochs: 3
  eval_horizon: 8
  num_threads: 1
