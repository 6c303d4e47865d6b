# @package _global_
# The model against its baselines on one scene: learned from inferred clouds (ours),
# learned from simulator particles (ground-truth-particle baseline). Copy-last is in
# every evaluation. python run.py -m experiment=baselines scenario=fluid_pour
hydra:
  sweeper:
    params:
      baseline: none,gt_particles
