# The one defaults list. `python run.py` = stage=all on FluidPour, small scale, CPU.
defaults:
  - scenario: fluid_pour
  - perception: pixelnerf
  - dynamics: dpi
  - scale: small          # after the model groups: a scale may resize them
  - trainer: default
  - logger: tensorboard
  - callbacks: default
  - ablation: none
  - baseline: none
  - _self_
  # After _self_: an experiment or debug file overrides this file's values too (its
  # hydra.sweep.dir, an eval setting), not only the groups'.
  - experiment: null
  - debug: null

# generate | perception | points | dynamics | evaluate | all
stage: all
seed: 0              # models: perception and dynamics training, particle subsets (sweep it for mean +- std)
data_seed: 0         # the generated episodes and their splits: one dataset for every model seed
device: cpu          # cpu | cuda | auto

# Data generation (stage=generate).
generate:
  engine: genesis          # genesis | analytic (physics-free stand-in, for fast tests only)
  # Processes that simulate at once, each a whole setting on one core (auto: one per
  # available core). An episode is the same for any count; not part of the dataset key.
  workers: auto
  settle_frames: 5         # frames the matter settles, shapes still, before frame 0
  max_retries: 2           # an episode failing the checks is re-simulated with 2x the substeps
  strict: false            # true: an episode still failing after the retries aborts the run
  speed_factor: 1.0        # x every action speed (stiff case: 2.0)
  substep_multiplier: 1.0  # x substeps per frame (stiff case: 0.5 = twice the time step)
  train_fraction: 0.8      # interpolate trajectories for training; the rest are test
  val_fraction: 0.15       # share of training trajectories held out for validation
  checks:
    max_speed_m_s: 8.0     # exploding steps fling particles at 100+ m/s; free fall here < 4
    wall_tolerance: 0.02   # share of particles pressed against the simulation box
    escape_tolerance: 0.02 # share more than half a particle outside the scene bounds at the end
    leak_tolerance: 0.03   # share inside a container's walls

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
    dir: outputs/${scenario.name}/${scale.name}/${now:%Y-%m-%d_%H-%M-%S_%f}
  sweep:
    dir: multirun/${scenario.name}/${scale.name}/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra:job.num}

# Evaluation (stage=evaluate).
eval:
  horizon: null            # rollout steps; null = the whole episode from frame 0
  splits: [test, extrapolate]
  emd_points: 256          # EMD on equal-size sets: both sides FPS-thinned to min(this, |pred|, |true|)
  max_episodes: null       # per split (null: all)
  videos: true             # one rollout GIF per split (predicted beside the simulator, 3-D view)
  save_rollouts: true      # every method's predicted clouds in eval/rollouts/<split>/<episode>.h5
  tie_tolerance: 0.01      # learned within 1 % of copy-last's Chamfer: a tie, not a win
  # Also roll out with bfloat16 matrix products ("learned_bf16": error against run time).
  # auto: where the CPU multiplies bfloat16 natively (AVX-512 BF16 / AMX); an AVX2-only CPU
  # would emulate them, several times slower than float32. true | false force it.
  bf16_rollouts: auto
  stiff_cases: [long_horizon, fast_actions, dense_cloud, sparse_cloud]
  # Settings of the fast_actions case: one trajectory each, generated with 2x the action
  # speed; null: the scene's last interpolate setting (env4 in the three scenes).
  fast_actions_settings: null
