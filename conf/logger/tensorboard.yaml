# TensorBoard event files go to <run dir>/tensorboard/<stage> (the stage names the run).
_target_: lightning.pytorch.loggers.TensorBoardLogger
save_dir: ${paths.output_dir}/tensorboard
version: ""
