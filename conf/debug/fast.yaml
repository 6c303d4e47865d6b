# @package _global_
# One batch per stage, no checkpoints or loggers (Lightning's fast_dev_run).
trainer:
  fast_dev_run: true
