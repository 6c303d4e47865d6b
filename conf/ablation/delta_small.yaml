# @package _global_
# Neighbour threshold delta x 0.5 (supplement 2.2: too small a radius degrades accuracy).
ablation:
  name: delta_small
dynamics:
  graph:
    delta_scale: 0.5
