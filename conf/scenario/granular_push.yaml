# GranularPush: a flat pusher, perpendicular to its motion, sweeps a granular pile
# in straight lines from a random start to a random end point on the table.
name: granular_push
# The class that builds its settings and episodes (intphys/generate/scenes/granular_push.py).
scene:
  _target_: intphys.generate.scenes.GranularPush
# Dynamics training epochs at scale=paper (supplement 2.3); dynamics.epochs overrides it.
dynamics_epochs: 40
# Metres per paper unit. The paper gives no real-world size for this scene ("we ignore
# the specific number ... no robot arm as reference"), so its grid extent (6) is read in
# paper units too: 6 x 0.07 m = 42 cm of table.
unit_m: 0.07
materials: [granular]
shapes: [pusher]
classes: [background, granular, pusher]
cubes: false
quantities: [push_displacement]   # what the evaluation measures, predicted vs simulator (intphys/evaluate/quantities.py)
granular:
  particle_size_m: 0.006
  grid_density: 106.7           # MPM grid cells per metre
  # The table's Coulomb friction with the grains (Genesis's coupling friction) is
  # Genesis's 0.1 unless floor_friction is set here. At 0.1 a settled pile slides apart on
  # its base into a sheet and its grains clump column by column; 0.5 (dry sand on wood)
  # keeps a mound (python -m experiments.pile_settling, docs/simulation.md, "The table's
  # friction"). It stays unset until the learned model's cloud size is tuned for mounds:
  # with 0.5 the inferred clouds held 1355-6317 points a frame at fps_ratio 0.10.
pusher:
  width: 3.0                    # paper units (21 cm)
  height: 1.0
  thickness: 0.15
  speed_m_s: 0.15
frame_dt: 0.0333333
# Frames the pile settles, pusher still, before frame 0 (generate.settle_frames, 5, for the
# other scenes): after 5 the small-scale piles were still falling at frame 0 (grains 2.8
# mm/frame down, 5.7-8.8 mm/frame in all), so a rollout from zero history, which assumes
# matter at rest, started wrong (docs/simulation.md).
settle_frames: 20
# The ground-truth-particle baseline (conf/baseline/gt_particles.yaml) trains on burn-in
# windows here: from frame 0, at rest, rolled out on its own predictions to t0, then 3
# steps with a loss. From observed history at any frame it learned that grains keep
# moving, not that the pusher starts them: from rest it moved the grains within 2 cm of
# the pusher 4.5 mm a step against the simulator's 21, and its rollouts let it pass through
# the pile (test motion ratio 0.21). Burn-in: 0.83, late Chamfer 0.78x copy-last's
# instead of 1.05x (docs/dynamics.md, "The oracle on GranularPush").
#
# It also gets a per-sample context latent in every node update
# (dynamics.network.global_context): the settled pile slides on the table as a whole
# (93-100 % of a test episode's grains move more than 2 cm), and in one model step from rest
# messages along 2.1 cm edges reached only the grains within 2 cm of the plate. With it
# the validation motion ratio went 0.87 -> 0.99 and late Chamfer 0.0144 -> 0.0138 (last 10
# epochs), the test push-displacement error 0.052 -> 0.010 m (docs/dynamics.md, "A context
# latent"). The learned model keeps it off: there it did not help (validation 0.0199 ->
# 0.0225).
#
# And a level of occupied 4.2 cm cells (2 delta) with 2 message-passing steps per
# propagation step (dynamics.network.coarse_steps): the latent moves every grain alike,
# the cells carry a push only as far as the pile reaches. Validation late Chamfer 0.72x ->
# 0.64x copy-last's (last 10 epochs, seed 0; the best of five cell levels, docs/dynamics.md,
# "A level of cells"); test 0.82x -> 0.74x, extrapolate 0.73x -> 0.67x. Cells without the
# latent: 0.79x. The learned model keeps both off (cells: validation 0.72x -> 0.87x, seed 2).
#
# And twice the small scale's step budget (conf/scale/small.yaml reads max_steps.small):
# on 27 training episodes its validation score still falls at 840 steps. With 1680, over
# seeds 0-2: best validation late Chamfer 0.61-0.65x -> 0.56-0.58x copy-last's, test
# 0.55-0.57x -> 0.505-0.535x, extrapolate 0.67-0.70x -> 0.63-0.66x; 28 min of training on
# one thread instead of 14 (docs/dynamics.md, "Twice the steps for the oracle").
# And 3360 (four times the scale's): the validation score still fell at 1680. Over seeds
# 0-2: best validation late Chamfer 0.56-0.58x -> 0.50-0.53x copy-last's, test
# 0.505-0.535x -> 0.447-0.480x, extrapolate 0.63-0.66x -> 0.605-0.635x; 52-55 min of
# training on one thread (docs/dynamics.md, "Four times the steps, or a wider network").
# At the same cost a 256-wide network at 1680 steps did less (seed 0: validation 0.54x,
# test 0.470x, against 0.51x and 0.447x).
gt_particles:
  burn_in: true
  horizon: 3
  global_context: true
  coarse_steps: 2
  coarse_cell_scale: 2.0
  max_steps: {small: 3360}
# Trajectories per setting at each scale (replaces scale.trajectories_per_setting there).
# At small scale the scale's 4 left 10 training episodes, and the oracle's validation score
# stopped improving after 600 of its 840 steps whatever its network. With 10 (27 training,
# 5 validation, 8 test, 10 extrapolate episodes; 9.7 min of generation on 2 cores against
# about 4) the same oracle recipe, measured on the same test episodes: test late Chamfer
# 0.62x -> 0.55x copy-last's, extrapolate 0.73x -> 0.67x (seed 0; docs/dynamics.md, "More
# episodes"). Our learned model on them: test 0.43x, extrapolate 0.60x (seed 0).
trajectories_per_setting: {small: 10}
settings:
  env1: {split: interpolate, grains: 2197}
  env2: {split: interpolate, grains: 4032}
  env3: {split: interpolate, grains: 5832}
  env4: {split: interpolate, grains: 9261}
  extrapolate: {split: extrapolate, grains: 12167}
pile_offset_m: 0.05             # the pile's centre is uniform in +-this around the table centre
push_length_m: [0.08, 0.16]
grid:
  resolution: 70
  extent: 6
  extent_unit: paper
  center_m: [0.0, 0.0, 0.21]
fps_ratio: 0.10
# The read-out share's factor at each scale (replaces scale.fps_ratio_factor there). At
# small scale 80 % gave 34-1300 grain points a frame on the settled piles and a training
# step took 3.5 s (the exact EMD's assignment); 40 %: 17-650 points, 0.67 s (docs/dynamics.md).
fps_ratio_factor: {small: 4.0}
delta: 0.15
d_min: 0.08
bounds_m: [[-0.35, -0.35, 0.0], [0.35, 0.35, 0.25]]
cameras:
  target_m: [0.0, 0.0, 0.03]
  radius_m: 0.6
  elevations_deg: [30, 55, 30, 55, 30, 80]
  azimuths_deg: [0, 60, 120, 180, 240, 300]
  fov_deg: 50
