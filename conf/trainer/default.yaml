# Common Lightning Trainer settings; each stage sets its own epochs.
accelerator: ${device}
devices: 1
precision: 32-true
log_every_n_steps: 5
enable_progress_bar: true
fast_dev_run: false
gradient_clip_val: null
deterministic: false
