"""The NeRF-dy baseline: its networks, actions, read-out, forward training and stage."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import open_dict
from torch import nn

from intphys.dynamics.nerf_dy.model import NerfDy, ViewEncoder, anchor_indices, render_latent, shape_actions
from intphys.dynamics.nerf_dy.readout import (
    NerfDyPredictor,
    Readout,
    choose_threshold,
    decode_cloud,
    match_counts,
    nerf_dy_rollout,
    resample,
)
from intphys.dynamics.nerf_dy.train import LatentEpisode, episode_error, train_forward
from intphys.points.extract import Grid

BOUNDS = [[-0.5, -0.5, 0.0], [0.5, 0.5, 1.0]]


def tiny_config(**over):
    cfg = {"latent": 8, "encoder_channels": [4, 8], "field": {"width": 16, "n_blocks": 2, "n_freqs": 2},
           "forward": {"hidden": 32, "layers": 2}, "bounds": BOUNDS, "n_classes": 3, "shape_points": [5],
           "n_anchors": 2, "frame_stride": 1, "classes": ["fluid", "cube", "target_container"],
           "shapes": ["target_container"]}
    cfg.update(over)
    return cfg


def test_the_encoder_gives_one_latent_whatever_the_order_of_the_views():
    torch.manual_seed(0)
    enc = ViewEncoder(8, (4, 8))
    images, E = torch.rand(2, 3, 3, 16, 16), torch.randn(2, 3, 4, 4)
    z = enc(images, E)
    assert z.shape == (2, 8)
    perm = torch.tensor([2, 0, 1])
    assert torch.allclose(enc(images[:, perm], E[:, perm]), z, atol=1e-6)
    # Each frame's latent depends on its own views only.
    assert torch.allclose(enc(images[:1], E[:1]), z[:1], atol=1e-6)


def test_rendered_class_distribution_sums_to_one_and_empty_space_is_background():
    torch.manual_seed(0)
    model = NerfDy(tiny_config())
    z = torch.randn(2, 8)
    o = torch.tensor([0.0, 0.0, -1.0]).expand(2, 5, 3).contiguous()
    d = torch.tensor([0.0, 0.0, 1.0]).expand(2, 5, 3).contiguous()
    out = render_latent(model.field, z, o, d, model.lo, model.hi, 8, perturb=False)
    assert out["class_prob"].shape == (2, 5, 3)
    assert torch.allclose(out["class_prob"].sum(-1), torch.ones(2, 5), atol=1e-5)
    model.field.density_bias = -60.0          # no density anywhere
    empty = render_latent(model.field, z, o, d, model.lo, model.hi, 8, perturb=False)
    assert torch.allclose(empty["acc"], torch.zeros(2, 5), atol=1e-6)
    assert torch.allclose(empty["class_prob"][..., 0], torch.ones(2, 5), atol=1e-5)
    assert torch.allclose(empty["rgb"], torch.ones(2, 5, 3), atol=1e-5)     # the white background


def test_actions_are_the_anchors_and_their_displacement():
    assert anchor_indices(5, 2).tolist() == [0, 4]
    pts = np.zeros((3, 5, 3), np.float32)
    pts[:, :, 0] = np.arange(5)                   # a rod along x ...
    pts[1] += [0.0, 0.1, 0.0]                     # ... moved +0.1 in y at frame 1
    a = shape_actions([pts], 2, steps=2)
    assert a.shape == (2, 12)
    np.testing.assert_allclose(a[0].reshape(2, 6), [[0, 0, 0, 0, 0.1, 0], [4, 0, 0, 0, 0.1, 0]], atol=1e-6)
    np.testing.assert_allclose(a[1].reshape(2, 6), [[0, 0.1, 0, 0, -0.1, 0], [4, 0.1, 0, 0, -0.1, 0]], atol=1e-6)
    with pytest.raises(ValueError, match="3 steps need 4"):
        shape_actions([pts], 2, steps=3)


def test_decoded_clouds_take_the_start_clouds_counts_and_keep_a_lost_class():
    rng = np.random.default_rng(0)
    a = rng.random((5, 3)).astype(np.float32)
    b = rng.random((2, 3)).astype(np.float32)
    three = resample(a, 3)
    assert three.shape == (3, 3) and len({tuple(p) for p in three}) == 3
    five = resample(b, 5)                          # fewer points than asked: all of them, then repeats
    assert {tuple(p) for p in five} == {tuple(p) for p in b}
    init_class = np.array([1, 1, 2, 1, 2])
    previous = np.full((5, 3), 9.0, np.float32)
    out, missing = match_counts(a, np.ones(5, np.uint8), init_class, previous)
    assert missing == 1                            # class 2 was not decoded: its rows keep the step before
    np.testing.assert_array_equal(out[init_class == 2], previous[init_class == 2])
    assert all(any(np.allclose(p, q) for q in a) for p in out[init_class == 1])


class BallField(nn.Module):
    """Opaque inside a 0.2 m ball at the box centre; class 1 for x < 0, class 2 otherwise."""

    def forward(self, x, z):
        inside = (x - torch.tensor([0.0, 0.0, 0.5])).norm(dim=-1) < 0.2
        sigma = inside.float() * 1e4
        logits = torch.stack([-x[..., 0], x[..., 0]], -1)
        return sigma, logits, torch.zeros_like(x)


def test_decode_reads_the_occupied_cells_with_the_fields_own_labels():
    model = NerfDy(tiny_config())
    model.field = BallField()
    grid = Grid((0.0, 0.0, 0.5), 1.0, 20)
    pts, cls = decode_cloud(model, torch.zeros(8), Readout.of(grid), 0.9, classes=(1, 2))
    assert len(pts) > 0
    assert (np.linalg.norm(pts - [0, 0, 0.5], axis=1) < 0.2).all()
    assert (cls[pts[:, 0] < 0] == 1).all() and (cls[pts[:, 0] > 0] == 2).all()
    only_one, cls1 = decode_cloud(model, torch.zeros(8), Readout.of(grid), 0.9, classes=(1,))
    assert (cls1 == 1).all() and len(only_one) < len(pts)


class GradedBall(nn.Module):
    """One-voxel occupancy 1 - r / 0.4 around the box centre (0 beyond): the cloud read at
    threshold t is the ball of radius 0.4 (1 - t); every point is class 1."""

    def __init__(self, voxel):
        super().__init__()
        self.voxel = voxel

    def forward(self, x, z):
        r = (x - torch.tensor([0.0, 0.0, 0.5])).norm(dim=-1)
        occ = (1 - r / 0.4).clamp(0, 0.999)
        sigma = -torch.log1p(-occ) / self.voxel
        return sigma, torch.stack([torch.ones_like(r), -torch.ones_like(r)], -1), torch.zeros_like(x)


def test_the_threshold_is_the_one_whose_clouds_match_the_particles():
    grid = Grid((0.0, 0.0, 0.5), 1.0, 24)
    model = NerfDy(tiny_config())
    model.field = GradedBall(grid.voxel)
    pts = grid.points().numpy()
    truth = pts[np.linalg.norm(pts - [0, 0, 0.5], axis=1) < 0.2]          # the ball read at t = 0.5
    best, scores = choose_threshold(model, [torch.zeros(8)], [(truth, np.ones(len(truth), np.uint8))],
                                    Readout.of(grid), (1,), [0.9, 0.5, 0.2])
    assert best == 0.5 and scores[0.5] < min(scores[0.9], scores[0.2])
    assert scores[0.5] < grid.voxel                                        # the same cells, up to the edge
    # A class the decoder never gives costs 1 m per frame.
    _, missing = choose_threshold(model, [torch.zeros(8)], [(truth, np.full(len(truth), 2, np.uint8))],
                                  Readout.of(grid), (2,), [0.5])
    assert missing[0.5] == 1.0


def test_a_rollout_from_images_has_the_start_clouds_shape():
    torch.manual_seed(0)
    model = NerfDy(tiny_config()).eval()
    model.field = BallField()
    bound = NerfDyPredictor(model, Grid((0.0, 0.0, 0.5), 1.0, 12), 0.9, (1, 2)).bind(
        np.zeros((3, 16, 16, 3), np.uint8), np.tile(np.eye(4, dtype=np.float32), (3, 1, 1)))
    init_p, init_c = np.zeros((6, 3), np.float32), np.array([1, 1, 1, 2, 2, 2])
    shapes = {"target_container": np.zeros((4, 5, 3), np.float32)}
    pred, info = nerf_dy_rollout(bound, init_p, init_c, shapes, 3)
    assert pred.shape == (3, 6, 3) and info.empty_decodes == 0
    assert (pred[:, init_c == 1, 0] < 0).all() and (pred[:, init_c == 2, 0] > 0).all()


def linear_latent_episodes(n, frames, seed, W):
    """z_{t+1} = z_t + W a_t with random actions: a toy latent dynamics with a known answer."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        a = torch.as_tensor(rng.normal(size=(frames - 1, W.shape[1])), dtype=torch.float32)
        z = [torch.as_tensor(rng.normal(size=W.shape[0]), dtype=torch.float32)]
        for t in range(frames - 1):
            z.append(z[-1] + a[t] @ W.T)
        out.append(LatentEpisode(f"toy{i}", torch.stack(z), a))
    return out


def test_the_forward_model_learns_a_toy_latent_dynamics_and_beats_copy_last():
    torch.manual_seed(0)
    model = NerfDy(tiny_config())
    W = torch.randn(8, 12) * 0.3
    train = linear_latent_episodes(40, 10, 0, W)
    val = linear_latent_episodes(2, 10, 1, W)
    out = train_forward(model, train, val, steps=1000, horizon=3, batch_size=32, lr=3e-3, val_every=100, seed=0,
                        progress=False)
    assert out["val_error"] < 0.25 * out["copy_last_error"], out
    assert out["curve"][0]["val_error"] == pytest.approx(out["copy_last_error"])   # it starts as copy-last
    scale = torch.cat([e.z for e in train]).std(0)
    assert episode_error(model, val, scale) == pytest.approx(out["val_error"], rel=1e-5)   # the best state is kept


def test_forward_training_names_the_horizon_it_cannot_fill():
    model = NerfDy(tiny_config())
    short = linear_latent_episodes(2, 3, 0, torch.zeros(8, 12))
    with pytest.raises(ValueError, match="horizon=4"):
        train_forward(model, short, [], steps=1, horizon=4, batch_size=2, lr=1e-3, val_every=1, seed=0, progress=False)


def test_the_config_check_names_a_bad_nerf_dy_key(make_cfg):
    from intphys.shared.config import ConfigError, validate

    cfg = make_cfg(["baseline=nerf_dy"])
    validate(cfg)
    with open_dict(cfg):
        cfg.dynamics.nerf_dy.autoencoder.max_steps = 0
    with pytest.raises(ConfigError, match="dynamics.nerf_dy.autoencoder.max_steps=0"):
        validate(cfg)


@pytest.mark.slow
def test_the_stage_trains_saves_and_the_evaluation_scores_it(make_cfg, tmp_path):
    """One batch of each phase on the analytic FluidPour data; then the evaluate stage on
    our (one-batch) clouds: NeRF-dy's rows, no dense / sparse stiff cases."""
    from intphys.dynamics import stage as dynamics_stage
    from intphys.evaluate import stage as evaluate_stage
    from intphys.generate.synthetic import write_synthetic_dataset
    from intphys.perception import stage as perception_stage
    from intphys.points import stage as points_stage

    cfg = make_cfg(["scenario=fluid_pour", "baseline=nerf_dy", "debug=fast", "logger=none",
                    "eval.stiff_cases=[long_horizon,dense_cloud]"])
    with open_dict(cfg):
        cfg.paths.output_dir = str(tmp_path / "run")
    write_synthetic_dataset(cfg)
    perception_stage.run(cfg)
    points_stage.run(cfg)
    summary = dynamics_stage.run(cfg)
    assert summary["baseline"] == "nerf_dy" and summary["checkpoint"].endswith("nerf_dy.pt")
    assert np.isfinite(summary["forward_val_error"]) and summary["val_psnr"] > 0
    out = evaluate_stage.run(cfg)
    metrics = json.loads(Path(out["metrics"]).read_text())
    assert metrics["model"] == "nerf_dy" and set(metrics["methods"]) == {"learned", "copy_last"}
    assert metrics["methods"]["learned"]["test"]["episodes"] >= 1
    cases = {r["case"] for r in metrics["stability"]}
    assert "long_horizon" in cases and "dense_cloud" not in cases


@pytest.mark.slow
def test_an_interrupted_run_resumes_its_autoencoder_and_a_finished_one_is_reused(make_cfg):
    """Two real autoencoder steps; the files removed as if the run died at the end of
    phase 1: the rerun resumes from last.ckpt at its step budget (no step more) and still
    reports its validation; a third run reuses the finished key; a run that differs only
    in the forward model's training reuses the autoencoder (its own folder and key)."""
    from intphys.dynamics.nerf_dy import stage as nerf_dy_stage
    from intphys.generate.synthetic import write_synthetic_dataset

    cfg = make_cfg(["scenario=fluid_pour", "baseline=nerf_dy", "logger=none",
                    "dynamics.nerf_dy.autoencoder.max_steps=2", "dynamics.nerf_dy.autoencoder.frames_per_epoch=4",
                    "dynamics.nerf_dy.autoencoder.val_frames=2", "dynamics.nerf_dy.forward_training.steps=3",
                    "dynamics.nerf_dy.forward_training.horizon=2"])
    write_synthetic_dataset(cfg)
    first = nerf_dy_stage.run(cfg)
    out, ae_dir = Path(first["checkpoint"]).parent, Path(first["autoencoder_checkpoint"]).parent
    assert ae_dir != out and ae_dir.name.startswith("autoencoder-")
    assert first["steps"] == 2 and (ae_dir / "last.ckpt").exists() and first["val_loss"] is not None
    assert not first.get("autoencoder_reused")
    for done in (out / "summary.json", out / nerf_dy_stage.MODEL_FILE, ae_dir / nerf_dy_stage.AUTOENCODER_DONE):
        done.unlink()
    again = nerf_dy_stage.run(cfg)
    assert again["steps"] == 2 and again["val_loss"] == pytest.approx(first["val_loss"], rel=1e-4)
    assert (out / nerf_dy_stage.MODEL_FILE).exists() and (ae_dir / nerf_dy_stage.AUTOENCODER_DONE).exists()
    assert nerf_dy_stage.run(cfg) == again

    other_cfg = copy.deepcopy(cfg)     # the same (analytic) dataset, another phase 2
    other_cfg.dynamics.nerf_dy.forward_training.steps = 4
    other = nerf_dy_stage.run(other_cfg)
    assert Path(other["checkpoint"]).parent != out
    assert other["autoencoder_reused"] and other["autoencoder_checkpoint"] == again["autoencoder_checkpoint"]
    assert other["val_loss"] == pytest.approx(again["val_loss"], rel=1e-6)
