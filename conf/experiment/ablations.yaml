# @package _global_
# The model's own ablations on every scene, 3 seeds: no spacing loss, no momentum
# passing (shape velocities zeroed), EMD instead of Chamfer.
#   python run.py -m experiment=ablations
#   python -m experiments.collect multirun/ablations/small/<time>
hydra:
  sweep:
    dir: multirun/ablations/${scale.name}/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweeper:
    params:
      scenario: fluid_pour,fluid_cube_shake,granular_push
      ablation: none,no_spacing,no_momentum,emd_only
      seed: 0,1,2
