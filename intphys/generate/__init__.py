"""Stage ``generate``: simulate the scenes, render six views per frame, store HDF5 episodes.

``stage.run`` (the engine in a child process), ``episodes`` (the dataset loop, checks,
resume), ``scenes`` (one class per scene: its settings and episodes), ``actions`` (container / pusher motion),
``engine`` (Genesis), ``analytic`` (a physics-free stand-in for tests), ``geometry``,
``stability`` (per-episode checks), ``raycast`` (the renderer),
``synthetic`` (a tiny analytic dataset for tests and benchmarks).
"""
