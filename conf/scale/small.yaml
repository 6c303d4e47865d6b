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
perception: {}
dynamics: {}
