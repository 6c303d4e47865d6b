# Cosine decay of the learning rate over the step budget (dynamics.max_steps), to eta_min;
# it steps after every optimizer step (intphys/shared/training.py).
# Measured on every scene's validation and test episodes: docs/dynamics.md, "The learning
# rate decays".
_target_: torch.optim.lr_scheduler.CosineAnnealingLR
_partial_: true
T_max: ${dynamics.max_steps}  # optimizer steps: set dynamics.max_steps (or dynamics.scheduler=null)
eta_min: 3.0e-5               # a tenth of the small scale's 3e-4
