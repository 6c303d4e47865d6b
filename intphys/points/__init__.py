"""Stage ``points``: labelled point clouds read out of the trained field.

``stage.run``, ``extract`` (grid, carving, threshold, labels, FPS), ``quality`` (Chamfer
of the clouds against the simulator's particles).
"""
