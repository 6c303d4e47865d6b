"""Cameras: the fixed rig around the table-top, and camera geometry in torch.

Convention (stored in every episode): intrinsics K (3, 3) in pixels; extrinsics E (4, 4)
map world to camera coordinates, OpenCV style: +x right, +y down, +z forward (the
viewing direction). World frame: z up, table top at z = 0, metres. A pixel (u, v)
with depth d (metres along +z of the camera) sits at world point
``E^-1 @ [d * K^-1 @ (u + 0.5, v + 0.5, 1), 1]``.

The rig (``intrinsics``, ``look_at``, ``camera_rig``) is numpy, used when rendering; the
geometry (``camera_centres``, ``pixel_rays``, ``pixel_grid``, ``project``, ``inside_image``,
``ray_box``) is torch, batched, used by perception and the point read-out.

Glossary: B batch (frames), V views, P points, R rays, H x W image size.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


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


def camera_centres(E: Tensor) -> Tensor:
    """World position of each camera: ``E (..., 4, 4)`` -> ``(..., 3)`` (C = -R^T t)."""
    R, t = E[..., :3, :3], E[..., :3, 3]
    return -(R.transpose(-1, -2) @ t.unsqueeze(-1)).squeeze(-1)


def pixel_rays(K: Tensor, E: Tensor, uv: Tensor) -> tuple[Tensor, Tensor]:
    """Rays through continuous pixel coordinates.

    K (..., 3, 3), E (..., 4, 4), uv (..., R, 2) pixel coordinates (centres at +0.5).
    Returns origins (..., R, 3) and unit directions (..., R, 3), world frame.
    """
    fx, fy = K[..., 0, 0, None], K[..., 1, 1, None]
    cx, cy = K[..., 0, 2, None], K[..., 1, 2, None]
    d_cam = torch.stack([(uv[..., 0] - cx) / fx, (uv[..., 1] - cy) / fy, torch.ones_like(uv[..., 0])], -1)
    R = E[..., :3, :3]
    d_world = d_cam @ R  # row-vector form of R^T d
    d_world = d_world / d_world.norm(dim=-1, keepdim=True)
    origins = camera_centres(E).unsqueeze(-2).expand_as(d_world)
    return origins, d_world


def pixel_grid(H: int, W: int, device=None) -> Tensor:
    """Centres of all pixels, row-major: ``(H * W, 2)`` as (u, v) = (column, row) + 0.5."""
    v, u = torch.meshgrid(torch.arange(H, device=device), torch.arange(W, device=device), indexing="ij")
    return torch.stack([u, v], -1).reshape(-1, 2).float() + 0.5


def project(x: Tensor, K: Tensor, E: Tensor) -> tuple[Tensor, Tensor]:
    """Project world points into views.

    x (B, P, 3); K (B, V, 3, 3); E (B, V, 4, 4).
    Returns uv (B, V, P, 2) continuous pixel coordinates and z (B, V, P) depth along the
    camera's +z (<= 0 behind the camera; uv is then meaningless and callers must check z).
    """
    R, t = E[..., :3, :3], E[..., :3, 3]                     # (B, V, 3, 3), (B, V, 3)
    cam = torch.einsum("bvij,bpj->bvpi", R, x) + t[:, :, None, :]
    z = cam[..., 2]
    # Clamp only the divisor: points behind the camera get finite (flagged) coordinates.
    zs = z.clamp(min=1e-6).unsqueeze(-1)
    f = torch.stack([K[..., 0, 0], K[..., 1, 1]], -1)[:, :, None, :]
    c = torch.stack([K[..., 0, 2], K[..., 1, 2]], -1)[:, :, None, :]
    uv = cam[..., :2] / zs * f + c
    return uv, z


def inside_image(uv: Tensor, z: Tensor, H: int, W: int) -> Tensor:
    """Bool mask (same leading shape as z): in front of the camera and inside the image."""
    return (z > 1e-6) & (uv[..., 0] >= 0) & (uv[..., 0] < W) & (uv[..., 1] >= 0) & (uv[..., 1] < H)


def ray_box(origins: Tensor, dirs: Tensor, lo: Tensor, hi: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Slab intersection of rays with the axis-aligned box [lo, hi].

    origins, dirs (..., 3); lo, hi (3,). Returns near (...), far (...) distances along the
    ray (near >= 0) and hit (...) bool. Rays that miss get near = far = 0.
    """
    # Replace zero direction components by a tiny value: 1/d stays finite, the slab test holds.
    safe = torch.where(dirs.abs() < 1e-9, torch.full_like(dirs, 1e-9), dirs)
    inv = 1.0 / safe
    t0, t1 = (lo - origins) * inv, (hi - origins) * inv
    near = torch.minimum(t0, t1).amax(-1).clamp(min=0.0)
    far = torch.maximum(t0, t1).amin(-1)
    hit = far > near
    zero = torch.zeros_like(near)
    return torch.where(hit, near, zero), torch.where(hit, far, zero), hit
