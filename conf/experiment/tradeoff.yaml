# @package _global_
# Error against run time (the user's request): sweep the knobs that trade accuracy for
# speed, one seed (each point is a setting, not a repeat).
#   python run.py -m experiment=tradeoff [scenario=...]
#   python -m experiments.collect multirun/tradeoff/small/<time>
hydra:
  sweep:
    dir: multirun/tradeoff/${scale.name}/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweeper:
    params:
      dynamics.graph.delta_scale: 0.75,1.0,1.5
      scale.grid_resolution_factor: 0.4,0.6
      scenario.fps_ratio: 0.05,0.1
      dynamics.network.steps: 1,2,3
eval:
  stiff_cases: []
