# @package _global_
# The supplement's numbers: 500 trajectories per scene (100 per setting), 300 frames,
# 6 views, Table 2's particle counts. Meant for a GPU.
scale:
  name: paper
  trajectories_per_setting: ${oc.select:scenario.trajectories_per_setting.paper,100}   # a scene may set its own
  frames: 300
  views: 6
  resolution: 128
  particle_count_factor: 1.0
  substep_factor: 1.0
  shape_points: 400               # points sampled on each known shape's surface
  grid_resolution_factor: 1.0
  fps_ratio_factor: 1.0          # x scenario.fps_ratio (the paper keeps 5 % / 10 %)
  gt_max_particles: 2000          # particles per episode of the ground-truth-particle baseline
device: auto
perception: {}
dynamics: {}
