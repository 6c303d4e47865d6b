# SLURM multirun for the paper grid: python run.py -m hydra/launcher=slurm scale=paper ...
defaults:
  - submitit_slurm
timeout_min: 1440
gpus_per_node: 1
tasks_per_node: 1
cpus_per_task: 8
mem_gb: 64
