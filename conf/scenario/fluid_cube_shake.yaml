# FluidCubeShake: a container holding liquid and 1-3 floating rigid cubes moves along
# a smooth random path in the horizontal plane. Cubes and liquid are two-way coupled.
name: fluid_cube_shake
# The class that builds its settings and episodes (intphys/generate/scenes/fluid_cube_shake.py).
scene:
  _target_: intphys.generate.scenes.FluidCubeShake
# Dynamics training epochs at scale=paper (supplement 2.3); dynamics.epochs overrides it.
dynamics_epochs: 30
unit_m: 0.2                     # metres per paper scene unit (Table 2, delta, d_min)
materials: [fluid, rigid]
shapes: [container]
classes: [background, fluid, cube, container]
cubes: true
quantities: [cube_position_error, fluid_in_container]   # what the evaluation measures, predicted vs simulator (intphys/evaluate/quantities.py)
fluid:
  particle_size_m: 0.007
  viscosity: 0.005
  rho: 1000.0
  stiffness: 15000.0            # see fluid_pour.yaml
  exponent: 7.0
  cfl: 0.4
cube:
  size: 0.2                     # paper units (4 cm); not given by the paper
  density_kg_m3: 500.0          # lighter than water: the cubes float
wall_m: 0.02
container_height: 0.6           # paper units; the paper does not give it
frame_dt: 0.0333333
settings:
  env1: {split: interpolate, container: [0.88, 0.88], cubes: 1, water: 2173}
  env2: {split: interpolate, container: [0.88, 1.32], cubes: 1, water: 3322}
  env3: {split: interpolate, container: [1.32, 0.88], cubes: 2, water: 3322}
  env4: {split: interpolate, container: [1.32, 1.32], cubes: 2, water: 4858}
  extrapolate: {split: extrapolate, container: [1.32, 1.32], cubes: 3, water: 4983}
# Arm range (cm, paper axes: Y up, fixed at 19.25). World: x = X + off_x, y = Z + off_y,
# container bottom z = Y + off_z.
arm:
  x_cm: [-3.25, 42.25]
  y_cm: [19.25, 19.25]
  z_cm: [-24.5, 24.0]
  offset_m: [0.0, 0.0, -0.1825]
  speed_m_s: [0.15, 0.35]       # mean speed of the smooth path
grid:
  resolution: 40
  extent: 63
  extent_unit: cm
  center_m: [0.195, 0.0, 0.315]
fps_ratio: 0.10
# The read-out share's factor at each scale (replaces scale.fps_ratio_factor there). At
# small scale 80 % cost 4x FluidPour's training step (about 240 points a sample); at 40 %
# the validation motion ratio was 0.68-1.27 over the last 10 epochs (docs/dynamics.md).
fps_ratio_factor: {small: 4.0}
delta: 0.15
d_min: 0.08
bounds_m: [[-0.25, -0.45, 0.0], [0.65, 0.45, 0.4]]
# Glass-like containers: opaque walls would hide the liquid inside from every view in
# most frames (the paper picks its 6 views to minimise occlusion). Opacity of each
# translucent class (1 = opaque); the mask shows the object seen through the glass.
render:
  opacity: {container: 0.4}
cameras:
  target_m: [0.195, 0.0, 0.05]
  radius_m: 0.9
  elevations_deg: [25, 50, 25, 50, 25, 75]
  azimuths_deg: [0, 60, 120, 180, 240, 300]
  fov_deg: 50
