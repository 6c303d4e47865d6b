"""Stage ``evaluate``: rollouts of every method scored against the simulator's particles.

``stage.run``, ``rollouts`` (one method's rollout and its per-step errors), ``motion``
(motion ratio, centroid error, late and density-matched Chamfer, perception floor),
``quantities`` (each scene's physical quantity), ``report``, ``plots``,
``rollout_files``.
"""
