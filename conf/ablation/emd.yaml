# @package _global_
# Chamfer + spacing + an exact EMD term (weight 1), as RoboCraft trains on point clouds.
ablation:
  name: emd
dynamics:
  loss:
    emd_weight: 1.0
