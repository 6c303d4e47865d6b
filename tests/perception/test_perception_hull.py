"""The mask visual hull and hull-restricted rendering against an analytic sphere."""

import torch
from omegaconf import OmegaConf
from torch import nn

from intphys.perception.hull import MaskHull, dilate
from intphys.perception.renderer import VolumeRenderer
from intphys.perception.views import SourceViews
from intphys.shared.cameras import camera_rig, pixel_grid, pixel_rays

CAMS = OmegaConf.create({"target_m": [0.0, 0.0, 0.1], "radius_m": 1.0, "elevations_deg": [20, 45, 20, 45, 20, 75],
                         "azimuths_deg": [0, 60, 120, 180, 240, 300], "fov_deg": 40})
RES, C, R = 48, torch.tensor([0.0, 0.0, 0.1]), 0.08
BOX = [[-0.5, -0.5, 0.0], [0.5, 0.5, 0.6]]


class Ball(nn.Module):
    def __init__(self, sigma):
        super().__init__()
        self.sigma = sigma
        self.calls = 0

    def forward(self, x, dirs, views):
        self.calls += x.shape[1]
        inside = (x - C).norm(dim=-1) < R
        return inside.float() * self.sigma, torch.ones_like(x) * 0.5


def setup():
    K, E = camera_rig(CAMS, 6, RES)
    K, E = torch.tensor(K, dtype=torch.float32), torch.tensor(E, dtype=torch.float32)
    o, d = pixel_rays(K, E, pixel_grid(RES, RES).expand(6, -1, -1))
    oc = o - C
    b = (oc * d).sum(-1)
    disc = b ** 2 - (oc ** 2).sum(-1) + R ** 2
    chord = 2 * disc.clamp(min=0).sqrt()                       # analytic path length in the ball
    masks = (disc > 0).view(6, RES, RES).long()
    return K, E, o, d, chord, masks


def test_hull_contains_the_ball_and_little_else():
    K, E, _, _, _, masks = setup()
    hull = MaskHull.from_masks(masks[None], K[None], E[None], dilate_px=1)
    x = C + (torch.rand(1, 4000, 3) * 2 - 1) * 0.2
    inside = hull.contains(x)[0]
    in_ball = (x[0] - C).norm(dim=-1) < R
    assert inside[in_ball].all()                                # never carves the object
    assert inside[(x[0] - C).norm(dim=-1) > 1.6 * R].float().mean() < 0.05
    dot = torch.zeros(5, 5, dtype=torch.bool)
    dot[2, 2] = True
    assert dilate(dot, 1).sum() == 9 and dilate(dot, 0).sum() == 1


def test_hull_rendering_matches_analytic_transmittance_with_fewer_queries():
    K, E, o, d, chord, masks = setup()
    sigma = 30.0
    sel = chord.view(-1) > 0.02
    o, d, chord = o.reshape(1, -1, 3)[:, sel], d.reshape(1, -1, 3)[:, sel], chord.view(-1)[sel]
    views = SourceViews(torch.zeros(1, 6, 1, 1, 1), K[None], E[None], (RES, RES))
    truth = 1 - torch.exp(-sigma * chord)
    hull = MaskHull.from_masks(masks[None], K[None], E[None])
    r = VolumeRenderer(BOX, n_samples=16, n_probe=128)
    ball_h, ball_b = Ball(sigma), Ball(sigma)
    acc_h = r(ball_h, views, o, d, perturb=False, hull=hull)["acc"][0]
    acc_b = r(ball_b, views, o, d, perturb=False)["acc"][0]
    err_h, err_b = (acc_h - truth).abs().mean(), (acc_b - truth).abs().mean()
    assert err_h < 0.05 and err_h < err_b                       # denser samples where the ball is
    assert ball_h.calls < 0.6 * ball_b.calls                    # only samples inside the hull were queried
    # Rays whose pixel is background in a source view see nothing at all.
    miss_o = torch.tensor([[[0.0, 0.0, 1.0]]])
    miss_d = torch.nn.functional.normalize(torch.tensor([[[0.3, 0.3, -1.0]]]), dim=-1)
    assert r(Ball(sigma), views, miss_o, miss_d, hull=hull)["acc"].item() == 0.0
