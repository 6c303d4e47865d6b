# The paper's dynamics model (supplement 2.2, 2.4): a DPI-Net style graph network learned
# from inferred point clouds without correspondence. Structural sizes (one-hot length,
# feature sizes) come from the scenario's materials; delta and d_min from the scenario
# (paper units x unit_m); normalisation statistics from the training data.
defaults:
  - scheduler: plateau        # conf/dynamics/scheduler/: plateau (the paper's) | cosine (small scale)
  - _self_

name: dpi
n_history: 3                  # n_s: velocities per node (shape points carry theirs)
shape_velocities: true        # momentum passing: shape points carry their velocities (false: the no_momentum ablation)
# second_order: x' = x + v + acc_scale a (inertia built in); first_order: x' = x + vel_scale a,
# the output is the step's displacement (matter that stops when pushing stops; physics.py).
integrator: second_order
shape_pose: current           # where shape points sit in the graph of step t -> t+1: current (frame t, DPI-Net) | next (frame t+1, the known action; physics.py)
boundary_features: false      # each node's distance to the six walls of the bounds, clipped at delta (GNS; physics.py)
# How the loss reaches a point the clamp into the bounds stopped: none (no gradient along the
# clamped axis) | straight_through (the clamp's gradient is the identity; physics.py); a scene
# may set its own (scenario.bounds_gradient: FluidPour).
bounds_gradient: ${oc.select:scenario.bounds_gradient,none}
# One normalised acceleration unit: gravity (g dt^2) or data (the training episodes' RMS
# per-step acceleration: the particles' with correspondence, else the moving shapes').
acceleration_unit: gravity
gravity_prior: false          # add the known gravity to the predicted acceleration (physics.py)
frame_stride: 1               # s: episode frames one model step spans (frames 0, s, 2s, ... are used)

network:
  _target_: intphys.dynamics.network.EncodePropagateDecode
  _partial_: true             # node_in / edge_in / out are filled in from the scene
  hidden: 150                 # Q_e, Q_v: 3-layer MLPs, 150 hidden; P_e, P_v: 150 out
  encoder_layers: 3
  steps: 2                    # L propagation steps (DPI-Net: 2)
  encoder_final_relu: true    # false: the encoders end linear (another architecture, network.py)
  layer_norm: false           # GNS-style LayerNorm on encodings, edge effects, node updates
  global_context: false       # a per-sample latent fed to every node update: reach across the whole graph in one step (network.py)
  zero_init_output: false     # the decoder's last layer starts at 0: an untrained model predicts no acceleration
  coarse_steps: 0             # K message-passing steps per step on a level of occupied cells (network.py); 0 = none

graph:
  delta_scale: 1.0            # x scenario.delta (the neighbour-threshold ablations)
  scale_delta_factor: 1.0     # x scenario.delta, set by coarse scales (conf/scale/*.yaml)
  max_neighbours: 32          # per receiver and edge kind (free->free, shape->free)
  # Reach of the shape->free edges, x the radius (physics.py: shape_radius); a scene may set
  # its own (scenario.shape_radius_scale: FluidPour).
  shape_radius_scale: ${oc.select:scenario.shape_radius_scale,1.0}
  shape_spacing: 0.5          # thin shape surface points to one per (x delta) voxel
  rigid_link_radius: 1.0      # x delta: rigid points chained closer than this are one body
  feature_clip: 100.0         # bound on normalised velocities in and out
  coarse_cell_scale: 2.0      # x delta: the cell size of the network's cell level (network.coarse_steps > 0)

loss:
  chamfer_weight: 1.0
  spacing_weight: 10.0        # the spacing loss (supplement 1.1): pairs closer than d_min; 0 = off
  d_min_factor: 0.5           # d_min = this x the training clouds' median neighbour distance (null: scenario.d_min)
  emd_weight: 0.0             # optional EMD term (exact, linear assignment)
  thin_targets: null          # thin each target material to the predicted count first: null (every point) | random | fps (losses.py)
  position_weight: 0.0        # needs correspondence (ground-truth-particle baseline)

# The LightningModule; the stage fills in the simulator, d_min, the loss weights and the
# optimizer / scheduler factories below.
module:
  _target_: intphys.dynamics.module.DynamicsModule
  observed_history: false     # free points start from observed velocities (needs source=particles)
  input_noise_m: 0.0          # random-walk noise on observed history in training (m/step)
  figure_steps: 4             # panels of the validation rollout figure

# The DataModule; the stage fills in the dataset, the clouds' folder, classes, materials,
# n_history, the shape thinning (graph.shape_spacing x delta), the seed and the frame stride.
data:
  _target_: intphys.dynamics.data.PointCloudDataModule
  source: inferred            # inferred | particles (ground-truth-particle baseline)
  horizon: 5                  # training rollout steps
  val_horizon: 10
  start_stride: 1             # spacing of rollout start frames
  burn_in: false              # start every window at frame 0, warm up to t0 without loss
  observed_windows: false     # with burn_in (particles): also every window from the simulator's state at t0
  rotate_z: false             # turn each training window by a random angle about the vertical (data.py)
  train_episodes: null        # train on this many training episodes, round-robin over settings (null: all)
  batch_size: 4
  max_particles: null         # cap for source=particles
  num_workers: 0

optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4

# Training epochs; null: the scene's own (scenario.dynamics_epochs, supplement 2.3).
# A scale may set one number for every scene.
epochs: null
max_time_s: null              # optional wall-clock cap on training (Lightning Timer): the model depends on the machine's speed
max_steps: null               # optional cap on optimizer steps: the same model on any machine (null: epochs decide)
# Exponential moving average of the weights (Lightning's EMAWeightAveraging), updated
# every optimizer step: validation, the probe and the checkpoints see the averaged
# weights. null: off (the weights of the last step).
ema_decay: null
# Clip the global norm of the gradient at this value before each optimizer step (Lightning's
# gradient_clip_val, for this stage only; it wins over trainer.gradient_clip_val). null: off.
# A scene may set its own (scenario.gradient_clip_val: FluidPour).
gradient_clip_val: ${oc.select:scenario.gradient_clip_val,null}
num_threads: null             # torch CPU threads during the stage (null: torch's default)
eval_horizon: null            # rollout length of the summary's test check (null: whole episode)
# What best.ckpt is chosen by: val/loss (the training loss on validation windows), or
# val/late_chamfer (the probe's whole-episode rollouts against the simulator's particles,
# late third; only for source=particles: a model learned without correspondence must not
# be selected with the particles). A one-step loss does not see a rollout drift.
checkpoint_metric: val/loss
