"""The conditioned radiance field f(x, d | source views) -> (density, colour).

A fully-connected ResNet (pixelNeRF's ``ResnetFC``): positional-encoded points enter a
linear layer, then ``n_blocks`` residual blocks of ``width``. Pixel-aligned features
sampled from every source view are added (through a linear layer) to the hidden state;
the per-view hidden states are averaged over the views in which the point is visible
at block ``combine_layer`` (0: average the features themselves, the cheapest choice —
one trunk evaluation per point instead of one per point and view). Density comes from
the trunk alone (no view dependence, so the point read-out needs no direction); colour
from a small head that also sees the encoded view direction.

Density is per metre: sigma = softplus(raw + density_bias) * density_scale. The bias
starts the field almost transparent (a ray through the scene box collects an optical
depth of about 1), the scale lets O(1) network outputs reach the opaque densities the
0.99-occupancy read-out needs.

Glossary: B batch (frames), V source views, P points, C feature channels, W width,
F encoding frequencies.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from intphys.perception.views import SourceViews


class PositionalEncoding(nn.Module):
    """x (..., D) -> (..., D * (1 + 2F)): [x, sin(2^k pi x), cos(2^k pi x)] for k < F."""

    def __init__(self, n_freqs: int, d_in: int = 3):
        super().__init__()
        self.n_freqs = n_freqs
        self.out_dim = d_in * (1 + 2 * n_freqs)
        self.register_buffer("freqs", (2.0 ** torch.arange(n_freqs)) * math.pi, persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        if self.n_freqs == 0:
            return x
        xf = x.unsqueeze(-1) * self.freqs                    # (..., D, F)
        return torch.cat([x, xf.sin().flatten(-2), xf.cos().flatten(-2)], -1)


class ResBlockFC(nn.Module):
    """Pre-activation residual block: h + fc1(relu(fc0(relu(h)))); fc1 starts at zero."""

    def __init__(self, width: int):
        super().__init__()
        self.fc0, self.fc1 = nn.Linear(width, width), nn.Linear(width, width)
        nn.init.zeros_(self.fc1.weight)
        nn.init.zeros_(self.fc1.bias)

    def forward(self, h: Tensor) -> Tensor:
        return h + self.fc1(F.relu(self.fc0(F.relu(h))))


def masked_view_mean(h: Tensor, valid: Tensor) -> Tensor:
    """h (B, V, P, W), valid (B, V, P) -> mean over the valid views (B, P, W); 0 if none."""
    w = valid.unsqueeze(-1).to(h.dtype)
    return (h * w).sum(1) / w.sum(1).clamp(min=1.0)


class ConditionedField(nn.Module):
    """pixelNeRF-style field.

    Args:
        latent_dim: channels of the source-view features (the encoder's ``out_channels``).
        bounds: scene box ``[[x0, y0, z0], [x1, y1, z1]]`` in metres; points are encoded
            in box-normalised coordinates ([-1, 1] inside), kept as a buffer.
        width, n_blocks: size of the fully-connected ResNet (paper 512, 5).
        combine_layer: block index at which per-view states are averaged (0..n_blocks).
        n_freqs, n_dir_freqs: positional-encoding frequencies of points / directions.
        density_scale, density_bias: see the module docstring.
    """

    def __init__(self, latent_dim: int, bounds, width: int = 512, n_blocks: int = 5, combine_layer: int = 0,
                 n_freqs: int = 6, n_dir_freqs: int = 2, density_scale: float = 1000.0, density_bias: float = -6.9):
        super().__init__()
        if not 0 <= combine_layer <= n_blocks:
            raise ValueError(f"combine_layer={combine_layer}; allowed: 0..n_blocks={n_blocks}")
        b = torch.as_tensor(bounds, dtype=torch.float32)
        if b.shape != (2, 3) or not (b[1] > b[0]).all():
            raise ValueError(f"bounds must be [[x0, y0, z0], [x1, y1, z1]] with x1 > x0 ..., got {b.tolist()}")
        self.register_buffer("centre", (b[0] + b[1]) / 2)
        self.register_buffer("half_size", (b[1] - b[0]) / 2)
        self.combine_layer, self.n_blocks = combine_layer, n_blocks
        self.density_scale, self.density_bias = float(density_scale), float(density_bias)
        self.pe, self.pe_dir = PositionalEncoding(n_freqs), PositionalEncoding(n_dir_freqs)
        self.lin_in = nn.Linear(self.pe.out_dim, width)
        # One feature injection per block before the combine layer (at least one).
        self.lin_z = nn.ModuleList([nn.Linear(latent_dim, width) for _ in range(max(combine_layer, 1))])
        self.blocks = nn.ModuleList([ResBlockFC(width) for _ in range(n_blocks)])
        self.sigma_head = nn.Linear(width, 1)
        head = max(width // 2, 32)
        self.rgb_feat = nn.Linear(width, head)
        self.rgb_head = nn.Sequential(nn.Linear(head + self.pe_dir.out_dim, head), nn.ReLU(), nn.Linear(head, 3))

    def normalise(self, x: Tensor) -> Tensor:
        """World points (..., 3) -> box coordinates ([-1, 1] inside the scene box)."""
        return (x - self.centre) / self.half_size

    def trunk(self, x: Tensor, views: SourceViews) -> Tensor:
        """x (B, P, 3) world points -> hidden state (B, P, W)."""
        h = self.lin_in(self.pe(self.normalise(x)))                # (B, P, W)
        if self.combine_layer == 0:
            # mean_v(lin(f_v)) = lin(mean_v f_v): one trunk pass per point, not per view.
            z, n_valid = views.sample_mean(x, self.lin_z[0].weight)   # (B, P, W)
            h = h + z + self.lin_z[0].bias * (n_valid > 0).unsqueeze(-1)
            for block in self.blocks:
                h = block(h)
            return h
        feats, valid = views.sample(x)                             # (B, V, P, C), (B, V, P)
        h = h.unsqueeze(1).expand(-1, feats.shape[1], -1, -1)    # (B, V, P, W)
        for i, block in enumerate(self.blocks):
            if i == self.combine_layer:
                h = masked_view_mean(h, valid)
            if i < self.combine_layer:
                h = h + self.lin_z[i](feats)
            h = block(h)
        if self.combine_layer == self.n_blocks:
            h = masked_view_mean(h, valid)
        return h

    def sigma_from(self, h: Tensor) -> Tensor:
        """Hidden state (B, P, W) -> density (B, P) per metre, >= 0."""
        return F.softplus(self.sigma_head(h).squeeze(-1) + self.density_bias) * self.density_scale

    def density(self, x: Tensor, views: SourceViews) -> Tensor:
        """x (B, P, 3) -> density (B, P) per metre (the read-out needs nothing else)."""
        return self.sigma_from(self.trunk(x, views))

    def forward(self, x: Tensor, dirs: Tensor, views: SourceViews) -> tuple[Tensor, Tensor]:
        """x (B, P, 3), dirs (B, P, 3) unit view directions -> density (B, P), rgb (B, P, 3) in [0, 1]."""
        if dirs.shape != x.shape:
            raise ValueError(f"dirs {tuple(dirs.shape)} must match points {tuple(x.shape)}")
        h = self.trunk(x, views)
        rgb = torch.sigmoid(self.rgb_head(torch.cat([F.relu(self.rgb_feat(h)), self.pe_dir(dirs)], -1)))
        return self.sigma_from(h), rgb
