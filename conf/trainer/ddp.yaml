# Data-parallel training (Lightning DDP) for the perception and dynamics stages:
#   python run.py trainer=ddp trainer.devices=4 device=cuda
# Each rank trains on its own share of the samples (Lightning's DistributedSampler; the
# dynamics burn-in batches shard through it too), rank zero alone logs, checkpoints and
# writes the stage's outputs. `ddp_spawn` starts the ranks from this process, so a run
# keeps one output folder (also inside a multirun); on CPU it talks over gloo. On a SLURM
# cluster with several nodes use `trainer.strategy=ddp trainer.num_nodes=N` and one task
# per device (hydra/launcher=slurm tasks_per_node=<devices>): Lightning reads SLURM's ranks.
defaults:
  - default
  - _self_
devices: 2
num_nodes: 1
strategy: ddp_spawn
