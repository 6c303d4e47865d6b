"""The predicted rollouts of an evaluation, saved next to its report.

File ``<run dir>/eval/rollouts/<split>/<episode>.h5``, one group per method (``learned``,
``learned_bf16``, ``copy_last``, ...). Glossary: H rollout steps, N points::

    /<method>/points    (H, N, 3) float32   predicted cloud; points[k] is model step start_frame + 1 + k
                                            (episode frame (start_frame + 1 + k) x dynamics.frame_stride)
    /<method>/class_id  (N,)      uint8     dataset class id of each point (same order every step)

Attributes of each group: ``method``, ``episode``, ``split``, ``start_frame`` (0: every
rollout starts from frame 0). Plain h5py reads it::

    with h5py.File("eval/rollouts/test/env1_0001.h5") as f:
        pred = f["learned/points"][()]          # (H, N, 3)

or ``read_rollouts(path)`` -> {method: SavedRollout}. The simulator's frames to compare
with are in the episode file (``intphys.shared.episode``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np


@dataclass
class SavedRollout:
    """One method's rollout: points (H, N, 3) float32, class_id (N,) uint8."""

    method: str
    episode: str
    split: str
    start_frame: int
    points: np.ndarray
    class_id: np.ndarray


def write_rollouts(path: str | Path, episode: str, split: str,
                   rollouts: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> Path:
    """Write ``{method: (points (H, N, 3), class_id (N,))}`` of one episode atomically."""
    path = Path(path)
    rollouts = {m: (np.asarray(p), np.asarray(c)) for m, (p, c) in rollouts.items()}
    for method, (points, class_id) in rollouts.items():
        if points.ndim != 3 or points.shape[2] != 3 or class_id.shape != (points.shape[1],):
            raise ValueError(f"{method}: points must be (H, N, 3) with class_id (N,); "
                             f"got {points.shape} and {class_id.shape}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with h5py.File(tmp, "w") as f:
        for method, (points, class_id) in rollouts.items():
            g = f.create_group(method)
            g.create_dataset("points", data=points.astype(np.float32), compression="gzip")
            g.create_dataset("class_id", data=class_id.astype(np.uint8))
            g.attrs.update({"method": method, "episode": episode, "split": split, "start_frame": 0})
    os.replace(tmp, path)
    return path


def read_rollouts(path: str | Path) -> dict[str, SavedRollout]:
    """Every method's rollout in a file written by ``write_rollouts``."""
    with h5py.File(path, "r") as f:
        return {name: SavedRollout(str(g.attrs["method"]), str(g.attrs["episode"]), str(g.attrs["split"]),
                                   int(g.attrs["start_frame"]), g["points"][()], g["class_id"][()])
                for name, g in f.items()}
