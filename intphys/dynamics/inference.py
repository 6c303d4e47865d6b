"""Using a trained dynamics model: ``load_dynamics`` and ``rollout`` (the evaluation stage's API).

Glossary: N free points of the start cloud, M_i points of shape i, T_s shape frames,
H horizon, n_s the model's history length.

    model = load_dynamics("<dataset>/dynamics/<key>/best.ckpt")      # a ParticleSimulator, eval mode
    pred = rollout(model, init_points, init_class, shape_points, horizon)   # (H, N, 3)

``init_points`` (N, 3) is one cloud at the start frame t0 (inferred, or simulator
particles for the ground-truth baseline); ``init_class`` (N,) its dataset class ids
(every one must be a free material of the model's scene). ``shape_points`` lists, per
shape in the dataset's shape order, its surface points ``(T_s, M_i, 3)`` at frames
t0 - n_past .. t0 + H (``n_past`` defaults to ``T_s - 1 - H``; fewer than n_s - 1 past
frames are padded with the first frame: the shape was at rest). Shape points are
thinned exactly as in training. ``pred[k]`` is the cloud at frame t0 + 1 + k, same
point order as ``init_points``. Free points start with zero history unless
``init_history`` (N, n_s, 3) metres/frame is given; each keeps its own predicted
history afterwards. Positions are clamped into the scene bounds; ``return_info=True``
also returns the ``StepInfo`` (clamped count, neighbours).

The copy-last baseline with the same signature is ``intphys.dynamics.copy_last.rollout``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from intphys.dynamics.physics import ParticleSimulator, StepInfo
from intphys.shared.pointsets import voxel_subsample
from intphys.shared.training import finite_or_raise, load_checkpoint

log = logging.getLogger(__name__)
SIMULATOR_KEY = "simulator_config"


def load_dynamics(checkpoint: str | Path, map_location: str = "cpu") -> ParticleSimulator:
    """Rebuild the simulator stored in a DynamicsModule checkpoint (self-contained: the
    config and the normalisation buffers travel in it). Returns it in eval mode."""
    ckpt = load_checkpoint(checkpoint, map_location)
    if SIMULATOR_KEY not in ckpt:
        raise ValueError(f"{checkpoint} is not a dynamics checkpoint (no {SIMULATOR_KEY!r})")
    sim = ParticleSimulator.from_config(ckpt[SIMULATOR_KEY])
    prefix = "simulator."
    sim.load_state_dict({k[len(prefix):]: v for k, v in ckpt["state_dict"].items() if k.startswith(prefix)})
    return sim.eval()


def _as_tensor(x, dtype=torch.float32) -> torch.Tensor:
    return x.to(dtype) if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x), dtype=dtype)


def shape_sequence(model: ParticleSimulator, shape_points: Sequence | Mapping, horizon: int,
                   n_past: int | None = None) -> torch.Tensor:
    """(n_s + H, S, 3) model-ready shape frames t0+1-n_s .. t0+H from per-shape (T_s, M_i, 3)."""
    shapes = list(shape_points.values()) if isinstance(shape_points, Mapping) else list(shape_points)
    n_s = model.n_history
    seqs = []
    for pts in shapes:
        pts = _as_tensor(pts)
        if pts.ndim != 3 or pts.shape[-1] != 3:
            raise ValueError(f"shape points must be (T_s, M, 3), got {tuple(pts.shape)}")
        past = pts.shape[0] - 1 - horizon if n_past is None else int(n_past)
        if past < 0 or pts.shape[0] < past + 1 + horizon:
            raise ValueError(f"shape points have {pts.shape[0]} frames; need n_past + 1 + horizon "
                             f"= {max(past, 0) + 1 + horizon}")
        frames = np.clip(np.arange(past + 1 - n_s, past + horizon + 1), 0, None)
        pts = pts[torch.as_tensor(frames)]
        idx = voxel_subsample(pts[0].numpy(), model.shape_spacing)
        seqs.append(pts[:, torch.as_tensor(idx, dtype=torch.long)])
    if not seqs:
        return torch.zeros(n_s + horizon, 0, 3)
    return finite_or_raise(torch.cat(seqs, dim=1), "shape points")


@torch.no_grad()
def rollout(model: ParticleSimulator, init_points, init_class, shape_points: Sequence | Mapping,
            horizon: int, n_past: int | None = None, init_history=None, return_info: bool = False,
            bf16: bool = False):
    """Predict ``horizon`` frames from one cloud (module docstring). Returns (H, N, 3) float32
    (and the ``StepInfo`` with ``return_info``). ``bf16`` runs the network's products in
    bfloat16 (faster on CPUs with AMX/AVX-512 BF16; positions stay float32)."""
    if horizon < 0:
        raise ValueError(f"horizon={horizon}; allowed: an integer >= 0")
    dev = model.bounds.device
    pos = finite_or_raise(_as_tensor(init_points).reshape(-1, 3), "initial points").to(dev)
    cls = _as_tensor(init_class, torch.long).reshape(-1).to(dev)
    if len(cls) != len(pos):
        raise ValueError(f"init_class has {len(cls)} entries for {len(pos)} points")
    if len(cls) and (cls.min() < 0 or cls.max() >= len(model.kind_of_class)):
        raise ValueError(f"class ids must lie in 0..{len(model.kind_of_class) - 1}")
    kind = model.kind_of_class[cls]
    if (kind < 0).any():
        bad = sorted(set(cls[kind < 0].tolist()))
        raise ValueError(f"class ids {bad} are not free materials {model.materials} "
                         f"(classes {model.config['classes']})")
    info = StepInfo()
    if len(pos) == 0 or horizon == 0:
        out = pos.new_zeros(horizon, len(pos), 3)
        return (out, info) if return_info else out
    seq = shape_sequence(model, shape_points, horizon, n_past).to(dev)
    hist = None if init_history is None else finite_or_raise(_as_tensor(init_history), "initial history").to(dev)
    batch = torch.zeros(len(pos), dtype=torch.long, device=dev)
    state = model.init_state(pos, kind, batch, hist)
    shape_batch = torch.zeros(seq.shape[1], dtype=torch.long, device=dev)
    before, model.bf16 = model.bf16, bool(bf16)
    try:
        preds = model.rollout(state, seq, shape_batch, 1, horizon, info)
    finally:
        model.bf16 = before
    out = torch.stack(preds).cpu()
    if info.n_clamped:
        log.debug("rollout: %d point-steps clamped into the scene bounds", info.n_clamped)
    return (out, info) if return_info else out
