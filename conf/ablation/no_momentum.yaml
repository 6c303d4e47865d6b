# @package _global_
# No momentum passing: the shapes' velocities are zeroed in the node features (their
# history), the shape edges stay. Containers and the pusher still act through their
# positions (contact), but the model cannot read how they move (physics.py).
ablation:
  name: no_momentum
dynamics:
  shape_velocities: false
