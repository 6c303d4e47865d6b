"""Graph dynamics learned from point clouds without correspondence.

Layers (one job each): ``graph`` (radius graphs, components), ``network`` (generic
encode-propagate-decode), ``rigid`` (rigid-body projection), ``physics`` (features,
normalisation, integration, rollout: ``ParticleSimulator``), ``losses`` (rollout loss),
``module`` (``DynamicsModule``), ``stage`` (``run``), ``inference``
(``load_dynamics`` and ``rollout``: the evaluation's API), ``figures``.
"""
