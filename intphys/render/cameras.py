"""Fixed camera rig around the table-top.

Convention (stored in every episode): intrinsics K (3, 3) in pixels; extrinsics E (4, 4)
map world to camera coordinates, OpenCV style: +x right, +y down, +z forward (the
viewing direction). World frame: z up, table top at z = 0, metres. A pixel (u, v)
with depth d (metres along +z of the camera) sits at world point
``E^-1 @ [d * K^-1 @ (u + 0.5, v + 0.5, 1), 1]``.
"""

from __future__ import annotations

import numpy as np


def intrinsics(fov_deg: float, width: int, height: int) -> np.ndarray:
    """Pinhole K (3, 3) with horizontal field of view ``fov_deg`` and square pixels."""
    f = 0.5 * width / np.tan(np.deg2rad(fov_deg) / 2)
    return np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]], dtype=np.float64)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """World-to-camera extrinsics (4, 4) of a camera at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-8:  # looking straight down: any horizontal x will do
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in world coordinates
    E = np.eye(4)
    E[:3, :3] = R
    E[:3, 3] = -R @ eye
    return E


def camera_rig(cam_cfg, n_views: int, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's cameras: ``(K (V, 3, 3), E (V, 4, 4))`` for the first ``n_views``."""
    target = np.asarray(cam_cfg.target_m, dtype=np.float64)
    Ks, Es = [], []
    for elev, azim in list(zip(cam_cfg.elevations_deg, cam_cfg.azimuths_deg))[:n_views]:
        e, a = np.deg2rad(elev), np.deg2rad(azim)
        eye = target + cam_cfg.radius_m * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        Ks.append(intrinsics(cam_cfg.fov_deg, resolution, resolution))
        Es.append(look_at(eye, target))
    return np.stack(Ks), np.stack(Es)


def project(points: np.ndarray, K: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates ``(N, 2)`` (continuous, pixel centres at +0.5) and depth ``(N,)``."""
    cam = points @ E[:3, :3].T + E[:3, 3]
    z = cam[:, 2]
    uv = cam[:, :2] / np.maximum(z[:, None], 1e-9) * np.diag(K)[:2] + K[:2, 2]
    return uv, z
