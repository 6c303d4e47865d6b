# The Lightning Trainer, built by hydra.utils.instantiate: any Trainer argument works from
# the command line (`+trainer.limit_train_batches=0.1`). Each stage fills in its epochs,
# steps, logger, callbacks and folder (intphys/shared/training.py).
_target_: lightning.pytorch.Trainer
accelerator: ${device}        # cpu | cuda | auto (Lightning's names)
devices: 1
precision: 32-true
log_every_n_steps: 5
enable_progress_bar: true
enable_model_summary: false
fast_dev_run: false
gradient_clip_val: null
deterministic: false
