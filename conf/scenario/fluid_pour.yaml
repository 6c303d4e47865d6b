# FluidPour: a kinematic "arm" tilts a source container back and forth above a
# target container and pours liquid into it. Physical facts of the scene only.
name: fluid_pour
# The class that builds its settings and episodes (intphys/generate/scenes/fluid_pour.py).
scene:
  _target_: intphys.generate.scenes.FluidPour
# Dynamics training epochs at scale=paper (supplement 2.3); dynamics.epochs overrides it.
dynamics_epochs: 20
# Metres per paper scene unit: Table 2's sizes, delta and d_min are multiplied by it.
# Quantities the paper states in centimetres (arm ranges, point grid extent) are real cm.
unit_m: 0.2
materials: [fluid]              # free matter the dynamics model predicts
shapes: [source_container, target_container]   # known (actuated or static) shapes
classes: [background, fluid, source_container, target_container]   # mask ids 0..3
cubes: false
quantities: [poured_fraction]   # what the evaluation measures, predicted vs simulator (intphys/evaluate/quantities.py)
fluid:
  particle_size_m: 0.007        # at scale=paper; smaller scales coarsen it
  viscosity: 0.005
  rho: 1000.0
  # WCSPH equation of state. 15000 (Genesis: 50000) gives a sound speed of ~10 m/s, ~5x the
  # fastest flow here, so density errors stay ~4 % while the CFL substep is 1.9x longer.
  stiffness: 15000.0
  exponent: 7.0
  # 0.2, half the other scenes' value: the tilting container's walls move fast, and at
  # 0.4 a fifth of the liquid leaked at its corners and splashed onto the table (5 test
  # episodes: poured 0.40 median, 0.20 on the table; at 0.2: 0.49 and 0.08).
  cfl: 0.2
wall_m: 0.02                    # container wall thickness (1 cm leaked 3.9 % of SPH liquid)
frame_dt: 0.0333333             # 30 frames per second
# Table 2. Sizes in paper units (X, Y width/depth; Z height); water = particle count.
settings:
  env1: {split: interpolate, source: [0.53, 0.53, 1.24], target: [1.35, 1.35, 0.74], water: 5125}
  env2: {split: interpolate, source: [0.53, 0.81, 1.24], target: [1.35, 1.35, 0.74], water: 5125}
  env3: {split: interpolate, source: [0.81, 0.53, 1.24], target: [1.35, 1.35, 0.74], water: 6125}
  env4: {split: interpolate, source: [0.81, 0.81, 1.24], target: [1.35, 1.35, 0.74], water: 5375}
  extrapolate: {split: extrapolate, source: [0.81, 0.81, 1.24], target: [1.35, 1.35, 0.74], water: 7625}
# Arm ranges of the supplement (cm, paper axes: Y up). arm_offset_m maps them into the
# world frame (z up): x = X + off_x, y = Z + off_y, z = Y + off_z (source container centre).
arm:
  x_cm: [-29.11, -12.66]
  y_cm: [42.0, 60.0]
  z_cm: [-7.78, 7.78]
  offset_m: [0.0, 0.0, 0.0]        # the paper's ranges as given: the stream lands in the target
  # Tilt about the world y axis, towards +x. The first leg pours (upright -> pour_deg),
  # then the container rocks back (rock_deg) and forth (pour_deg) without standing up again,
  # so the liquid keeps leaving it: with the earlier 0-57 deg back legs, 45-110 deg/s and
  # a 10 cm x offset only a median 10 % of the liquid reached the target in a 48-frame
  # episode (docs/simulation.md gives the measured poured fraction now).
  pour_deg: [100.0, 120.0]
  rock_deg: [80.0, 95.0]
  tilt_speed_deg_s: [100.0, 160.0]
# Point-cloud read-out grid (paper: 40^3 over a 55 cm cube at the table's centre).
grid:
  resolution: 40
  extent: 55
  extent_unit: cm
  center_m: [-0.03, 0.0, 0.275]
# The paper's share. At small scale (x 8 = 40 %), 0.1 was better on validation in all three
# seeds (late Chamfer 0.0661/0.0641/0.0643 against 0.0757/0.0742/0.0724 m), level on test
# and extrapolate within the seed spread, at 2.2x the step and training time: kept at 0.05
# (experiments/README.md, "tradeoff candidates over three seeds").
fps_ratio: 0.05
delta: 0.2                      # neighbour radius, paper units
d_min: 0.08                     # spacing-loss threshold, paper units
bounds_m: [[-0.45, -0.45, 0.0], [0.45, 0.45, 0.8]]   # simulation domain
# Glass-like containers: opaque walls would hide the liquid inside from every view in
# most frames (the paper picks its 6 views to minimise occlusion). Opacity of each
# translucent class (1 = opaque); the mask shows the object seen through the glass.
render:
  opacity: {source_container: 0.4, target_container: 0.4}
# The read-out carves through the glass (perception.readout.see_through_glass): by default the
# target's inside read as liquid (23 % of its fluid points near a particle; 48 % with it). A
# model trained on those clouds let the liquid fall through the target's floor: it lands at
# 37 cm a model step, so the shape edges reach 5 radii (40 cm) to see the floor a step ahead.
# Both together, validation late Chamfer 0.0811 +- 0.0034 -> 0.0749 +- 0.0036 over 3 seeds
# (lower in each); test 0.53 x copy-last's from the same clouds, but higher in metres
# (docs/dynamics.md, "The target's floor").
see_through_glass: true
shape_radius_scale: 5
# Liquid that falls through the target's floor lands on the table, where the clamp into the
# bounds stops it and, by default, passes the loss no gradient along z: the model is never
# told it went too low. The straight-through clamp passes it (docs/dynamics.md, "The
# target's floor, straight through"): validation late Chamfer 0.0822 -> 0.0796 over 3 seeds
# (lower or level in each), test poured-fraction error 0.238 -> 0.167, and no seed left with
# the target drained (seed 0: 0.68 x copy-last's -> 0.20 x).
bounds_gradient: straight_through
# One seed in three blew up early in training (validation loss 12.6 at epoch 4, where the
# others stay under 0.7) and never caught up within the 840 steps: gradient norms are
# heavy-tailed (median 21, 99th percentile 346 over the first 100 steps, 8-13 later), so
# the clip at 20 cuts the spikes and little else. Over 3 seeds on the same clouds,
# validation late Chamfer (last 10 epochs) 0.0885 -> 0.0742, validation poured-fraction
# error 0.182 -> 0.104, test 0.55/0.26/0.38 x copy-last's -> 0.24/0.21/0.39 x
# (docs/dynamics.md, "Clipping the gradient"). Read by dynamics.gradient_clip_val.
gradient_clip_val: 20         # an integer, as the measured models were keyed (20.0 makes another key)
cameras:
  target_m: [-0.03, 0.0, 0.25]
  radius_m: 0.95
  elevations_deg: [25, 50, 25, 50, 25, 75]
  azimuths_deg: [0, 60, 120, 180, 240, 300]
  fov_deg: 50
