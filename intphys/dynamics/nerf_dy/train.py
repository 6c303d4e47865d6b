"""NeRF-dy's two training phases, as in the paper it comes from.

1. **Autoencoder** (``AutoencoderModule``, Lightning): encoder + field through volume
   rendering on the multi-view frames of the training episodes (the perception stage's
   data module: rays from every view, the encoder sees the frame's source views). Loss per
   batch of rays:

       rgb   = mean over foreground rays of |C_pred - C_true|^2
       class = mean over all rays of -log p(mask class of the ray's pixel)
               (p: the rendered class distribution; background = 1 - opacity)
       loss  = rgb_weight * rgb + class_weight * class + occupancy_weight * occupancy prior

   The occupancy prior is the perception model's (``perception.module.occupancy_prior``):
   it makes density a step at the surface, which the read-out threshold expects.
2. **Forward model** (``train_forward``, encoder and field frozen): the latents of every
   frame at the model's stride are computed once; windows of ``horizon`` steps from any
   frame are rolled out on the model's own latents and scored against the encoded frames,
   each latent dimension divided by its spread over the training frames (a scale-free
   loss). The validation episodes are rolled out whole from frame 0 every ``val_every``
   steps; the best state is kept. (The paper's time-contrastive term on the encoder is
   left out: the encoder here is trained by reconstruction only.)

Glossary: B batch, R rays, T_s frames at the stride, Z latent size, A action features.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass

import lightning as L
import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from intphys.dynamics.nerf_dy.model import NerfDy, render_latent
from intphys.perception.module import occupancy_prior
from intphys.shared.episode import read_episode
from intphys.shared.training import finite_or_raise

log = logging.getLogger(__name__)


class AutoencoderModule(L.LightningModule):
    """Phase 1. Batches are the perception data module's (``src_images`` (B, Vs, 3, H, W),
    ``src_E``, ``rays_o`` / ``rays_d`` (B, R, 3), ``rgb`` (B, R, 3), ``fg`` and ``cls`` (B, R))."""

    def __init__(self, model: NerfDy, lr: float, n_samples: int, occupancy_voxel: float, rgb_weight: float = 1.0,
                 class_weight: float = 0.1, occupancy_weight: float = 0.1, occupancy_solid_weight: float = 0.3):
        super().__init__()
        self.model = model
        self.lr, self.n_samples, self.occupancy_voxel = float(lr), int(n_samples), float(occupancy_voxel)
        self.rgb_weight, self.class_weight = float(rgb_weight), float(class_weight)
        self.occupancy_weight, self.occupancy_solid_weight = float(occupancy_weight), float(occupancy_solid_weight)

    def render(self, batch: dict, perturb: bool) -> dict[str, Tensor]:
        z = self.model.encode(batch["src_images"], batch["src_E"])
        return render_latent(self.model.field, z, batch["rays_o"], batch["rays_d"], self.model.lo, self.model.hi,
                             self.n_samples, perturb)

    def losses(self, out: dict[str, Tensor], batch: dict) -> dict[str, Tensor]:
        fg = batch["fg"]
        sq = ((out["rgb"] - batch["rgb"]) ** 2).mean(-1)
        rgb = (sq * fg).sum() / fg.sum().clamp(min=1.0)
        p_true = out["class_prob"].gather(-1, batch["cls"].unsqueeze(-1)).squeeze(-1)
        cls = -p_true.clamp(min=1e-5).log().mean()
        occ = occupancy_prior(out["sigma"], out["trans_after"], torch.ones_like(out["sigma"], dtype=torch.bool),
                              self.occupancy_voxel, self.occupancy_solid_weight)
        loss = self.rgb_weight * rgb + self.class_weight * cls + self.occupancy_weight * occ
        return {"loss": finite_or_raise(loss, "NeRF-dy autoencoder loss"), "rgb": rgb, "class": cls,
                "occupancy": occ}

    def training_step(self, batch: dict, batch_idx: int) -> Tensor:
        ls = self.losses(self.render(batch, perturb=True), batch)
        self.log_dict({f"train/{k}": v for k, v in ls.items()}, on_step=True, on_epoch=True,
                      batch_size=batch["rgb"].shape[0])
        return ls["loss"]

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        out = self.render(batch, perturb=False)
        ls = self.losses(out, batch)
        B = batch["rgb"].shape[0]
        fg = batch["fg"] > 0.5
        mse = ((out["rgb"] - batch["rgb"]) ** 2)[fg].mean() if fg.any() else out["rgb"].new_tensor(float("nan"))
        ls["psnr"] = -10.0 * torch.log10(mse.clamp(min=1e-10))
        ls["class_accuracy"] = (out["class_prob"].argmax(-1) == batch["cls"]).float().mean()
        self.log_dict({f"val/{k}": v for k, v in ls.items()}, on_epoch=True, batch_size=B)

    def configure_optimizers(self):
        return torch.optim.Adam(self.model.parameters(), lr=self.lr)


@dataclass
class LatentEpisode:
    """One episode in latent space: z (T_s, Z) of every frame at the stride, actions
    (T_s - 1, A); and its simulator particles at those frames (T_s, P, 3) with their class
    ids (P,), which the read-out threshold is chosen against (None when not read)."""

    name: str
    z: Tensor
    actions: Tensor
    positions: np.ndarray | None = None
    class_id: np.ndarray | None = None


@torch.no_grad()
def encode_episode(model: NerfDy, path, shape_names: list[str], chunk: int = 8) -> LatentEpisode:
    """Latents of every frame (at the model's stride) of the episode at ``path`` and its actions."""
    ep = read_episode(path, frame_stride=model.frame_stride)
    images = torch.from_numpy(ep.images)                                     # (T_s, V, H, W, 3) uint8
    E = torch.as_tensor(ep.extrinsics, dtype=torch.float32)
    z = torch.cat([model.encode(images[a:a + chunk], E.expand(len(images[a:a + chunk]), -1, -1, -1))
                   for a in range(0, len(images), chunk)])
    actions = model.actions([ep.shapes[n]["points"] for n in shape_names], len(images) - 1)
    return LatentEpisode(path.stem, finite_or_raise(z, f"NeRF-dy latents of {path}"), actions, ep.positions,
                         ep.class_id)


def latent_rollout(model: NerfDy, z0: Tensor, actions: Tensor) -> Tensor:
    """z0 (B, Z), actions (B, H, A) -> latents (B, H, Z) after each step."""
    out, z = [], z0
    for k in range(actions.shape[1]):
        z = model.step(z, actions[:, k])
        out.append(z)
    return torch.stack(out, 1)


def episode_error(model: NerfDy, episodes: list[LatentEpisode], scale: Tensor, copy_last: bool = False) -> float:
    """Mean normalised squared latent error of whole-episode rollouts from frame 0
    (``copy_last``: the frame-0 latent held)."""
    errs = []
    with torch.no_grad():
        for e in episodes:
            if len(e.z) < 2:
                continue
            pred = (e.z[:1].expand(len(e.z) - 1, -1)[None] if copy_last
                    else latent_rollout(model, e.z[:1], e.actions[None]))
            errs.append(float((((pred[0] - e.z[1:]) / scale) ** 2).mean()))
    return float(np.mean(errs)) if errs else float("nan")


def train_forward(model: NerfDy, train: list[LatentEpisode], val: list[LatentEpisode], steps: int, horizon: int,
                  batch_size: int, lr: float, val_every: int, seed: int, progress: bool = True,
                  latent_noise: float = 0.0, weight_decay: float = 0.0) -> dict:
    """Phase 2 (module docstring). Trains ``model.forward_model`` in place and leaves it at
    its best validation state; returns the curve and the best / copy-last errors.

    ``latent_noise``: Gaussian noise on each window's start latent, in units of each
    dimension's spread (a rollout feeds the model its own, imperfect latents);
    ``weight_decay``: AdamW's decoupled decay (a few hundred transitions train it)."""
    usable = [e for e in train if len(e.z) > horizon]
    if not usable:
        raise ValueError(f"NeRF-dy forward training: no training episode has more than horizon={horizon} "
                         "frames at the model's stride (dynamics.nerf_dy.forward_training.horizon)")
    z_all = torch.cat([e.z for e in train])
    scale = z_all.std(0).clamp(min=1e-6)
    model.forward_model.set_action_statistics(torch.cat([e.actions for e in train]))
    windows = [(i, t) for i, e in enumerate(usable) for t in range(len(e.z) - horizon)]
    rng = np.random.default_rng(seed)
    opt = torch.optim.AdamW(model.forward_model.parameters(), lr=lr, weight_decay=weight_decay)
    gen = torch.Generator().manual_seed(seed)
    check = val or usable
    copy_err = episode_error(model, check, scale, copy_last=True)
    best = (episode_error(model, check, scale), 0, copy.deepcopy(model.forward_model.state_dict()))
    curve = [{"step": 0, "val_error": best[0], "copy_last_error": copy_err}]
    bar = tqdm(range(1, steps + 1), desc="NeRF-dy forward model", unit="step", disable=not progress)
    for step in bar:
        pick = rng.integers(0, len(windows), batch_size)
        z0 = torch.stack([usable[windows[j][0]].z[windows[j][1]] for j in pick])
        acts = torch.stack([usable[windows[j][0]].actions[windows[j][1]:windows[j][1] + horizon] for j in pick])
        target = torch.stack([usable[windows[j][0]].z[windows[j][1] + 1:windows[j][1] + 1 + horizon] for j in pick])
        if latent_noise > 0:
            z0 = z0 + latent_noise * scale * torch.randn(z0.shape, generator=gen)
        loss = finite_or_raise((((latent_rollout(model, z0, acts) - target) / scale) ** 2).mean(),
                               "NeRF-dy forward-model loss")
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % val_every == 0 or step == steps:
            err = episode_error(model, check, scale)
            curve.append({"step": step, "train_loss": float(loss.detach()), "val_error": err,
                          "copy_last_error": copy_err})
            bar.set_postfix(val=f"{err:.3f}", copy_last=f"{copy_err:.3f}")
            if err < best[0]:
                best = (err, step, copy.deepcopy(model.forward_model.state_dict()))
    model.forward_model.load_state_dict(best[2])
    return {"curve": curve, "val_error": best[0], "best_step": best[1], "copy_last_error": copy_err}
