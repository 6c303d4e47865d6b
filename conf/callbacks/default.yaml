# Callbacks every training stage gets, built with hydra.utils.instantiate; add one from
# the command line with `+callbacks.<name>={_target_: ...}`. The stage fills in the
# checkpoint folder and the metric it monitors; `fast_dev_run` drops the checkpoint, and
# the learning-rate monitor needs a logger.
non_finite_guard:
  _target_: intphys.shared.training.NonFiniteGuard
checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  filename: best
  mode: min
  save_last: true
  save_top_k: 1
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
