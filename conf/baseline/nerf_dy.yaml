# @package _global_
# NeRF-dy (Li et al. 2021, "3D Neural Scene Representations for Visuomotor Control"): the
# paper's closest prior work. An encoder maps the multi-view images of a frame to one
# latent vector, a NeRF decoder conditioned on it renders the frame (colour and mask
# class), and a forward model steps the latent with the known shapes' motion
# (intphys/dynamics/nerf_dy/). Its rollouts are decoded on our read-out grid and thinned
# to the start cloud's size per material, so they are scored in the same table as ours;
# the start cloud, copy-last and the perception floor are our inferred clouds'.
# Sized for the small scale on a CPU (600 autoencoder steps took 17 min on FluidCubeShake on
# the 2-core machine, docs/dynamics.md); scale it up by hand
# for scale=paper (dynamics.nerf_dy.autoencoder.max_steps, latent, field.width).
baseline:
  name: nerf_dy
dynamics:
  # Its own trainer (intphys/dynamics/nerf_dy/stage.py) does not clip: the scene's gradient
  # clip (scenario.gradient_clip_val) stays out of its key.
  gradient_clip_val: null
  data:
    source: inferred
  nerf_dy:
    latent: 64
    encoder_channels: [32, 64, 128, 128]   # stride-2 convolutions, one stack shared by every view
    field:
      width: 128
      n_blocks: 3
      n_freqs: 6
      density_scale: 1000.0
      density_bias: -6.9
    forward:
      hidden: 256
      layers: 3
    n_anchors: 8                 # surface points per known shape in the action
    n_samples: 32                # per ray, spread over the scene box (no visual hull: a decoded future has no masks)
    autoencoder:
      max_steps: 600
      lr: 5.0e-4
      frames_per_batch: 4
      rays_per_frame: 512
      frames_per_epoch: 160
      fg_fraction: 0.5
      val_frames: 16
      rgb_weight: 1.0
      class_weight: 0.1
      occupancy_weight: 0.1
      occupancy_solid_weight: 0.3
    # Occupancy thresholds tried on the validation frames (encoded, then decoded); the one
    # whose clouds lie closest to the simulator's particles is kept (readout.py). At the
    # scale's 0.9 the FluidPour decoder left every frame without a fluid point.
    threshold_candidates: [0.9, 0.5, 0.2, 0.1, 0.05]
    forward_training:
      steps: 3000
      # Chosen on FluidPour's validation episodes (latent error of whole-episode rollouts,
      # copy-last 1.15): H = 4, lr 1e-3, no noise: best 0.44 at step 50, 0.47 at the end;
      # H = 8, lr 3e-4, noise 0.1, decay 0.01: best 0.40 at step 150, 0.48 at the end.
      horizon: 8                 # model steps per training window
      batch_size: 32
      lr: 3.0e-4
      latent_noise: 0.1          # on each window's start latent, x each dimension's spread
      weight_decay: 0.01
      val_every: 50
