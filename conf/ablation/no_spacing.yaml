# @package _global_
# Supplement 1.1: the dynamics model trained without the spacing loss.
ablation:
  name: no_spacing
dynamics:
  loss:
    spacing_weight: 0.0
