hydra:
  run:
    dir: outputs/${scenario.name}/${scale.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/spacing_ablation/${scale.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      ablation: none,no_spacing
      seed: 0,1,2
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.mode=MULTIRUN
    task:
    - experiment=spacing_ablation
    - dynamics.num_threads=1
  job:
    name: cli
    chdir: false
    override_dirname: dynamics.num_threads=1,experiment=spacing_ablation
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /tmp/fresh_run
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /tmp/fresh_run/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      debug: null
      experiment: spacing_ablation
      baseline: none
      ablation: none
      callbacks: default
      logger: tensorboard
      trainer: default
      scale: small
      dynamics: dpi
      dynamics/scheduler: cosine
      perception: pixelnerf
      scenario: granular_push
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
scenario:
  name: granular_push
  scene:
    _target_: intphys.generate.scenes.GranularPush
  dynamics_epochs: 40
  unit_m: 0.07
  materials:
  - granular
  shapes:
  - pusher
  classes:
  - background
  - granular
  - pusher
  cubes: false
  quantities:
  - push_displacement
  granular:
    particle_size_m: 0.006
    grid_density: 106.7
  pusher:
    width: 3.0
    height: 1.0
    thickness: 0.15
    speed_m_s: 0.15
  frame_dt: 0.0333333
  settle_frames: 20
  gt_particles:
    burn_in: true
    horizon: 3
    global_context: true
  settings:
    env1:
      split: interpolate
      grains: 2197
    env2:
      split: interpolate
      grains: 4032
    env3:
      split: interpolate
      grains: 5832
    env4:
      split: interpolate
      grains: 9261
    extrapolate:
      split: extrapolate
      grains: 12167
  pile_offset_m: 0.05
  push_length_m:
  - 0.08
  - 0.16
  grid:
    resolution: 70
    extent: 6
    extent_unit: paper
    center_m:
    - 0.0
    - 0.0
    - 0.21
  fps_ratio: 0.1
  fps_ratio_factor:
    small: 4.0
  delta: 0.15
  d_min: 0.08
  bounds_m:
  - - -0.35
    - -0.35
    - 0.0
  - - 0.35
    - 0.35
    - 0.25
  cameras:
    target_m:
    - 0.0
    - 0.0
    - 0.03
    radius_m: 0.6
    elevations_deg:
    - 30
    - 55
    - 30
    - 55
    - 30
    - 80
    azimuths_deg:
    - 0
    - 60
    - 120
    - 180
    - 240
    - 300
    fov_deg: 50
perception:
  name: pixelnerf
  encoder:
    _target_: intphys.perception.encoder.PyramidEncoder
    backbone: resnet34
    n_layers: 4
    weights: ${paths.encoder_weights}
  field:
    _target_: intphys.perception.field.ConditionedField
    width: 128
    n_blocks: 3
    combine_layer: 0
    n_freqs: 6
    n_dir_freqs: 2
    density_scale: 1000.0
    density_bias: -6.9
  renderer:
    _target_: intphys.perception.renderer.VolumeRenderer
    n_samples: 32
    n_fine: 0
    background:
    - 1.0
    - 1.0
    - 1.0
    sigma_max: 1000000.0
    chunk_rays: 4096
    n_probe: 128
  module:
    _target_: intphys.perception.module.PerceptionModule
    rgb_weight: 1.0
    mask_weight: 0.1
    occupancy_weight: 0.1
    occupancy_solid_weight: 0.3
    hull: true
    hull_dilate_px: 1
  optimizer:
    _target_: torch.optim.Adam
    _partial_: true
    lr: 0.0005
  scheduler:
    _target_: torch.optim.lr_scheduler.ReduceLROnPlateau
    _partial_: true
    mode: min
    factor: 0.2
    patience: 3
  data:
    _target_: intphys.perception.data.MultiViewDataModule
    frames_per_batch: 4
    rays_per_frame: 512
    n_source: 5
    fg_fraction: 0.5
    train_frames_per_epoch: 160
    val_frames: 16
    val_rays: 512
    frame_stride: 1
    preload: true
    num_workers: 0
  train:
    max_epochs: 5
    max_steps: null
  readout:
    threshold: 0.9
    carve: true
    dilate_px: 1
    occluder_threshold: 0.99
    min_views: 2
    min_neighbours: 0
    block: 65536
    frames_per_encode: 16
dynamics:
  scheduler:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${dynamics.max_steps}
    eta_min: 3.0e-05
  name: dpi
  n_history: 3
  shape_velocities: true
  shape_pose: current
  boundary_features: false
  gravity_prior: false
  frame_stride: 4
  network:
    _target_: intphys.dynamics.network.EncodePropagateDecode
    _partial_: true
    hidden: 150
    encoder_layers: 3
    steps: 2
    encoder_final_relu: true
    layer_norm: false
    global_context: false
  graph:
    delta_scale: 1.0
    scale_delta_factor: 2.0
    max_neighbours: 20
    shape_spacing: 0.5
    rigid_link_radius: 1.0
    feature_clip: 100.0
  loss:
    chamfer_weight: 1.0
    spacing_weight: 10.0
    d_min_factor: 0.5
    emd_weight: 1.0
    position_weight: 0.0
  module:
    _target_: intphys.dynamics.module.DynamicsModule
    observed_history: false
    input_noise_m: 0.0
    figure_steps: 4
  data:
    _target_: intphys.dynamics.data.PointCloudDataModule
    source: inferred
    horizon: 3
    val_horizon: 11
    start_stride: 1
    burn_in: true
    batch_size: 4
    max_particles: null
    num_workers: 0
  optimizer:
    _target_: torch.optim.Adam
    _partial_: true
    lr: 0.0003
  epochs: 200
  max_time_s: null
  max_steps: 840
  num_threads: 1
  eval_horizon: null
  checkpoint_metric: val/loss
scale:
  name: small
  trajectories_per_setting: 4
  frames: 48
  views: 6
  resolution: 64
  particle_count_factor: 0.125
  substep_factor: 1.0
  shape_points: 384
  grid_resolution_factor: 0.6
  fps_ratio_factor: 8.0
  gt_max_particles: 300
trainer:
  _target_: lightning.pytorch.Trainer
  accelerator: ${device}
  devices: 1
  precision: 32-true
  log_every_n_steps: 5
  enable_progress_bar: true
  enable_model_summary: false
  fast_dev_run: false
  gradient_clip_val: null
  deterministic: false
logger:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: ${paths.output_dir}/tensorboard
  version: ''
callbacks:
  non_finite_guard:
    _target_: intphys.shared.training.NonFiniteGuard
  checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    filename: best
    mode: min
    save_top_k: 1
    enable_version_counter: false
  last_checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    filename: last
    save_top_k: 1
    enable_version_counter: false
  lr_monitor:
    _target_: lightning.pytorch.callbacks.LearningRateMonitor
    logging_interval: epoch
ablation:
  name: none
baseline:
  name: none
stage: all
seed: 0
data_seed: 0
device: cpu
generate:
  engine: genesis
  workers: auto
  settle_frames: 5
  max_retries: 2
  strict: false
  speed_factor: 1.0
  substep_multiplier: 1.0
  train_fraction: 0.8
  val_fraction: 0.15
  checks:
    max_speed_m_s: 8.0
    wall_tolerance: 0.02
    escape_tolerance: 0.02
    leak_tolerance: 0.03
paths:
  cache_dir: ${oc.env:INTPHYS_CACHE,${hydra:runtime.cwd}/.cache/intphys}
  output_dir: ${hydra:runtime.output_dir}
  encoder_weights: null
eval:
  horizon: null
  splits:
  - test
  - extrapolate
  emd_points: 256
  max_episodes: null
  videos: true
  save_rollouts: true
  tie_tolerance: 0.01
  bf16_rollouts: auto
  stiff_cases:
  - long_horizon
  - fast_actions
  - dense_cloud
  - sparse_cloud
  fast_actions_settings: null
