# @package _global_
# Ground-truth-particle baseline (DPI-Net's setting): the same dynamics model trained on
# the simulator's particles with correspondence: free points start from their observed
# velocities and the loss is the distance to the corresponding particles.
baseline:
  name: gt_particles
dynamics:
  data:
    source: particles
    observed_history: true
    max_particles: 2000         # bounds the graph at scale=paper
  loss:
    chamfer_weight: 0.0
    spacing: false
    position_weight: 1.0
