"""Volume rendering: analytic transmittance, extreme densities, empty rays, fine sampling."""

import math

import pytest
import torch
from torch import nn

from intphys.perception.renderer import VolumeRenderer, clean_density, composite
from intphys.perception.views import SourceViews

BOX = [[-1.0, -1.0, 0.0], [1.0, 1.0, 2.0]]


class SlabField(nn.Module):
    """Density ``sigma`` for z in [z0, z1), 0 elsewhere; colour red. Ignores the views."""

    def __init__(self, sigma, z0, z1):
        super().__init__()
        self.sigma, self.z0, self.z1 = sigma, z0, z1

    def forward(self, x, dirs, views):
        inside = (x[..., 2] >= self.z0) & (x[..., 2] < self.z1)
        sigma = torch.where(inside, torch.full_like(x[..., 0], self.sigma), torch.zeros_like(x[..., 0]))
        rgb = torch.zeros_like(x)
        rgb[..., 0] = 1.0
        return sigma, rgb


class RawField(nn.Module):
    """Returns one raw density, whatever it is (inf, nan, negative, huge), as a parameter."""

    def __init__(self, value):
        super().__init__()
        self.raw = nn.Parameter(torch.tensor(float(value)))
        self.w = nn.Parameter(torch.ones(()))

    def forward(self, x, dirs, views):
        return self.raw.expand_as(x[..., 0]), torch.sigmoid(x * self.w)


def no_views(B=1):
    return SourceViews(torch.zeros(B, 1, 1, 1, 1), torch.eye(3).expand(B, 1, 3, 3), torch.eye(4).expand(B, 1, 4, 4),
                       (1, 1))


def down_rays(n=4):
    o = torch.zeros(1, n, 3)
    o[..., 2] = 3.0
    o[..., 0] = torch.linspace(-0.5, 0.5, n)
    d = torch.zeros(1, n, 3)
    d[..., 2] = -1.0
    return o, d


@pytest.mark.parametrize("sigma,length", [(0.5, 1.0), (3.0, 0.5), (20.0, 0.25)])
def test_uniform_slab_gives_analytic_transmittance(sigma, length):
    # 200 samples over the box height 2 m: spacing 1 cm; the slab faces fall on sample
    # positions (stratified centres at (i + 0.5) cm), so the quadrature is exact.
    r = VolumeRenderer(BOX, n_samples=200, background=(0.0, 0.0, 1.0))
    z0 = 0.505
    out = r(SlabField(sigma, z0, z0 + length), no_views(), *down_rays(), perturb=False)
    T = math.exp(-sigma * length)
    torch.testing.assert_close(out["acc"], torch.full((1, 4), 1 - T), atol=1e-5, rtol=0)
    # Red from the slab, blue background through the transmittance.
    torch.testing.assert_close(out["rgb"][..., 0], torch.full((1, 4), 1 - T), atol=1e-5, rtol=0)
    torch.testing.assert_close(out["rgb"][..., 2], torch.full((1, 4), T), atol=1e-5, rtol=0)
    # Expected depth of the hit lies inside the slab (the ray starts at z = 2 going down).
    depth = out["depth"][0, 0].item()
    assert (3.0 - (z0 + length)) - 0.01 <= depth <= (3.0 - z0) + 0.01


def test_stratified_slab_converges_with_jitter():
    torch.manual_seed(0)
    r = VolumeRenderer(BOX, n_samples=64)
    o, d = down_rays(256)
    acc = r(SlabField(2.0, 0.3, 1.1), no_views(), o, d, perturb=True)["acc"]
    assert abs(acc.mean().item() - (1 - math.exp(-1.6))) < 0.02


@pytest.mark.parametrize("raw", [1e30, float("inf"), 0.0, -1e30, float("-inf"), float("nan"), 1e6])
def test_extreme_densities_stay_finite_with_finite_gradients(raw):
    r = VolumeRenderer(BOX, n_samples=16, n_fine=8)
    field = RawField(raw)
    out = r(field, no_views(), *down_rays(), perturb=True)
    for k in ("rgb", "acc", "depth", "weights"):
        assert torch.isfinite(out[k]).all(), k
    assert ((out["acc"] >= 0) & (out["acc"] <= 1 + 1e-6)).all()
    (out["rgb"].sum() + out["acc"].sum()).backward()
    assert torch.isfinite(field.w.grad).all() and torch.isfinite(field.raw.grad).all()


def test_empty_rays_give_background():
    r = VolumeRenderer(BOX, n_samples=8, background=(0.2, 0.4, 0.6))
    o = torch.tensor([[[5.0, 5.0, 5.0], [0.0, 0.0, 3.0]]])
    d = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]])   # first misses the box, second hits empty space
    out = r(SlabField(0.0, 0.0, 0.0), no_views(), o, d)
    assert torch.all(out["acc"] == 0) and torch.all(out["depth"] == 0)
    torch.testing.assert_close(out["rgb"], torch.tensor([[0.2, 0.4, 0.6]]).expand(1, 2, 3))


def test_composite_shapes_and_clean_density():
    B, R, S = 2, 5, 7
    t = torch.sort(torch.rand(B, R, S), -1).values
    out = composite(torch.rand(B, R, S), torch.rand(B, R, S, 3), t, torch.ones(B, R), torch.zeros(3))
    assert out["rgb"].shape == (B, R, 3) and out["acc"].shape == (B, R) and out["weights"].shape == (B, R, S)
    c = clean_density(torch.tensor([float("nan"), -3.0, float("inf"), 2e6, 5.0]), 1e6)
    assert c.tolist() == [0.0, 0.0, 1e6, 1e6, 5.0]


def test_fine_sampling_concentrates_on_the_surface():
    r = VolumeRenderer(BOX, n_samples=16, n_fine=64)
    coarse = VolumeRenderer(BOX, n_samples=16)
    field = SlabField(200.0, 1.0, 1.02)   # a thin, nearly opaque sheet
    o, d = down_rays()
    a_f = r(field, no_views(), o, d, perturb=False)["acc"]
    a_c = coarse(field, no_views(), o, d, perturb=False)["acc"]
    # 16 coarse samples (12.5 cm apart) can miss a 2 cm sheet; the fine pass finds it.
    assert (a_f > 0.9).all() and (a_f >= a_c - 1e-6).all()
