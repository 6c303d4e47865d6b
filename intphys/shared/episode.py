"""One trajectory per HDF5 file: reading, writing (atomic) and validation.

Glossary: T frames, V views, H×W image size, N simulator particles, M points on
one actuated shape's surface, A action size.

Layout (see docs/data.md):

    /images                 (T, V, H, W, 3) uint8   RGB
    /masks                  (T, V, H, W)    uint8   class id per pixel, 0 = background
    /depth                  (T, V, H, W)    float32 metres along the camera's +z, 0 = no hit
    /cameras/intrinsics     (V, 3, 3)       float32 pinhole K (pixels)
    /cameras/extrinsics     (V, 4, 4)       float32 world -> camera (OpenCV: x right, y down, z forward)
    /particles/positions    (T, N, 3)       float32 simulator particles (evaluation only)
    /particles/class_id     (N,)            uint8   class id of each particle
    /shapes/<name>/pose     (T, 7)          float32 position (3) + quaternion wxyz (4)
    /shapes/<name>/points   (T, M, 3)       float32 points on the shape's surface
    /actions                (T, A)          float32 scenario-specific action per frame

Attributes: scenario, setting, split, seed, dt, generator_version, unit_m,
classes (JSON list, index = class id), params (JSON), sim (JSON: solver settings,
stability report, wall time).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

GENERATOR_VERSION = "2"   # 2: FluidPour pours, then rocks (sim/actions.py)
COMPLETE_ATTR = "complete"


class CorruptEpisodeError(RuntimeError):
    """An episode file is missing, truncated, unreadable or incomplete."""


@dataclass
class Episode:
    """In-memory episode. Arrays follow the module layout (shapes in the module docstring)."""

    images: np.ndarray
    masks: np.ndarray
    depth: np.ndarray
    intrinsics: np.ndarray
    extrinsics: np.ndarray
    positions: np.ndarray
    class_id: np.ndarray
    shapes: dict[str, dict[str, np.ndarray]]
    actions: np.ndarray
    attrs: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def classes(self) -> list[str]:
        return list(self.attrs["classes"])


_JSON_ATTRS = ("classes", "params", "sim")


def write_episode(path: str | Path, ep: Episode, compression_level: int = 4) -> Path:
    """Write ``ep`` to ``path`` atomically: a temporary file, then a rename.

    A crash mid-write leaves only ``<path>.tmp``, which readers never open and the
    generator overwrites on resume.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    kw = dict(compression="gzip", compression_opts=compression_level, shuffle=True)
    with h5py.File(tmp, "w") as f:
        # One frame per chunk: datasets are read frame by frame.
        f.create_dataset("images", data=ep.images, chunks=(1, *ep.images.shape[1:]), **kw)
        f.create_dataset("masks", data=ep.masks, chunks=(1, *ep.masks.shape[1:]), **kw)
        f.create_dataset("depth", data=ep.depth.astype(np.float32), chunks=(1, *ep.depth.shape[1:]), **kw)
        cams = f.create_group("cameras")
        cams.create_dataset("intrinsics", data=ep.intrinsics.astype(np.float32))
        cams.create_dataset("extrinsics", data=ep.extrinsics.astype(np.float32))
        parts = f.create_group("particles")
        parts.create_dataset("positions", data=ep.positions.astype(np.float32), chunks=(1, *ep.positions.shape[1:]), **kw)
        parts.create_dataset("class_id", data=ep.class_id.astype(np.uint8))
        shapes = f.create_group("shapes")
        for name, s in ep.shapes.items():
            g = shapes.create_group(name)
            g.create_dataset("pose", data=s["pose"].astype(np.float32))
            g.create_dataset("points", data=s["points"].astype(np.float32), chunks=(1, *s["points"].shape[1:]), **kw)
        f.create_dataset("actions", data=ep.actions.astype(np.float32))
        for k, v in ep.attrs.items():
            f.attrs[k] = json.dumps(v) if k in _JSON_ATTRS else v
        f.attrs["n_frames"] = ep.n_frames
        f.attrs["generator_version"] = GENERATOR_VERSION
        f.attrs[COMPLETE_ATTR] = True
    _fsync(tmp)
    os.replace(tmp, path)
    return path


def _fsync(path: Path) -> None:
    """Flush a closed file to disk before it is renamed into place."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _decode_attrs(raw: h5py.AttributeManager) -> dict:
    out = {}
    for k, v in raw.items():
        if k in _JSON_ATTRS:
            v = json.loads(v)
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def open_episode(path: str | Path) -> h5py.File:
    """Open an episode file for reading, checking it is complete.

    Raises ``CorruptEpisodeError`` naming the file when it is missing, truncated,
    not HDF5, or lacks the datasets a finished episode has.
    """
    path = Path(path)
    if not path.exists():
        raise CorruptEpisodeError(f"episode file not found: {path}")
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise CorruptEpisodeError(f"cannot read episode file {path} (truncated or not HDF5): {e}") from e
    missing = [k for k in ("images", "masks", "depth", "cameras/intrinsics", "cameras/extrinsics",
                           "particles/positions", "particles/class_id", "actions") if k not in f]
    if missing or not f.attrs.get(COMPLETE_ATTR, False):
        f.close()
        raise CorruptEpisodeError(f"episode file {path} is incomplete (missing: {missing or 'completion mark'})")
    return f


def read_episode(path: str | Path, frames: slice | None = None, images: bool = True,
                 frame_stride: int = 1) -> Episode:
    """Read a whole episode (or the frames in ``frames``) into memory.

    ``images=False`` skips images, masks and depth (empty arrays), for stages that
    need only particles and shapes. ``frame_stride`` s > 1 keeps every s-th frame
    (0, s, 2s, ...): the episode of a dynamics model whose step spans s frames; its
    ``attrs["dt"]`` becomes s x dt, ``attrs["frame_stride"]`` records s and
    ``attrs["file_n_frames"]`` the file's frame count.
    """
    if int(frame_stride) < 1 or int(frame_stride) != frame_stride:
        raise ValueError(f"frame_stride={frame_stride!r}; allowed: an integer >= 1")
    if frames is not None and frame_stride != 1:
        raise ValueError("read_episode: give frames or frame_stride, not both")
    sl = frames if frames is not None else slice(None, None, int(frame_stride))
    with open_episode(path) as f:
        try:
            if images:
                imgs, masks, depth = f["images"][sl], f["masks"][sl], f["depth"][sl]
            else:
                imgs = masks = depth = np.zeros((0,), np.uint8)
            shapes = {n: {"pose": g["pose"][sl], "points": g["points"][sl]} for n, g in f["shapes"].items()}
            return Episode(
                images=imgs,
                masks=masks,
                depth=depth,
                intrinsics=f["cameras/intrinsics"][()],
                extrinsics=f["cameras/extrinsics"][()],
                positions=f["particles/positions"][sl],
                class_id=f["particles/class_id"][()],
                shapes=shapes,
                actions=f["actions"][sl],
                attrs=_strided_attrs(_decode_attrs(f.attrs), int(frame_stride)),
            )
        except (OSError, KeyError) as e:
            raise CorruptEpisodeError(f"episode file {path} is corrupt: {e}") from e


def _strided_attrs(attrs: dict, stride: int) -> dict:
    if stride == 1:
        return attrs
    out = dict(attrs, frame_stride=stride)
    if "dt" in out:
        out["dt"] = float(out["dt"]) * stride
    if "n_frames" in out:   # the file's count stays readable: inferred clouds have one per file frame
        out["file_n_frames"], out["n_frames"] = int(out["n_frames"]), -(-int(out["n_frames"]) // stride)
    return out


def read_attrs(path: str | Path) -> dict:
    """Only the attributes of an episode (cheap)."""
    with open_episode(path) as f:
        return _decode_attrs(f.attrs)
