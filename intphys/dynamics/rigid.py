"""Rigid-body projection of predicted displacements (used only when 'rigid' is a material).

Glossary: N points of rigid bodies, C bodies, ``body`` (N,) label 0..C-1 per point.

The network predicts one displacement per point; a cube must move as one body. For
each body we fit a translation t and a small rotation (axis-angle w) to the predicted
displacements by linear least squares,

    min_{t, w}  sum_i | d_i - t - w x r_i |^2,   r_i = p_i - centroid,

which gives t = mean(d) and  I w = sum_i r_i x (d_i - t)  with I the body's inertia
tensor sum_i (|r_i|^2 Id - r_i r_i^T). The points are then moved by the exact rigid
motion  p_i' = centroid + t + R(w) r_i  (Rodrigues), so bodies keep their shape over long
rollouts. I is regularised, which makes a single point or a line of points well-posed,
and |w| is capped per step so no input can produce a runaway spin.
"""

from __future__ import annotations

import math

import torch

MAX_ANGLE_PER_STEP = math.pi / 4   # rad; far above any physical spin between two frames


def _scatter_mean(x: torch.Tensor, index: torch.Tensor, n: int) -> torch.Tensor:
    """(N, ...) rows averaged per label -> (n, ...)."""
    total = x.new_zeros((n, *x.shape[1:])).index_add_(0, index, x)
    count = torch.bincount(index, minlength=n).clamp(min=1).to(x.dtype)
    return total / count.view(-1, *([1] * (x.dim() - 1)))


def rodrigues(w: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (C, 3, 3) of axis-angle vectors w (C, 3). Smooth at w = 0."""
    theta2 = (w * w).sum(-1, keepdim=True)
    theta = theta2.clamp(min=1e-12).sqrt()
    small = theta < 1e-4
    # sin(t)/t and (1 - cos t)/t^2 with their Taylor series near 0 (no 0/0 in the gradient).
    safe = torch.where(small, torch.ones_like(theta), theta)
    a = torch.where(small, 1 - theta2 / 6, torch.sin(safe) / safe)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(safe)) / (safe * safe))
    zero = torch.zeros_like(w[:, 0])
    K = torch.stack([zero, -w[:, 2], w[:, 1], w[:, 2], zero, -w[:, 0], -w[:, 1], w[:, 0], zero], -1).view(-1, 3, 3)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand_as(K)
    return eye + a[..., None] * K + b[..., None] * (K @ K)


def rigid_projection(pos: torch.Tensor, disp: torch.Tensor, body: torch.Tensor) -> torch.Tensor:
    """Rigid displacements (N, 3) closest (least squares) to ``disp`` (N, 3) per body.

    pos (N, 3) current positions, body (N,) int64 labels 0..C-1. Differentiable.
    """
    if len(pos) == 0:
        return disp
    n = int(body.max()) + 1
    centre = _scatter_mean(pos, body, n)
    r = pos - centre[body]
    t = _scatter_mean(disp, body, n)
    rel = disp - t[body]
    torque = pos.new_zeros(n, 3).index_add_(0, body, torch.cross(r, rel, dim=-1))
    rr = (r * r).sum(-1)[:, None, None] * torch.eye(3, dtype=pos.dtype, device=pos.device) - r[:, :, None] * r[:, None, :]
    inertia = pos.new_zeros(n, 3, 3).index_add_(0, body, rr)
    # Relative + absolute ridge: well-posed for one point, a line, or coincident points.
    trace = inertia.diagonal(dim1=-2, dim2=-1).sum(-1)
    ridge = (1e-3 * trace / 3 + 1e-12)[:, None, None] * torch.eye(3, dtype=pos.dtype, device=pos.device)
    w = torch.linalg.solve(inertia + ridge, torque[..., None])[..., 0]
    norm = w.norm(dim=-1, keepdim=True)
    w = w * torch.clamp(MAX_ANGLE_PER_STEP / norm.clamp(min=1e-12), max=1.0)
    R = rodrigues(w)
    moved = centre[body] + t[body] + (R[body] @ r[..., None])[..., 0]
    return moved - pos
