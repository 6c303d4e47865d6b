"""Hand-built episodes for the evaluation tests (no files, no renders); imported by the tests here."""

from __future__ import annotations

import numpy as np

from intphys.shared.episode import Episode


def make_episode(positions: np.ndarray, class_id, classes: list[str], shapes: dict | None = None,
                 actions: np.ndarray | None = None, **attrs) -> Episode:
    """An in-memory episode: simulator particles ``positions (T, P, 3)`` of ``class_id (P,)``;
    ``shapes``: name -> pose (T, 7) (points: the pose's position, one per frame)."""
    positions = np.asarray(positions, np.float32)
    T = len(positions)
    none = np.zeros((0,), np.uint8)
    shape_data = {n: {"pose": np.asarray(p, np.float32), "points": np.asarray(p, np.float32)[:, None, :3]}
                  for n, p in (shapes or {}).items()}
    return Episode(none, none, none, np.eye(3)[None], np.eye(4)[None], positions, np.asarray(class_id, np.uint8),
                   shape_data, np.zeros((T, 4), np.float32) if actions is None else np.asarray(actions, np.float32),
                   {"classes": classes, "name": "hand_made", **attrs})


def still_pose(position, T: int) -> np.ndarray:
    """(T, 7) pose at ``position`` with the identity rotation."""
    pose = np.zeros((T, 7))
    pose[:, :3] = position
    pose[:, 3] = 1.0
    return pose
