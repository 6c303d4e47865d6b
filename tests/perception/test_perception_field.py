"""The conditioned field and the feature sampling it relies on."""

import pytest
import torch
from omegaconf import OmegaConf

from intphys.perception.field import ConditionedField, PositionalEncoding, masked_view_mean
from intphys.perception.views import SourceViews, encode_views
from intphys.shared.cameras import camera_rig

CAMS = OmegaConf.create({"target_m": [0.0, 0.0, 0.2], "radius_m": 1.0, "elevations_deg": [20, 45, 20, 70],
                         "azimuths_deg": [0, 90, 180, 270], "fov_deg": 50})
BOX = [[-0.5, -0.5, 0.0], [0.5, 0.5, 0.8]]


def views(B=2, C=12, res=32, seed=0):
    torch.manual_seed(seed)
    K, E = camera_rig(CAMS, 4, res)
    K = torch.tensor(K, dtype=torch.float32).expand(B, -1, -1, -1)
    E = torch.tensor(E, dtype=torch.float32).expand(B, -1, -1, -1)
    return SourceViews(torch.randn(B, 4, C, res // 2, res // 2), K, E, (res, res))


def test_sample_mean_equals_per_view_sampling_then_masked_mean():
    v = views()
    x = torch.rand(2, 300, 3) * 2.0 - 1.0              # many points outside some (or all) images
    f, valid = v.sample(x)
    assert f.shape == (2, 4, 300, 12) and valid.shape == (2, 4, 300)
    assert 0 < valid.float().mean() < 1
    ref = masked_view_mean(f, valid)
    mean, n = v.sample_mean(x)
    torch.testing.assert_close(mean, ref, atol=1e-5, rtol=0)
    assert torch.equal(n, valid.sum(1))
    W = torch.randn(5, 12)
    for P in (300, 5000):                               # both orders of map-then-sample
        xs = torch.rand(2, P, 3) * 0.6 - 0.3
        f, valid = v.sample(xs)
        m, _ = v.sample_mean(xs, W)
        torch.testing.assert_close(m, masked_view_mean(f, valid) @ W.T, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("combine_layer", [0, 1, 3])
def test_field_shapes_and_density_path(combine_layer):
    v = views()
    field = ConditionedField(12, BOX, width=16, n_blocks=3, combine_layer=combine_layer, n_freqs=3)
    x = torch.rand(2, 50, 3) * 0.5
    d = torch.nn.functional.normalize(torch.randn(2, 50, 3), dim=-1)
    sigma, rgb = field(x, d, v)
    assert sigma.shape == (2, 50) and rgb.shape == (2, 50, 3)
    assert (sigma >= 0).all() and ((rgb >= 0) & (rgb <= 1)).all()
    torch.testing.assert_close(field.density(x, v), sigma)
    far = torch.full((2, 4, 3), 100.0)                   # seen by no view: still finite
    assert torch.isfinite(field.density(far, v)).all()
    with pytest.raises(ValueError, match="dirs"):
        field(x, d[:, :10], v)


def test_field_checks_its_arguments():
    with pytest.raises(ValueError, match="combine_layer"):
        ConditionedField(8, BOX, n_blocks=2, combine_layer=3)
    with pytest.raises(ValueError, match="bounds"):
        ConditionedField(8, [[0, 0, 0], [0, 1, 1]])
    with pytest.raises(ValueError, match=r"\(B=2, P, 3\)"):
        views().sample(torch.rand(3, 5, 3))


def test_positional_encoding_sizes():
    pe = PositionalEncoding(4)
    assert pe(torch.rand(7, 3)).shape == (7, 3 * 9) == (7, pe.out_dim)


def test_encode_views_shapes():
    from intphys.perception.encoder import PyramidEncoder

    v = views()
    sv = encode_views(PyramidEncoder(n_layers=2), torch.rand(2, 4, 3, 32, 32), v.K, v.E)
    assert sv.feats.shape == (2, 4, 128, 16, 16) and sv.n_views == 4
    with pytest.raises(ValueError, match="cameras"):
        encode_views(PyramidEncoder(n_layers=1), torch.rand(2, 4, 3, 32, 32), v.K[:, :3], v.E)
