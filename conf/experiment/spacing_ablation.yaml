# @package _global_
# Supplement Figure 1: GranularPush with and without the spacing loss, interpolate and
# extrapolate, 3 seeds.
#   python run.py -m experiment=spacing_ablation
#   python -m experiments.collect multirun/spacing_ablation/small/<time>
defaults:
  - override /scenario: granular_push
hydra:
  sweep:
    dir: multirun/spacing_ablation/${scale.name}/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweeper:
    params:
      ablation: none,no_spacing
      seed: 0,1,2
