"""Pure geometry of the scenes: boxes, poses, surface samples. No physics engine here.

Glossary: B boxes of one shape, M surface points, T frames. Poses are position (3)
plus quaternion wxyz (4); a shape's local frame has its origin at the joint pivot.
"""

from __future__ import annotations

import numpy as np


def open_container_boxes(inner: tuple[float, float, float], wall: float) -> np.ndarray:
    """An open-top container: ``(5, 2, 3)`` boxes (centre, half size), origin at the
    centre of the inner volume. ``inner`` = (width x, depth y, height z), metres."""
    w, d, h = inner
    t = wall
    return np.array([
        [[0, 0, -h / 2 - t / 2], [w / 2 + t, d / 2 + t, t / 2]],   # floor
        [[w / 2 + t / 2, 0, 0], [t / 2, d / 2 + t, h / 2]],        # +x wall
        [[-w / 2 - t / 2, 0, 0], [t / 2, d / 2 + t, h / 2]],       # -x wall
        [[0, d / 2 + t / 2, 0], [w / 2, t / 2, h / 2]],            # +y wall
        [[0, -d / 2 - t / 2, 0], [w / 2, t / 2, h / 2]],           # -y wall
    ], dtype=np.float64)


def quat_y(angle: np.ndarray) -> np.ndarray:
    """Rotation about the world y axis (tilt), ``(..., 4)`` wxyz."""
    a = np.asarray(angle, dtype=np.float64) / 2
    return np.stack([np.cos(a), np.zeros_like(a), np.sin(a), np.zeros_like(a)], -1)


def quat_z(angle: np.ndarray) -> np.ndarray:
    """Rotation about the world z axis (yaw), ``(..., 4)`` wxyz."""
    a = np.asarray(angle, dtype=np.float64) / 2
    return np.stack([np.cos(a), np.zeros_like(a), np.zeros_like(a), np.sin(a)], -1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` wxyz -> ``(..., 3, 3)`` rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def transform(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Local points ``(M, 3)`` under pose ``(7,)`` -> world ``(M, 3)``."""
    R = quat_to_matrix(pose[3:])
    return points @ R.T + pose[:3]


def to_shape_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World ``points (M, 3)`` in the local frame of a shape at ``pose (7,)``: (M, 3). The
    inverse of ``transform``."""
    return (points - pose[:3]) @ quat_to_matrix(pose[3:])             # row form of R^T (p - t)


def inside_boxes(points: np.ndarray, boxes: np.ndarray, pose: np.ndarray, depth: float = 0.0) -> np.ndarray:
    """(M,) bool: world ``points (M, 3)`` at least ``depth`` (m) inside any of ``boxes
    (B, 2, 3)`` (centre, half size; local) of a shape at ``pose (7,)``. With depth 0 a
    point on a face counts as inside; the leak check asks for one particle size of depth,
    since resting liquid sinks about half a particle into a wall."""
    local = to_shape_frame(points, pose)
    inside = np.zeros(len(points), dtype=bool)
    for centre, half in boxes:
        inside |= (np.abs(local - centre) <= half - depth).all(axis=1)
    return inside


def sample_box_surfaces(boxes: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniformly on the union of box surfaces (area-weighted), ``(n, 3)``."""
    faces = []  # (centre, u half-axis, v half-axis, area)
    for c, h in boxes:
        for axis in range(3):
            u, v = [a for a in range(3) if a != axis]
            for sign in (-1, 1):
                fc = c.copy()
                fc[axis] += sign * h[axis]
                eu, ev = np.zeros(3), np.zeros(3)
                eu[u], ev[v] = h[u], h[v]
                faces.append((fc, eu, ev, 4 * h[u] * h[v]))
    areas = np.array([f[3] for f in faces])
    idx = rng.choice(len(faces), size=n, p=areas / areas.sum())
    st = rng.uniform(-1, 1, size=(n, 2))
    return np.stack([faces[i][0] + s * faces[i][1] + t * faces[i][2] for i, (s, t) in zip(idx, st)])


def cube_points(size: float, spacing: float) -> np.ndarray:
    """A regular grid filling a cube of edge ``size`` centred at 0, ``(K, 3)``: the
    'particles' of a rigid cube used as its ground truth for evaluation."""
    k = max(2, int(round(size / spacing)))
    g = (np.arange(k) + 0.5) / k * size - size / 2
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def block_counts(target: int, width: float, depth: float, spacing: float) -> tuple[int, int, int]:
    """Particles per axis of a block of ~``target`` particles at ``spacing`` that fits
    a ``width x depth`` footprint: (nx, ny, nz)."""
    nx = max(1, int(width / spacing))
    ny = max(1, int(depth / spacing))
    nz = max(1, int(round(target / (nx * ny))))
    return nx, ny, nz
