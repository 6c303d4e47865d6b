# @package _global_
# A GNS-style learned simulator (Sanchez-Gonzalez et al. 2020) on the simulator's particles:
# what a user of learned particle simulators would pick instead of ours. GNS's training
# recipe on this project's encode-process-decode network: 5 past velocities per node,
# random-walk noise on the input history, about 10 message-passing steps with latent 128,
# a one-step loss on the normalised acceleration (the position error of one step in
# units of g dt^2, losses.py), LayerNorm after every block. Its processor shares weights
# across steps and uses the DPI-Net layers (network.py) where GNS has unshared MLPs.
baseline:
  name: gns
dynamics:
  n_history: 5
  network:
    hidden: 128
    steps: 10
    layer_norm: true            # GNS normalises every MLP output: 10 residual steps grow without it
  module:
    observed_history: true
    input_noise_m: 0.001        # per model step, on the newest velocity (module.random_walk_noise)
  # The rollout score on the validation episodes picks best.ckpt: a one-step or two-step
  # loss does not see a whole-episode rollout drift, and this baseline may use the particles.
  # The scene's reach of the shape edges (scenario.shape_radius_scale) was chosen for the
  # model learned from inferred clouds; on particles it is not measured: the radius.
  graph:
    shape_radius_scale: 1.0
  # So was the scene's gradient through the bounds' clamp (scenario.bounds_gradient).
  bounds_gradient: none
  # And the scene's gradient clip (scenario.gradient_clip_val).
  gradient_clip_val: null
  checkpoint_metric: val/late_chamfer
  data:
    source: particles
    max_particles: ${scale.gt_max_particles}
    horizon: 1                  # one-step loss
    burn_in: false
  loss:
    chamfer_weight: 0.0
    spacing_weight: 0.0
    emd_weight: 0.0
    position_weight: 1.0
