# The learning-rate rule of supplement 2.4: x 0.2 after 3 epochs without a lower val/loss.
# A plateau rule steps once per epoch (intphys/shared/training.py: optimizers).
_target_: torch.optim.lr_scheduler.ReduceLROnPlateau
_partial_: true
factor: 0.2                 # LR x 0.2 ...
patience: 3                 # ... after 3 epochs without validation improvement
