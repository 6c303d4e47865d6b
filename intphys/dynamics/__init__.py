"""Stage ``dynamics``: a graph dynamics model learned from point clouds without correspondence.

Layers (one job each): ``data`` (rollout windows: the DataModule), ``graph`` (radius
graphs, components), ``network`` (generic encode-propagate-decode), ``rigid``
(rigid-body projection), ``physics`` (features, normalisation, integration, rollout:
``ParticleSimulator``), ``losses`` (rollout loss), ``module`` (``DynamicsModule``),
``probe`` (the training curve), ``stage`` (``run``), ``inference`` (``load_dynamics`` and
``rollout``: the evaluation's API), ``copy_last`` (the no-motion baseline), ``figures``.
"""
