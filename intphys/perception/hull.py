"""Visual hull of the source views' silhouettes: where matter can be at all.

A point that projects onto a background pixel of any source view it falls inside is
empty; a point no source view sees is unknown and treated as empty (the read-out only
looks where the cameras look). Masks are dilated by ``dilate_px`` pixels so sub-pixel
misalignment never removes a true surface point.

The renderer uses it to put its samples only where the hull is (``interval``) and to
evaluate the field only at samples inside it; the point read-out carves the grid with
the same test over all views. Built from the batch's own masks and cameras and passed
explicitly, like the source views.

Glossary: B batch (frames), V views, H x W image size, P points, R rays, N probes.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from intphys.shared.cameras import inside_image, project


def dilate(fg: Tensor, px: int) -> Tensor:
    """Binary dilation of fg (..., H, W) bool by a (2 px + 1)^2 square."""
    if px <= 0:
        return fg
    shape = fg.shape
    x = fg.reshape(-1, 1, *shape[-2:]).float()
    return (F.max_pool2d(x, 2 * px + 1, stride=1, padding=px) > 0.5).reshape(shape)


def hull_test(on_fg: Tensor, inside: Tensor, view_dim: int, min_views: int = 1) -> Tensor:
    """The silhouette test, one definition for the renderer and the read-out: a point is
    in the hull when every view it falls inside sees foreground there and at least
    ``min_views`` views see it at all (one silhouette alone leaves an unbounded cone).
    on_fg, inside: bool, views along ``view_dim``; returns that dimension reduced."""
    return (on_fg | ~inside).all(view_dim) & (inside.sum(view_dim) >= max(1, int(min_views)))


@dataclass
class MaskHull:
    """fg (B, V, H, W) bool dilated foreground; K (B, V, 3, 3); E (B, V, 4, 4)."""

    fg: Tensor
    K: Tensor
    E: Tensor

    @classmethod
    def from_masks(cls, masks: Tensor, K: Tensor, E: Tensor, dilate_px: int = 1) -> MaskHull:
        """masks (B, V, H, W) class ids (0 = background)."""
        if masks.dim() != 4 or masks.shape[:2] != K.shape[:2]:
            raise ValueError(f"masks must be (B, V, H, W) matching K {tuple(K.shape)}, got {tuple(masks.shape)}")
        return cls(dilate(masks > 0, dilate_px), K, E)

    def contains(self, x: Tensor) -> Tensor:
        """x (B, P, 3) -> (B, P) bool: inside the hull (and inside at least one image)."""
        B, V, H, W = self.fg.shape
        uv, z = project(x, self.K, self.E)                              # (B, V, P, 2), (B, V, P)
        inside = inside_image(uv, z, H, W)
        u = uv[..., 0].floor().long().clamp(0, W - 1)
        v = uv[..., 1].floor().long().clamp(0, H - 1)
        on_fg = torch.gather(self.fg.flatten(2), 2, v * W + u)          # (B, V, P)
        return hull_test(on_fg, inside, view_dim=1)

    def interval(self, origins: Tensor, dirs: Tensor, near: Tensor, far: Tensor, n_probe: int) -> tuple[Tensor, Tensor, Tensor]:
        """Where each ray crosses the hull, probed at ``n_probe`` points in [near, far].

        origins, dirs (B, R, 3); near, far (B, R). Returns t0, t1 (B, R) spanning every
        probe inside the hull (widened by one probe spacing), and hit (B, R) bool.
        """
        B, R = near.shape
        u = (torch.arange(n_probe, device=near.device, dtype=near.dtype) + 0.5) / n_probe
        t = near.unsqueeze(-1) + (far - near).unsqueeze(-1) * u               # (B, R, N)
        pts = origins.unsqueeze(-2) + t.unsqueeze(-1) * dirs.unsqueeze(-2)
        ins = self.contains(pts.reshape(B, R * n_probe, 3)).view(B, R, n_probe)
        hit = ins.any(-1)
        step = (far - near) / n_probe
        big = torch.finfo(t.dtype).max
        t0 = torch.where(ins, t, torch.full_like(t, big)).amin(-1) - step
        t1 = torch.where(ins, t, torch.full_like(t, -big)).amax(-1) + step
        t0 = torch.where(hit, torch.maximum(t0, near), near)
        t1 = torch.where(hit, torch.minimum(t1, far), near)
        return t0, t1, hit
