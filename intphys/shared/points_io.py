"""Inferred point clouds of one episode: variable size per frame, with class labels.

File ``<dataset>/points/<perception key>/<episode>.h5``::

    points   (P, 3) float32   all frames concatenated
    class_id (P,)   uint8     class id per point (dataset classes; never 0)
    offsets  (T+1,) int64     frame t is points[offsets[t]:offsets[t+1]]

Attributes: episode, perception_key, checkpoint, plus anything the writer adds.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from intphys.shared.episode import CorruptEpisodeError


def write_point_clouds(path: str | Path, clouds: list[tuple[np.ndarray, np.ndarray]], attrs: dict) -> Path:
    """Write per-frame ``(points (K_t, 3), class_id (K_t,))`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sizes = [len(p) for p, _ in clouds]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    pts = np.concatenate([p for p, _ in clouds]).astype(np.float32) if clouds else np.zeros((0, 3), np.float32)
    cls = np.concatenate([c for _, c in clouds]).astype(np.uint8) if clouds else np.zeros((0,), np.uint8)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.create_dataset("points", data=pts.reshape(-1, 3), compression="gzip")
        f.create_dataset("class_id", data=cls, compression="gzip")
        f.create_dataset("offsets", data=offsets)
        for k, v in attrs.items():
            f.attrs[k] = v if isinstance(v, (str, int, float, bool)) else json.dumps(v)
        f.attrs["complete"] = True
    os.replace(tmp, path)
    return path


def read_point_clouds(path: str | Path) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict]:
    """Inverse of ``write_point_clouds``: the per-frame clouds and the attributes."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if not f.attrs.get("complete", False):
                raise CorruptEpisodeError(f"point-cloud file {path} is incomplete")
            pts, cls, off = f["points"][()], f["class_id"][()], f["offsets"][()]
            attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
    except (OSError, KeyError) as e:
        raise CorruptEpisodeError(f"cannot read point-cloud file {path}: {e}") from e
    clouds = [(pts[off[t]:off[t + 1]], cls[off[t]:off[t + 1]]) for t in range(len(off) - 1)]
    return clouds, attrs
