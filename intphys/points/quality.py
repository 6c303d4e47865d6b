"""Perception error: inferred clouds vs. the simulator's ground truth, per class.

Ground truth of a class is the simulator's particles of that class id (fluid, cubes,
grains) or, for a known shape (container, pusher), the points on its surface stored
in the episode. Both are cropped to the read-out grid (nothing outside it can be
inferred). Distance: ``intphys.shared.pointsets.chamfer_distance`` (symmetric, Euclidean,
metres: 0.5 * (mean nearest distance inferred->true + true->inferred)). Frames where
either side of a class is empty are skipped and counted.

Glossary: T frames, K inferred points of a frame, N true points of a frame.
"""

from __future__ import annotations

import numpy as np
import torch

from intphys.points.extract import Grid
from intphys.shared.episode import Episode
from intphys.shared.pointsets import chamfer_distance


def true_points(ep: Episode, classes: list[str], class_id: int, t: int) -> np.ndarray:
    """Ground-truth points (N, 3) of ``class_id`` at frame t (particles, else shape surface)."""
    name = classes[class_id]
    sel = ep.class_id == class_id
    if sel.any():
        return ep.positions[t][sel]
    if name in ep.shapes:
        return ep.shapes[name]["points"][t]
    return np.zeros((0, 3), np.float32)


def chamfer_by_class(clouds: list[tuple[np.ndarray, np.ndarray]], ep: Episode, classes: list[str],
                     grid: Grid) -> tuple[dict[str, list[float]], dict[str, int]]:
    """Per class name, the Chamfer distance of every frame where both sets are non-empty,
    and the number of frames skipped because exactly one side was empty.

    clouds: T pairs (points (K, 3), class_id (K,)).
    """
    out: dict[str, list[float]] = {}
    skips: dict[str, int] = {}
    for c in range(1, len(classes)):
        values, skipped = [], 0
        for t, (pts, cls) in enumerate(clouds):
            gt = true_points(ep, classes, c, t)
            gt = gt[grid.contains(gt)]
            inf = pts[cls == c]
            if len(gt) == 0 and len(inf) == 0:
                continue
            if len(gt) == 0 or len(inf) == 0:
                skipped += 1
                continue
            values.append(float(chamfer_distance(torch.from_numpy(inf).float(), torch.from_numpy(gt).float())))
        if values or skipped:
            out[classes[c]] = values
            skips[classes[c]] = skipped
    return out, skips
