# @package _global_
# Chamfer + spacing + an exact EMD term (weight 1), as RoboCraft trains on point clouds
# (the small scale already adds it: there this ablation equals the default; see emd_only).
ablation:
  name: emd
dynamics:
  loss:
    emd_weight: 1.0
