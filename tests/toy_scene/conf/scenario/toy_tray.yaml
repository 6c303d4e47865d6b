# A toy scene for tests: a tray slides along x with grains on it (tests/toy_scene/tray.py).
name: toy_tray
scene:
  _target_: tray.Tray
dynamics_epochs: 2
unit_m: 0.1
materials: [granular]
shapes: [tray]
classes: [background, granular, tray]
cubes: false
quantities: []
granular:
  particle_size_m: 0.01
tray_m: [0.2, 0.2, 0.04]        # inner size of the tray
speed_m_s: [0.1, 0.3]
frame_dt: 0.0333333
settings:
  env1: {split: interpolate, grains: 1200}
  env2: {split: interpolate, grains: 1600}
  extrapolate: {split: extrapolate, grains: 2000}
grid:
  resolution: 40
  extent: 5
  extent_unit: paper
  center_m: [0.05, 0.0, 0.1]
fps_ratio: 0.3
delta: 0.3
d_min: 0.05
bounds_m: [[-0.3, -0.3, 0.0], [0.4, 0.3, 0.3]]
cameras:
  target_m: [0.05, 0.0, 0.03]
  radius_m: 0.6
  elevations_deg: [30, 55, 30, 55, 30, 80]
  azimuths_deg: [0, 60, 120, 180, 240, 300]
  fov_deg: 50
