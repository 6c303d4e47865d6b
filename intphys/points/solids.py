"""Known solids: which read-out grid points lie inside a known shape's walls.

The containers and the pusher are known shapes: the dynamics model is given their states,
and the scene class that built them (``scenario.scene``) knows their boxes. Free matter
cannot occupy a solid, yet a read-out labels such voxels as liquid: a glass wall or floor
seen with the liquid behind (or above) it takes the liquid's class in every view
(``intphys.generate.raycast`` gives a glass pixel the class of what lies behind it), and
at small scale FluidPour's target has a 4.2 cm floor, almost two voxels of 2.3 cm, under
a thin pool. ``perception.readout.carve_known_solids`` drops the free-matter points
inside a solid (``PointExtractor``'s step 4b); ``solid_masks`` gives, per frame, the grid
points to drop. Off by default: on FluidPour the clouds' poured fraction got worse with it
(docs/perception.md, "Liquid in the glass floor").

Glossary: T frames, G grid points, B boxes of one shape.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from intphys.generate.geometry import inside_boxes
from intphys.generate.scenes import make_scene


def shape_boxes(cfg: DictConfig, setting: str) -> dict[str, np.ndarray]:
    """Boxes ``(B, 2, 3)`` (centre, half size; the shape's local frame, the one its stored
    pose places) of every known shape of ``setting``, as the scene class builds them at
    ``cfg.scale``: the boxes the simulator collided the matter with."""
    spec = make_scene(cfg.scenario).build_setting(cfg.scale, setting)
    return {s.name: np.asarray(s.boxes, dtype=np.float64) for s in spec.shapes}


def solid_masks(points: np.ndarray, boxes: dict[str, np.ndarray], poses: dict[str, np.ndarray]) -> np.ndarray:
    """(T, G) bool: grid ``points (G, 3)`` inside a known solid at each frame; ``boxes``
    per shape ``(B, 2, 3)``, ``poses`` per shape ``(T, 7)``. A shape without a pose is an
    error naming it (the episode and the scene disagree on the shapes)."""
    missing = sorted(set(boxes) - set(poses))
    if missing:
        raise ValueError(f"known shapes {missing} have boxes in the scene but no poses in the episode "
                         f"(poses for {sorted(poses)})")
    T = len(next(iter(poses.values()))) if poses else 0
    out = np.zeros((T, len(points)), dtype=bool)
    for name, b in boxes.items():
        pose = np.asarray(poses[name], dtype=np.float64)
        for t in range(T):
            out[t] |= inside_boxes(points, b, pose[t])
    return out
