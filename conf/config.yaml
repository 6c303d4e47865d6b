# The one defaults list. `python run.py` = stage=all on FluidPour, small scale, CPU.
defaults:
  - scenario: fluid_pour
  - perception: pixelnerf
  - dynamics: dpi
  - scale: small          # after the model groups: a scale may resize them
  - trainer: default
  - logger: tensorboard
  - ablation: none
  - baseline: none
  - experiment: null
  - debug: null
  - _self_

# generate | perception | points | dynamics | evaluate | all
stage: all
seed: 0
device: cpu          # cpu | cuda | auto

paths:
  # Datasets and trained stages are cached here under keys derived from their configs,
  # so a multirun over model settings never regenerates data.
  cache_dir: ${oc.env:INTPHYS_CACHE,${hydra:runtime.cwd}/.cache/intphys}
  output_dir: ${hydra:runtime.output_dir}
  # Optional local ImageNet weights for the ResNet-34 encoder (never downloaded).
  encoder_weights: null

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${scenario.name}/${scale.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${scenario.name}/${scale.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}
