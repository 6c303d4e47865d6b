# @package _global_
defaults:
  # Cosine decay of the learning rate over the step budget, 3e-4 -> 3e-5 (a plateau rule in
  # epochs stopped the learning within a minute: epochs last seconds here). At a constant
  # rate the models ended their 840 steps swinging from epoch to epoch; decayed, the
  # validation late Chamfer fell on FluidCubeShake and GranularPush (FluidPour: unchanged)
  # and the test late Chamfer in every scene (FluidPour 0.84x -> 0.74x copy-last's,
  # FluidCubeShake 0.44x -> 0.39x, GranularPush 0.66x -> 0.60x; docs/dynamics.md,
  # "The learning rate decays").
  - override /dynamics/scheduler: cosine
  - _self_

# The default run on a laptop CPU: minutes. Particle counts x 1/8 (particle size x 2).
scale:
  name: small
  trajectories_per_setting: ${oc.select:scenario.trajectories_per_setting.small,4}   # a scene may set its own
  frames: 48
  views: 6
  resolution: 64
  particle_count_factor: 0.125
  substep_factor: 1.0
  # Points sampled on each known shape's surface (inner and outer faces): 96 left the
  # container walls 3-5 cm apart, coarser than the 14 mm liquid they hold.
  shape_points: 384
  grid_resolution_factor: 0.6
  # x scenario.fps_ratio (FluidPour 5 % -> 40 %, FluidCubeShake 10 % -> 40 %, GranularPush
  # 10 % -> 40 %): the 0.6x grid has about a fifth of the paper's cells, and at 5 % FluidPour
  # kept 13-35 points with 6.9 neighbours, too few to carry a pour; at 40 %: a few hundred
  # (docs/dynamics.md). FluidCubeShake at 80 % had ~240 points a sample, a training step 4x
  # FluidPour's: 216 steps in 240 s and a validation motion ratio of 0.43; at 40 %: 696 steps,
  # 0.68-1.27 over the last 10 epochs (docs/evaluation.md). GranularPush at 80 % (settled
  # piles) held 34-1300 grain points a frame and a step took 3.5 s, 840 steps about 50 minutes;
  # at 40 %: 17-650 points, 0.67 s a step, validation motion ratio 1.2-1.4 and late Chamfer
  # about half copy-last's from step 400 (docs/dynamics.md, "GranularPush's cloud size").
  fps_ratio_factor: 8.0         # a scene may set its own (scenario.fps_ratio_factor.small: FluidCubeShake, GranularPush 4)
  gt_max_particles: 300          # particles per episode of the ground-truth-particle baseline
perception:
  field:
    width: 128
    n_blocks: 3
  renderer:
    n_samples: 32
  optimizer:
    lr: 5.0e-4                  # a 3-minute run: 5x the paper's rate
  data:
    frames_per_batch: 4
    rays_per_frame: 512
    train_frames_per_epoch: 160
    val_frames: 16
    val_rays: 512
    preload: true
    num_workers: 0
  train:
    max_epochs: 5               # 200 steps: about 3 minutes on 2 cores
    max_steps: null
  readout:
    frames_per_encode: 16
    # A 3-minute NeRF is less sharp than the paper's: at 0.99 GranularPush had 27 empty
    # frames. On the validation split 0.9 lowered the FPS-thinned Chamfer error of every
    # free material (fluid_pour 0.053 -> 0.048 m, fluid_cube_shake fluid 0.119 -> 0.106,
    # cube 0.084 -> 0.083, granular_push 0.228 -> 0.103; the sweep: docs/perception.md).
    threshold: 0.9
dynamics:
  graph:
    # Coarser scales have fewer, coarser points: the paper's delta would leave most points
    # without neighbours (supplement 2.2 picks delta for 20-30), so it is doubled here
    # (a factor of its own: the delta ablations still scale it by their delta_scale).
    scale_delta_factor: 2.0
    # 20 nearest senders per kind: 31-34 neighbours per point measured in training at
    # this scale (paper: 20-30). The cap sets the cost: on 648 particles a training step
    # took 1.30 s with 32 and 0.84 s with 16 (one thread).
    max_neighbours: 20
  # One model step spans 4 frames (0.13 s): per frame the liquid moves less than the
  # inferred clouds' own error (a Chamfer loss against them preferred copy-last over the
  # simulator's future for 8-12 frames); 4 frames a step gives the rollouts a quarter of
  # the steps, so training and evaluation cost less per episode (docs/dynamics.md).
  frame_stride: 4
  data:
    horizon: 3                  # model steps (12 frames) with a loss; 8 gave half the steps in 240 s and swung more
    val_horizon: 11             # validation rolls the whole 48-frame episode out
    start_stride: 1
    burn_in: true               # windows start at frame 0 (at rest), warm up to t0
  loss:
    # Exact EMD (each predicted point matched to its own target) beside Chamfer: Chamfer
    # alone let the static spurious points in the target container "explain" the poured
    # liquid; on the validation split EMD took the motion ratio from ~0 to 0.6-0.9.
    emd_weight: 1.0
  optimizer:
    lr: 3.0e-4                  # 1e-3 swung the motion ratio between -0.7 and 0.3 from epoch to epoch
  # A budget of optimizer steps, the same for every scene and method (one exception below),
  # so a run trains the same model on any machine. It was 240 s of wall clock (Lightning Timer): on the
  # 2-core machine of 2026-12-15 FluidPour made 837 steps in them and poured (validation
  # motion ratio 0.7-1.0); on one 2.6x slower (2026-12-16) the same 240 s bought 319 steps
  # and a model that did not (0.09; docs/dynamics.md, "Budget"). 840 keeps the first.
  # A scene may give a baseline its own budget here, scenario.<baseline>.max_steps.small
  # (GranularPush's oracle: scenario.gt_particles.max_steps); a command-line
  # dynamics.max_steps still wins.
  epochs: 200                   # only bounds the steps: the step budget ends first
  max_steps: ${oc.select:scenario.${baseline.name}.max_steps.small,840}
  max_time_s: null
  num_threads: 2                # hundreds of points per cloud now: the second core pays
