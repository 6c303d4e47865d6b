# @package _global_
# The default run on a laptop CPU: minutes. Particle counts x 1/8 (particle size x 2).
scale:
  name: small
  trajectories_per_setting: 4
  frames: 48
  views: 6
  resolution: 64
  particle_count_factor: 0.125
  substep_factor: 1.0
  shape_points: 96               # points sampled on each known shape's surface
  grid_resolution_factor: 0.6
perception:
  field:
    width: 128
    n_blocks: 3
  renderer:
    n_samples: 32
  optimizer:
    lr: 5.0e-4                  # a 3-minute run: 5x the paper's rate
  data:
    frames_per_batch: 4
    rays_per_frame: 512
    train_frames_per_epoch: 160
    val_frames: 16
    val_rays: 512
    preload: true
    num_workers: 0
  train:
    max_epochs: 5               # 200 steps: about 3 minutes on 2 cores
    max_steps: -1
  readout:
    frames_per_encode: 16
    # A 3-minute NeRF is less sharp than the paper's: at 0.99 GranularPush had 27 empty
    # frames. On the validation split 0.9 lowered the FPS-thinned Chamfer error of every
    # free material (fluid_pour 0.053 -> 0.048 m, fluid_cube_shake fluid 0.119 -> 0.106,
    # cube 0.084 -> 0.083, granular_push 0.228 -> 0.103; the sweep: docs/perception.md).
    threshold: 0.9
dynamics:
  graph:
    # Coarser scales have fewer, coarser points: the paper's delta would leave most points
    # without neighbours (supplement 2.2 picks delta for 20-30), so it is doubled here
    # (a factor of its own: the delta ablations still scale it by their delta_scale).
    scale_delta_factor: 2.0
  # Well within the 3 minutes the default run leaves the stage on 2 CPU cores.
  data:
    horizon: 4
    val_horizon: 8
    start_stride: 2             # every other start frame: neighbouring windows overlap anyway
  optimizer:
    lr: 1.0e-3                  # 12 short epochs: 10x the paper's rate
  epochs: {fluid_pour: 12, fluid_cube_shake: 12, granular_push: 12}
  max_time_s: 170               # safety net: stop and keep the best checkpoint
  num_threads: 1                # a few hundred points: one thread is faster than two
