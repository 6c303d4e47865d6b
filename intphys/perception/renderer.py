"""Volume rendering of a conditioned field along rays inside the scene box.

Samples are stratified between the ray's entry and exit of the scene box (optional
importance-sampled fine samples from the coarse weights, one network for both). The
quadrature treats density as constant on each interval [t_i, t_i+1) (the last one ends
where the ray leaves the box), so a uniform slab gives the exact transmittance
exp(-sigma * length) when its faces fall on sample positions:

    alpha_i = 1 - exp(-sigma_i * delta_i)         (computed as -expm1, exact for small x)
    T_i     = exp(-sum_{j<i} sigma_j * delta_j)   (exclusive cumulative sum: no products)
    w_i     = T_i * alpha_i,  acc = sum_i w_i,  rgb = sum_i w_i c_i + (1 - acc) * background

Every term lies in [0, 1] for any density in [0, inf]; raw densities are cleaned first
(NaN -> 0, negative -> 0, +inf and huge -> ``sigma_max``), and rays that miss the box
have zero-length intervals, hence acc = 0 and the background colour.

With a ``MaskHull`` (the visual hull of the source views' masks) the samples are spread
over the part of the ray that crosses the hull instead of the whole box, and the field
is evaluated only at samples inside it (density 0 elsewhere): the same work buys a much
finer sampling of the objects, and the field is never asked about space the read-out
carves away anyway.

Glossary: B batch (frames), R rays, S samples per ray.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from intphys.perception.hull import MaskHull
from intphys.perception.views import SourceViews
from intphys.shared.cameras import ray_box


def clean_density(sigma: Tensor, sigma_max: float) -> Tensor:
    """Any raw density -> finite values in [0, sigma_max]."""
    return torch.nan_to_num(sigma, nan=0.0, posinf=sigma_max, neginf=0.0).clamp(0.0, sigma_max)


def composite(sigma: Tensor, rgb: Tensor, t: Tensor, far: Tensor, background: Tensor,
              sigma_max: float = 1e6) -> dict[str, Tensor]:
    """Alpha-composite samples along rays.

    sigma (B, R, S) per metre; rgb (B, R, S, 3); t (B, R, S) sorted sample distances;
    far (B, R) exit distance; background (3,). Returns rgb (B, R, 3), acc (B, R),
    depth (B, R) (expected hit distance given a hit; 0 for empty rays), weights (B, R, S)
    and trans_after (B, R, S), the transmittance just past each sample.
    """
    sigma = clean_density(sigma, sigma_max)
    rgb = torch.nan_to_num(rgb, nan=0.0).clamp(0.0, 1.0)
    delta = torch.diff(t, dim=-1, append=torch.maximum(far, t[..., -1]).unsqueeze(-1)).clamp(min=0.0)
    tau = sigma * delta                                            # optical depth per interval
    alpha = -torch.expm1(-tau)
    trans = torch.exp(-(torch.cumsum(tau, -1) - tau))              # exclusive cumulative sum
    w = trans * alpha
    acc = w.sum(-1)
    out_rgb = (w.unsqueeze(-1) * rgb).sum(-2) + (1.0 - acc).unsqueeze(-1) * background
    depth = (w * t).sum(-1) / acc.clamp(min=1e-6) * (acc > 1e-6)
    return {"rgb": out_rgb, "acc": acc, "depth": depth, "weights": w,
            "trans_after": torch.exp(-torch.cumsum(tau, -1))}


def stratified_samples(near: Tensor, far: Tensor, n: int, perturb: bool) -> Tensor:
    """n sample distances per ray (..., n) at the centres of n equal bins of [near, far]
    (...); ``perturb`` jitters each inside its bin."""
    u = (torch.arange(n, device=near.device, dtype=near.dtype) + 0.5) / n
    u = u.expand(*near.shape, n)
    if perturb:
        u = u + (torch.rand_like(u) - 0.5) / n
    return near.unsqueeze(-1) + (far - near).unsqueeze(-1) * u


def sample_pdf(bins: Tensor, weights: Tensor, n: int, deterministic: bool) -> Tensor:
    """Inverse-CDF samples: bins (..., S+1) edges, weights (..., S) -> (..., n) distances."""
    pdf = (weights + 1e-5) / (weights + 1e-5).sum(-1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[..., :1]), torch.cumsum(pdf, -1)], -1)
    shape = (*cdf.shape[:-1], n)
    u = (torch.linspace(0, 1, n, device=cdf.device).expand(shape) if deterministic
         else torch.rand(shape, device=cdf.device))
    idx = torch.searchsorted(cdf.contiguous(), u.contiguous(), right=True).clamp(1, cdf.shape[-1] - 1)
    c0, c1 = torch.gather(cdf, -1, idx - 1), torch.gather(cdf, -1, idx)
    b0, b1 = torch.gather(bins, -1, idx - 1), torch.gather(bins, -1, idx)
    frac = ((u - c0) / (c1 - c0).clamp(min=1e-8)).clamp(0, 1)
    return b0 + frac * (b1 - b0)


class VolumeRenderer(nn.Module):
    """Renders rays through a ``ConditionedField`` conditioned on ``SourceViews``.

    Args:
        bounds: scene box ``[[x0, y0, z0], [x1, y1, z1]]`` (metres) sampled along each ray.
        n_samples: stratified samples per ray (paper 64).
        n_fine: extra importance samples per ray (0: none).
        background: RGB in [0, 1] behind the field.
        sigma_max: cap on densities (per metre), keeps products finite.
        chunk_rays: rays per field call in ``render_chunked`` (inference).
        n_probe: points per ray probing the hull (only with a hull).
    """

    def __init__(self, bounds, n_samples: int = 64, n_fine: int = 0, background=(1.0, 1.0, 1.0),
                 sigma_max: float = 1e6, chunk_rays: int = 4096, n_probe: int = 128):
        super().__init__()
        b = torch.as_tensor(bounds, dtype=torch.float32)
        self.register_buffer("lo", b[0])
        self.register_buffer("hi", b[1])
        self.register_buffer("background", torch.as_tensor(background, dtype=torch.float32))
        self.n_samples, self.n_fine = int(n_samples), int(n_fine)
        self.sigma_max, self.chunk_rays, self.n_probe = float(sigma_max), int(chunk_rays), int(n_probe)

    def _query(self, field: nn.Module, views: SourceViews, o: Tensor, d: Tensor, t: Tensor,
               hull: MaskHull | None, hit: Tensor | None):
        """Field at the samples t (B, R, S) -> sigma (B, R, S), rgb (B, R, S, 3), evaluated (B, R, S).

        With a hull only samples inside it are evaluated (per frame, compacted); the
        others get density 0 and ``evaluated`` False."""
        B, R, S = t.shape
        pts = (o.unsqueeze(-2) + t.unsqueeze(-1) * d.unsqueeze(-2)).reshape(B, R * S, 3)
        dirs = d.unsqueeze(-2).expand(B, R, S, 3).reshape(B, R * S, 3)
        if hull is None:
            sigma, rgb = field(pts, dirs, views)
            return sigma.reshape(B, R, S), rgb.reshape(B, R, S, 3), torch.ones_like(t, dtype=torch.bool)
        inside = hull.contains(pts) & hit.unsqueeze(-1).expand(B, R, S).reshape(B, R * S)
        sig_rows, rgb_rows = [], []
        for b in range(B):
            idx = inside[b].nonzero()[:, 0]
            sig_b, rgb_b = pts.new_zeros(R * S), pts.new_zeros(R * S, 3)
            if len(idx):
                s_, c_ = field(pts[b, idx][None], dirs[b, idx][None], views.frame(b))
                sig_b = sig_b.index_put((idx,), s_[0])
                rgb_b = rgb_b.index_put((idx,), c_[0])
            sig_rows.append(sig_b)
            rgb_rows.append(rgb_b)
        return (torch.stack(sig_rows).reshape(B, R, S), torch.stack(rgb_rows).reshape(B, R, S, 3),
                inside.view(B, R, S))

    def forward(self, field: nn.Module, views: SourceViews, origins: Tensor, dirs: Tensor,
                perturb: bool | None = None, hull: MaskHull | None = None) -> dict[str, Tensor]:
        """origins, dirs (B, R, 3) -> rgb (B, R, 3), acc (B, R), depth (B, R), weights, sigma and
        evaluated (B, R, S'), S' = n_samples + n_fine (the raw density the field gave each sample).

        ``perturb`` (default: ``self.training``) jitters samples inside their bins;
        ``hull`` restricts samples and field queries to the visual hull.
        """
        if origins.shape != dirs.shape or origins.dim() != 3 or origins.shape[-1] != 3:
            raise ValueError(f"rays must be origins, dirs (B, R, 3); got {tuple(origins.shape)}, {tuple(dirs.shape)}")
        perturb = self.training if perturb is None else perturb
        near, far, hit = ray_box(origins, dirs, self.lo, self.hi)          # (B, R)
        if hull is not None:
            near, far, hit = hull.interval(origins, dirs, near, far, self.n_probe)
        S = self.n_samples
        t = stratified_samples(near, far, S, perturb)                       # (B, R, S)
        sigma, rgb, evaluated = self._query(field, views, origins, dirs, t, hull, hit)
        out = composite(sigma, rgb, t, far, self.background, self.sigma_max)
        out["sigma"], out["evaluated"] = sigma, evaluated
        if self.n_fine > 0:
            edges = near.unsqueeze(-1) + (far - near).unsqueeze(-1) * torch.linspace(
                0, 1, S + 1, device=origins.device, dtype=origins.dtype)
            t_f = sample_pdf(edges, out["weights"].detach(), self.n_fine, deterministic=not perturb).detach()
            t_all, order = torch.sort(torch.cat([t, t_f], -1), -1)
            s_f, c_f, e_f = self._query(field, views, origins, dirs, t_f, hull, hit)
            sigma_all = torch.gather(torch.cat([sigma, s_f], -1), -1, order)
            rgb_all = torch.gather(torch.cat([rgb, c_f], -2), -2, order.unsqueeze(-1).expand(-1, -1, -1, 3))
            out = composite(sigma_all, rgb_all, t_all, far, self.background, self.sigma_max)
            out["sigma"], out["evaluated"] = sigma_all, torch.gather(torch.cat([evaluated, e_f], -1), -1, order)
        return out

    @torch.no_grad()
    def render_chunked(self, field: nn.Module, views: SourceViews, origins: Tensor, dirs: Tensor,
                       hull: MaskHull | None = None) -> dict[str, Tensor]:
        """Like ``forward`` without gradients, ``chunk_rays`` rays at a time; no weights returned."""
        parts = [self.forward(field, views, o, d, perturb=False, hull=hull)
                 for o, d in zip(origins.split(self.chunk_rays, 1), dirs.split(self.chunk_rays, 1))]
        return {k: torch.cat([p[k] for p in parts], 1) for k in ("rgb", "acc", "depth")}
