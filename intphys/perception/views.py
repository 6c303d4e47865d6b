"""Source views as the field's condition: encoded feature maps plus their cameras.

``encode_views`` turns images into a ``SourceViews`` value; the field receives it as an
argument. There is no "encode first" state hidden in any module.

Glossary: B batch (frames), V source views, P points, C feature channels,
H x W image size, h x w feature-map size.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from intphys.shared.cameras import inside_image, project


@dataclass
class SourceViews:
    """Encoded source views of B frames.

    feats (B, V, C, h, w); K (B, V, 3, 3) and E (B, V, 4, 4) of the images the features
    came from; image_hw = (H, W) of those images (pixel coordinates refer to them).
    """

    feats: Tensor
    K: Tensor
    E: Tensor
    image_hw: tuple[int, int]

    @property
    def n_views(self) -> int:
        return self.feats.shape[1]

    def frame(self, b: int) -> SourceViews:
        """The views of frame ``b`` alone (B = 1)."""
        return SourceViews(self.feats[b:b + 1], self.K[b:b + 1], self.E[b:b + 1], self.image_hw)

    def _grid(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """x (B, P, 3) -> grid_sample coordinates (B, V, P, 2) in [-1, 1], valid (B, V, P)."""
        B = self.feats.shape[0]
        if x.dim() != 3 or x.shape[0] != B or x.shape[-1] != 3:
            raise ValueError(f"points must be (B={B}, P, 3), got {tuple(x.shape)}")
        H, W = self.image_hw
        uv, z = project(x, self.K, self.E)                       # (B, V, P, 2), (B, V, P)
        valid = inside_image(uv, z, H, W)
        # Pixel coordinates -> [-1, 1] with align_corners=False (pixel edges at +-1):
        # the feature map covers the same field of view as the image.
        grid = torch.stack([uv[..., 0] / W, uv[..., 1] / H], -1) * 2 - 1
        grid = torch.where(valid.unsqueeze(-1), grid, torch.zeros_like(grid))  # keep far-off values finite
        return grid, valid

    def sample_mean(self, x: Tensor, weight: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Mean over the views that see each point of its (optionally linearly mapped) features.

        x (B, P, 3); weight (C', C) or None. Returns mean (B, P, C') — zero where no view
        sees the point — and n_valid (B, P).

        Same values as ``sample`` + a masked mean, computed as one weighted gather
        (``embedding_bag`` over a channels-last table of all feature pixels, 4 bilinear
        corners x V views per point), so no (B, V, P, C) tensor is built. Bilinear
        sampling and a linear map commute, so with ``weight`` the table is mapped first
        when that is cheaper (it narrows the channels, or there are more points than
        feature pixels).
        """
        grid, valid = self._grid(x)
        B, V, C, h, w = self.feats.shape
        P = x.shape[1]
        table = self.feats.permute(0, 1, 3, 4, 2).reshape(B * V * h * w, C)
        if weight is not None and (weight.shape[0] < C or P > V * h * w):
            table, weight = table @ weight.T, None
        # grid_sample's align_corners=False + border padding, written out.
        px = (((grid[..., 0] + 1) * w - 1) / 2).clamp(0, w - 1)
        py = (((grid[..., 1] + 1) * h - 1) / 2).clamp(0, h - 1)
        x0 = px.floor().clamp(max=max(w - 2, 0))
        y0 = py.floor().clamp(max=max(h - 2, 0))
        fx, fy = px - x0, py - y0
        dx, dy = int(w > 1), int(h > 1) * w
        base = (torch.arange(B * V, device=x.device).view(B, V, 1) * (h * w)
                + y0.long() * w + x0.long())                             # (B, V, P)
        idx = torch.stack([base, base + dx, base + dy, base + dx + dy], -1)
        wts = torch.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], -1)
        n_valid = valid.sum(1)                                          # (B, P)
        wts = wts * (valid / n_valid.clamp(min=1).unsqueeze(1)).unsqueeze(-1)
        idx = idx.permute(0, 2, 1, 3).reshape(B * P, V * 4)
        wts = wts.permute(0, 2, 1, 3).reshape(B * P, V * 4)
        mean = F.embedding_bag(idx, table, per_sample_weights=wts.to(table.dtype), mode="sum")
        mean = mean.view(B, P, -1)
        if weight is not None:
            mean = mean @ weight.T
        return mean, n_valid

    def sample(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Features at the projections of world points.

        x (B, P, 3) -> feats (B, V, P, C) bilinearly sampled, valid (B, V, P) bool
        (in front of the camera and inside the image; invalid features are zero).
        """
        B, V, C, h, w = self.feats.shape
        grid, valid = self._grid(x)
        out = F.grid_sample(self.feats.reshape(B * V, C, h, w), grid.reshape(B * V, 1, -1, 2),
                            mode="bilinear", padding_mode="border", align_corners=False)
        out = out.reshape(B, V, C, -1).transpose(-1, -2)          # (B, V, P, C)
        return out * valid.unsqueeze(-1), valid


def encode_views(encoder: nn.Module, images: Tensor, K: Tensor, E: Tensor) -> SourceViews:
    """images (B, V, 3, H, W) in [0, 1], K (B, V, 3, 3), E (B, V, 4, 4) -> SourceViews."""
    if images.dim() != 5 or images.shape[2] != 3:
        raise ValueError(f"images must be (B, V, 3, H, W), got {tuple(images.shape)}")
    B, V, _, H, W = images.shape
    if K.shape != (B, V, 3, 3) or E.shape != (B, V, 4, 4):
        raise ValueError(f"cameras must be K (B, V, 3, 3), E (B, V, 4, 4); got {tuple(K.shape)}, {tuple(E.shape)}")
    f = encoder(images.reshape(B * V, 3, H, W))
    return SourceViews(f.reshape(B, V, *f.shape[1:]), K, E, (H, W))
