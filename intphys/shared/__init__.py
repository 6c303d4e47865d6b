"""Stage-free modules every stage may use; this package imports no stage.

Formats (``episode``, ``points_io``, ``dataset``, ``keys``), cameras (``cameras``),
point-set operations (``pointsets``: Chamfer, EMD, spacing, FPS, voxel thinning),
materials (``materials``), the config (``config``: validation and derived lengths;
``compose``), the stage registry (``stages``), the Trainer factory and NaN guard
(``training``) and process settings (``runtime``).
"""
