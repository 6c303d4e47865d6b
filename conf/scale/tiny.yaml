# @package _global_
# Tests: seconds per stage. Particle counts x 1/27 (particle size x 3, same volume).
scale:
  name: tiny
  trajectories_per_setting: 2
  frames: 12
  views: 6
  resolution: 32
  particle_count_factor: 0.037037   # 1/27
  substep_factor: 1.0
  shape_points: 48               # points sampled on each known shape's surface
  grid_resolution_factor: 0.5
perception: {}
dynamics: {}
