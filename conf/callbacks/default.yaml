# Callbacks every training stage gets, built with hydra.utils.instantiate; add one from
# the command line with `+callbacks.<name>={_target_: ...}`. The stage fills in the
# checkpoint folder and the metric the best checkpoint monitors; `fast_dev_run` drops the
# checkpoints, and the learning-rate monitor needs a logger. (Lightning's own save_last
# writes last.ckpt only when the best one improves: a run killed after a plateau would
# resume from the improvement, not from its last epoch.)
non_finite_guard:
  _target_: intphys.shared.training.NonFiniteGuard
checkpoint:                   # best.ckpt: the lowest monitored metric
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  filename: best
  mode: min
  save_top_k: 1
  enable_version_counter: false
last_checkpoint:              # last.ckpt after every epoch: what an interrupted run resumes from
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  filename: last
  save_top_k: 1
  enable_version_counter: false
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
