"""NeRF-dy's networks: a multi-view image encoder, a latent-conditioned field, a forward model.

    z_t     = encoder(images of frame t, cameras)                    (B, Z)
    sigma, class, rgb at x = field(x, z_t)                          the frame, decoded
    z_{t+1} = z_t + forward(z_t, a_t)                               a_t: the known shapes' motion

The encoder sees every view of a frame through one shared convolution stack; each view's
pooled features are joined with its camera and the views are averaged, so any number of
views in any order gives a latent. The field is pixelNeRF's fully-connected ResNet with
the latent added before every block instead of pixel-aligned features: one vector holds
the whole scene, which is what lets a forward model step it. Besides density and colour
it predicts the mask class of every point (the non-background classes), so a decoded
future frame can be segmented without its images (the read-out of our clouds votes with
the masks, which a predicted frame does not have).

The action of a step is, per known shape (containers, pusher), ``n_anchors`` of its
surface points (fixed indices; the shapes are rigid and their points keep their order)
at frame t and their displacement to frame t + 1, normalised with statistics of the
training data (buffers).

Glossary: B batch, V views, H x W image size, Z latent size, P points, C mask classes
(background included), A action features, S shapes, K anchors per shape.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import pairwise

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from intphys.perception.field import PositionalEncoding, ResBlockFC
from intphys.perception.renderer import composite, stratified_samples
from intphys.shared.cameras import ray_box


class ViewEncoder(nn.Module):
    """images (B, V, 3, H, W) in [0, 1], extrinsics (B, V, 4, 4) world-to-camera -> z (B, Z)."""

    def __init__(self, latent: int, channels: Sequence[int] = (32, 64, 128, 128)):
        super().__init__()
        layers, c_in = [], 3
        for c in channels:
            layers += [nn.Conv2d(c_in, int(c), 3, stride=2, padding=1), nn.ReLU()]
            c_in = int(c)
        self.conv = nn.Sequential(*layers)
        self.view_mlp = nn.Sequential(nn.Linear(c_in + 12, 2 * latent), nn.ReLU(), nn.Linear(2 * latent, 2 * latent))
        self.out = nn.Sequential(nn.ReLU(), nn.Linear(2 * latent, latent))

    def forward(self, images: Tensor, extrinsics: Tensor) -> Tensor:
        if images.dim() != 5 or images.shape[2] != 3:
            raise ValueError(f"images must be (B, V, 3, H, W), got {tuple(images.shape)}")
        B, V = images.shape[:2]
        feats = self.conv(images.flatten(0, 1) - 0.5).mean((-2, -1))             # (B V, c)
        cams = extrinsics[..., :3, :].reshape(B * V, 12).to(feats.dtype)
        per_view = self.view_mlp(torch.cat([feats, cams], -1)).view(B, V, -1)
        return self.out(per_view.mean(1))


class LatentField(nn.Module):
    """x (B, P, 3) world points, z (B, Z) -> density (B, P) per metre, class logits
    (B, P, C - 1) over the non-background classes, rgb (B, P, 3) in [0, 1].

    Density as in ``perception.field``: softplus(raw + density_bias) * density_scale."""

    def __init__(self, latent: int, bounds, n_classes: int, width: int = 128, n_blocks: int = 3,
                 n_freqs: int = 6, density_scale: float = 1000.0, density_bias: float = -6.9):
        super().__init__()
        if n_classes < 2:
            raise ValueError(f"n_classes={n_classes}; the masks need a background and at least one class")
        b = torch.as_tensor(bounds, dtype=torch.float32)
        self.register_buffer("centre", (b[0] + b[1]) / 2)
        self.register_buffer("half_size", (b[1] - b[0]) / 2)
        self.density_scale, self.density_bias = float(density_scale), float(density_bias)
        self.pe = PositionalEncoding(n_freqs)
        self.lin_in = nn.Linear(self.pe.out_dim, width)
        self.lin_z = nn.ModuleList([nn.Linear(latent, width) for _ in range(n_blocks)])
        self.blocks = nn.ModuleList([ResBlockFC(width) for _ in range(n_blocks)])
        self.sigma_head = nn.Linear(width, 1)
        self.class_head = nn.Linear(width, n_classes - 1)
        self.rgb_head = nn.Sequential(nn.Linear(width, width // 2), nn.ReLU(), nn.Linear(width // 2, 3))

    def trunk(self, x: Tensor, z: Tensor) -> Tensor:
        h = self.lin_in(self.pe((x - self.centre) / self.half_size))
        for lin, block in zip(self.lin_z, self.blocks):
            h = block(h + lin(z).unsqueeze(1))
        return h

    def forward(self, x: Tensor, z: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        h = self.trunk(x, z)
        sigma = F.softplus(self.sigma_head(h).squeeze(-1) + self.density_bias) * self.density_scale
        return sigma, self.class_head(h), torch.sigmoid(self.rgb_head(h))


def render_latent(field: LatentField, z: Tensor, origins: Tensor, dirs: Tensor, lo: Tensor, hi: Tensor,
                  n_samples: int, perturb: bool, background=(1.0, 1.0, 1.0)) -> dict[str, Tensor]:
    """Render rays (B, R, 3) of the frames whose latents are z (B, Z), samples spread over
    the scene box [lo, hi]. Returns rgb (B, R, 3), acc (B, R), class_prob (B, R, C) (column
    0 = background = 1 - acc), sigma and trans_after (B, R, S) for the occupancy prior."""
    near, far, _ = ray_box(origins, dirs, lo, hi)
    S = int(n_samples)
    t = stratified_samples(near, far, S, perturb)                               # (B, R, S)
    B, R = near.shape
    pts = (origins.unsqueeze(-2) + t.unsqueeze(-1) * dirs.unsqueeze(-2)).reshape(B, R * S, 3)
    sigma, logits, rgb = field(pts, z)
    channels = torch.cat([rgb, logits.softmax(-1)], -1).reshape(B, R, S, -1)
    bg = torch.cat([torch.as_tensor(background, dtype=rgb.dtype, device=rgb.device),
                    rgb.new_zeros(logits.shape[-1])])
    out = composite(sigma.reshape(B, R, S), channels, t, far, bg)
    acc = out["acc"]
    return {"rgb": out["rgb"][..., :3], "acc": acc,
            "class_prob": torch.cat([(1.0 - acc).unsqueeze(-1), out["rgb"][..., 3:]], -1),
            "sigma": sigma.reshape(B, R, S), "trans_after": out["trans_after"]}


class ForwardModel(nn.Module):
    """z (B, Z), action (B, A) -> next latent (B, Z) = z + MLP([z, normalised action])."""

    def __init__(self, latent: int, action_dim: int, hidden: int = 256, layers: int = 3):
        super().__init__()
        dims = [latent + action_dim] + [hidden] * (layers - 1)
        mods: list[nn.Module] = []
        for a, b in pairwise(dims):
            mods += [nn.Linear(a, b), nn.ReLU()]
        mods.append(nn.Linear(dims[-1], latent))
        nn.init.zeros_(mods[-1].weight)      # starts as "nothing changes" (copy-last in latent space)
        nn.init.zeros_(mods[-1].bias)
        self.mlp = nn.Sequential(*mods)
        self.register_buffer("action_mean", torch.zeros(action_dim))
        self.register_buffer("action_std", torch.ones(action_dim))

    def set_action_statistics(self, actions: Tensor) -> None:
        """Normalise actions (N, A) of the training data to zero mean, unit spread."""
        self.action_mean.copy_(actions.mean(0))
        self.action_std.copy_(actions.std(0).clamp(min=1e-6) if len(actions) > 1 else torch.ones_like(self.action_std))

    def forward(self, z: Tensor, action: Tensor) -> Tensor:
        a = (action - self.action_mean) / self.action_std
        return z + self.mlp(torch.cat([z, a], -1))


def anchor_indices(n_points: int, n_anchors: int) -> np.ndarray:
    """``n_anchors`` indices spread evenly over a shape's ``n_points`` surface points."""
    return np.unique(np.round(np.linspace(0, n_points - 1, n_anchors)).astype(np.int64))


def shape_actions(shape_points: Sequence[np.ndarray] | Mapping[str, np.ndarray], n_anchors: int,
                  steps: int) -> np.ndarray:
    """Actions of ``steps`` model steps: per shape (T, M, 3) with T > steps, its anchors at
    frame k and their displacement to k + 1, concatenated over shapes -> (steps, A),
    A = 6 * sum of anchors (0 without shapes)."""
    shapes = list(shape_points.values()) if isinstance(shape_points, Mapping) else list(shape_points)
    if not shapes:
        return np.zeros((steps, 0), np.float32)
    parts = []
    for pts in shapes:
        pts = np.asarray(pts, dtype=np.float32)
        if len(pts) < steps + 1:
            raise ValueError(f"shape points cover {len(pts)} frames; {steps} steps need {steps + 1}")
        a = pts[: steps + 1, anchor_indices(pts.shape[1], n_anchors)]              # (steps + 1, K, 3)
        parts.append(np.concatenate([a[:-1], a[1:] - a[:-1]], -1).reshape(steps, -1))
    return np.concatenate(parts, -1)


def action_dim(n_shapes: int, points_per_shape: Sequence[int], n_anchors: int) -> int:
    return 6 * sum(len(anchor_indices(m, n_anchors)) for m in points_per_shape[:n_shapes])


class NerfDy(nn.Module):
    """The three networks and what a rollout needs to know, rebuilt from ``config``
    (a plain dict stored in the checkpoint): latent, encoder_channels, field (width,
    n_blocks, n_freqs, density_scale, density_bias), forward (hidden, layers), bounds,
    n_classes, shape_points (points per shape), n_anchors, frame_stride."""

    def __init__(self, config: dict):
        super().__init__()
        self.config = dict(config)
        c = self.config
        z = int(c["latent"])
        self.encoder = ViewEncoder(z, c["encoder_channels"])
        self.field = LatentField(z, c["bounds"], int(c["n_classes"]), **c["field"])
        n_shapes = len(c["shape_points"])
        self.forward_model = ForwardModel(z, action_dim(n_shapes, c["shape_points"], int(c["n_anchors"])),
                                          **c["forward"])
        self.frame_stride = int(c["frame_stride"])
        b = torch.as_tensor(c["bounds"], dtype=torch.float32)
        self.register_buffer("lo", b[0])
        self.register_buffer("hi", b[1])

    def encode(self, images: Tensor, extrinsics: Tensor) -> Tensor:
        """images (B, V, 3, H, W) in [0, 1] or (B, V, H, W, 3) uint8, extrinsics (B, V, 4, 4) -> z (B, Z)."""
        if images.dtype == torch.uint8:
            images = images.permute(0, 1, 4, 2, 3).float() / 255.0
        return self.encoder(images, extrinsics)

    def actions(self, shape_points, steps: int) -> Tensor:
        return torch.from_numpy(shape_actions(shape_points, int(self.config["n_anchors"]), steps))

    def step(self, z: Tensor, action: Tensor) -> Tensor:
        return self.forward_model(z, action)
