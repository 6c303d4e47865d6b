# @package _global_
# Neighbour threshold delta x 1.5 (supplement 2.2: too large a radius costs training time).
ablation:
  name: delta_large
dynamics:
  graph:
    delta_scale: 1.5
