# @package _global_
# One batch per stage, no loggers (Lightning's fast_dev_run). Each trained stage stores its
# one-batch model under a key of its own (shared.training.fast_dev_run_suffix), so
# `stage=all debug=fast` runs every stage and never touches a real run's cache.
trainer:
  fast_dev_run: true
perception:
  readout:
    # A one-batch NeRF is nearly transparent: a low threshold reads out the masks' visual
    # hull, so the points, dynamics and evaluation stages still get clouds to work on.
    threshold: 0.001
