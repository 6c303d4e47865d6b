# @package _global_
# Ground-truth-particle baseline (DPI-Net's setting), the upper reference of the results:
# the same dynamics model trained on the simulator's particles with correspondence. Free
# points start from their observed velocities (at frame 0: at rest, as in the
# evaluation), training perturbs that history with random-walk noise, and the loss is the
# squared distance to the corresponding particles in units of g dt^2 (losses.py). Training
# and evaluation use the same particle subset of an episode (pointclouds.particle_subset).
# It trains for the scale's step budget unless the scene gives it its own
# (scenario.gt_particles.max_steps.<scale>, read by conf/scale/small.yaml; GranularPush).
baseline:
  name: gt_particles
dynamics:
  # A per-sample latent in every node update (network.py), where the scene asks for it
  # (scenario.gt_particles.global_context; GranularPush, whose pile slides as a whole).
  # And a level of occupied cells (network.py) where the scene asks for it
  # (scenario.gt_particles.coarse_steps; GranularPush, whose push travels through the pile).
  network:
    global_context: ${oc.select:scenario.gt_particles.global_context,false}
    coarse_steps: ${oc.select:scenario.gt_particles.coarse_steps,0}
  module:
    observed_history: true
    # 1 mm per model step: a tenth of the median particle speed (1 cm/frame) at 30 frames/s.
    input_noise_m: 0.001
  # The rollout score on the validation episodes picks best.ckpt: a one-step or two-step
  # loss does not see a whole-episode rollout drift, and this baseline may use the particles.
  # The scene's reach of the shape edges (scenario.shape_radius_scale) was chosen for the
  # model learned from inferred clouds; on particles it is not measured: the radius.
  graph:
    shape_radius_scale: 1.0
    coarse_cell_scale: ${oc.select:scenario.gt_particles.coarse_cell_scale,2.0}
  # So was the scene's gradient through the bounds' clamp (scenario.bounds_gradient).
  bounds_gradient: none
  # And the scene's gradient clip (scenario.gradient_clip_val).
  gradient_clip_val: null
  checkpoint_metric: val/late_chamfer
  data:
    source: particles
    # A cap of ~300 nodes, the paper's graph size for the fluids: a training step on all
    # 648 small-scale FluidPour particles took 1.3 s against 0.4 s at 300, and 300 reached
    # a validation motion ratio of 1.10 in 4 minutes (docs/dynamics.md).
    max_particles: ${scale.gt_max_particles}
    # Training windows: 2 steps from the observed history at any frame, unless the scene
    # asks for burn-in windows (scenario.gt_particles; GranularPush: from frame 0, 3 steps).
    horizon: ${oc.select:scenario.gt_particles.horizon,2}
    burn_in: ${oc.select:scenario.gt_particles.burn_in,false}
    observed_windows: ${oc.select:scenario.gt_particles.observed_windows,false}
  loss:
    chamfer_weight: 0.0
    spacing_weight: 0.0
    emd_weight: 0.0             # with correspondence the position loss is the whole signal
    position_weight: 1.0
