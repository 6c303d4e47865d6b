# @package _global_
# EMD instead of Chamfer (not in addition): the exact assignment loss alone, + spacing.
ablation:
  name: emd_only
dynamics:
  loss:
    chamfer_weight: 0.0
    emd_weight: 1.0
