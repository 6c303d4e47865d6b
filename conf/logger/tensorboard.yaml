# TensorBoard event files go to <run dir>/tensorboard/<stage>.
name: tensorboard
save_dir: ${paths.output_dir}/tensorboard
