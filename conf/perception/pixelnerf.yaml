# Image-conditional NeRF (pixelNeRF) and the point read-out. Values here are the
# supplement's (scale=paper); conf/scale/{tiny,small}.yaml shrink them under `perception:`.
# Sizes that come from the data or the scene are not written here: the field's input
# width is the encoder's output, the scene box is scenario.bounds_m + the read-out grid,
# the grid is scenario.grid x scale.grid_resolution_factor, the classes are the dataset's.
name: pixelnerf

encoder:
  _target_: intphys.perception.encoder.PyramidEncoder
  backbone: resnet34
  n_layers: 4                  # maps before the first 4 pooling layers, upsampled, concatenated
  weights: ${paths.encoder_weights}   # local ImageNet state_dict file, or null = random init

field:
  _target_: intphys.perception.field.ConditionedField
  width: 512
  n_blocks: 5
  combine_layer: 0             # average pixel features over views before the trunk (see field.py)
  n_freqs: 6
  n_dir_freqs: 2
  density_scale: 1000.0        # sigma [1/m] = softplus(raw + bias) * scale: reaches 0.99 occupancy fast
  density_bias: -6.9           # starts at sigma = 1/m (almost transparent)

renderer:
  _target_: intphys.perception.renderer.VolumeRenderer
  n_samples: 64                # per ray (paper)
  n_fine: 0                    # optional importance samples, 0 = off
  background: [1.0, 1.0, 1.0]
  sigma_max: 1.0e6
  chunk_rays: 4096
  n_probe: 128                 # hull probes per ray

# The LightningModule; the stage fills in encoder, field, renderer, the optimizer and
# scheduler factories, the reference colour and the read-out voxel.
module:
  _target_: intphys.perception.module.PerceptionModule
  rgb_weight: 1.0
  mask_weight: 0.1             # opacity vs. mask BCE: a sharp density field (module.py says why)
  occupancy_weight: 0.1        # one-voxel occupancy -> 0 before / 1 behind the surface (module.py)
  occupancy_solid_weight: 0.3
  hull: true                   # samples only inside the source masks' visual hull (renderer.py)
  hull_dilate_px: 1

optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4

scheduler:
  _target_: torch.optim.lr_scheduler.ReduceLROnPlateau
  _partial_: true
  mode: min
  factor: 0.2                  # lr x 0.2 ...
  patience: 3                  # ... after 3 epochs without validation improvement

# The DataModule; the stage fills in the dataset and the seed.
data:
  _target_: intphys.perception.data.MultiViewDataModule
  frames_per_batch: 32         # ray batch 1024 x 32 = rays_per_frame x frames_per_batch
  rays_per_frame: 1024
  n_source: 5                  # source views per training item (of V); the read-out uses all
  fg_fraction: 0.5
  train_frames_per_epoch: null # null = every training frame once per epoch
  val_frames: 64
  val_rays: 1024
  frame_stride: 1
  preload: false
  num_workers: 4

train:
  max_epochs: 30
  max_steps: null              # optional cap on optimizer steps (null: the epochs decide), as dynamics.max_steps

# Point read-out (stage=points). Not part of the perception cache key.
readout:
  threshold: 0.99              # occupancy = 1 - exp(-sigma * voxel) > threshold
  carve: true                  # query the field only where the masks of all views allow
  dilate_px: 1
  occluder_threshold: 0.99     # voxels this opaque hide what is behind them when labelling (any scale)
  # Views a grid point must fall inside: a point in one image only is carved by one
  # silhouette (an unbounded cone); at small scale 2 cut the FPS-thinned error of the
  # cubes and grains 3-4x (docs/perception.md).
  min_views: 2
  # Same-class grid neighbours (of 26) a labelled point needs to be kept; 0 keeps every
  # point. FPS keeps stray voxels first (extract.py).
  min_neighbours: 0
  # Carve through glass: a pixel of a translucent shape (scenario.render.opacity < 1) counts
  # as background in step 2 of the read-out (intphys/points/extract.py); a scene may set its
  # own (scenario.see_through_glass: FluidPour).
  see_through_glass: ${oc.select:scenario.see_through_glass,false}
  # Drop the points labelled as free matter that lie inside a known shape's walls (their
  # boxes from the scene class, their poses from the episode; intphys/points/solids.py):
  # a glass floor under the liquid takes the liquid's label. Off: on FluidPour it emptied
  # the floor but raised the clouds' own poured-fraction error 0.126 -> 0.286 (test) and
  # the fluid's Chamfer 0.0223 -> 0.0234 m (validation; docs/perception.md). A scene may
  # set its own (scenario.carve_known_solids).
  carve_known_solids: ${oc.select:scenario.carve_known_solids,false}
  block: 65536                 # points per field call
  frames_per_encode: 8
