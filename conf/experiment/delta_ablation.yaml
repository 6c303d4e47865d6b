# @package _global_
# The neighbour threshold (supplement 2.2): delta x 0.5, x 1, x 1.5, on every scene,
# 3 seeds. Too small a radius starves points of context; too large costs training time.
#   python run.py -m experiment=delta_ablation
#   python -m experiments.collect multirun/delta_ablation/small/<time>
hydra:
  sweep:
    dir: multirun/delta_ablation/${scale.name}/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweeper:
    params:
      scenario: fluid_pour,fluid_cube_shake,granular_push
      ablation: delta_small,none,delta_large
      seed: 0,1,2
