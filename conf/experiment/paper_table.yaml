# @package _global_
# The paper's main table: scene x method x split, 3 seeds (mean +- std). Ours (from
# inferred clouds), the ground-truth-particle baseline (DPI-Net's setting), the GNS-style
# simulator on particles, the GNS-style network on inferred clouds and NeRF-dy (latent
# dynamics from images); copy-last is in
# every evaluation. One dataset per scene (data_seed) for every model seed.
#   python run.py -m experiment=paper_table [hydra/launcher=local]
#   python -m experiments.collect multirun/paper_table/small/<time>
hydra:
  sweep:
    dir: multirun/paper_table/${scale.name}/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweeper:
    params:
      scenario: fluid_pour,fluid_cube_shake,granular_push
      baseline: none,gt_particles,gns,gns_inferred,nerf_dy
      seed: 0,1,2
