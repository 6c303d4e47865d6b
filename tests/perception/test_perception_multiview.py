"""MultiViewDataModule on a synthetic tiny dataset: batch shapes, splits, held-out views."""

import numpy as np
import pytest
import torch
from omegaconf import open_dict

from intphys.perception.stage import build_datamodule
from intphys.shared.cameras import project
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode


def test_batches_have_the_documented_shapes(pour):
    index = DatasetIndex.from_config(pour)
    dm = build_datamodule(pour, index)
    dm.setup("fit")
    d, V, R = pour.perception.data, pour.scale.views, pour.scale.resolution
    batch = next(iter(dm.train_dataloader()))
    B, Vs, Rr = d.frames_per_batch, d.n_source, d.rays_per_frame
    assert batch["src_images"].shape == (B, Vs, 3, R, R) and batch["src_images"].dtype == torch.float32
    assert batch["src_K"].shape == (B, Vs, 3, 3) and batch["src_E"].shape == (B, Vs, 4, 4)
    assert batch["rays_o"].shape == batch["rays_d"].shape == (B, Rr, 3)
    assert batch["rgb"].shape == (B, Rr, 3) and batch["fg"].shape == (B, Rr)
    torch.testing.assert_close(batch["rays_d"].norm(dim=-1), torch.ones(B, Rr))
    # About fg_fraction of the rays land on foreground pixels.
    assert batch["fg"].mean() >= d.fg_fraction - 0.05
    assert len(dm.train_set) == sum(read_episode(p, images=False).n_frames for p in index.episode_paths("train"))
    assert dm.n_views == V and "frame" in dm.origin(batch["ref"])


def test_rays_pass_through_their_pixels_and_colours_match(pour):
    index = DatasetIndex.from_config(pour)
    dm = build_datamodule(pour, index)
    dm.setup()
    item = dm.val_set.full_view(1)
    H, W = item.pop("hw")
    ep, t = dm.val_set.store.paths[dm.val_set.refs[1].episode], dm.val_set.refs[1].t
    e = read_episode(ep)
    src, held = dm.val_set.split_views(1, e.images.shape[1])
    assert held not in src and len(src) == min(pour.perception.data.n_source, e.images.shape[1] - 1)
    K, E = torch.from_numpy(e.intrinsics[held]), torch.from_numpy(e.extrinsics[held])
    x = item["rays_o"] + 0.8 * item["rays_d"]
    uv, _ = project(x[None], K[None, None], E[None, None])
    v, u = np.divmod(np.arange(H * W), W)
    np.testing.assert_allclose(uv[0, 0].numpy(), np.stack([u, v], -1) + 0.5, atol=1e-3)
    np.testing.assert_allclose(item["rgb"].numpy(), e.images[t, held].reshape(-1, 3) / 255.0, atol=1e-6)
    assert torch.equal(item["fg"] > 0, torch.from_numpy(e.masks[t, held].reshape(-1) > 0))


def test_validation_items_are_deterministic_and_held_out(pour):
    index = DatasetIndex.from_config(pour)
    dm = build_datamodule(pour, index)
    dm.setup()
    a, b = dm.val_set[0], dm.val_set[0]
    for k in a:
        assert torch.equal(a[k], b[k])
    V = dm.n_views
    for i in range(len(dm.val_set)):
        src, held = dm.val_set.split_views(i, V)
        assert held == i % V and held not in src


def test_no_training_episodes_is_an_error(pour, tmp_path):
    index = DatasetIndex.from_config(pour)
    index.meta["splits"]["train"] = []
    with pytest.raises(ValueError, match="no training episodes"):
        build_datamodule(pour, index).setup()
    with open_dict(pour):
        pour.perception.data.n_source = 99
    with pytest.raises(ValueError, match="n_source"):
        build_datamodule(pour, DatasetIndex.from_config(pour)).setup()
