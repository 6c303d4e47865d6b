# @package _global_
# Supplement Figure 1: GranularPush with and without the spacing loss, interpolate and
# extrapolate. python run.py -m experiment=spacing_ablation
defaults:
  - override /scenario: granular_push
hydra:
  sweeper:
    params:
      ablation: none,no_spacing
