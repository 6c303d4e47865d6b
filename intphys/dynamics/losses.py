"""The multi-step rollout loss: Chamfer per material + spacing (+ optional EMD, position).

Glossary: B samples, H rollout steps, N predicted free points (packed over samples),
K_k target points at step k (packed), M materials present in the scene.

    loss = sum_m chamfer_m + w_spacing * spacing + w_emd * sum_m emd_m + w_pos * position

Every term is a mean over steps and samples. ``chamfer_m`` compares the predicted and
target points of material m only (a term is skipped, and counted, when one side has no
points of m: an inferred frame may miss a cube). ``spacing`` penalises predicted pairs
closer than d_min within a sample (all materials together). ``position`` is the mean
squared distance to the corresponding targets in units of ``position_scale`` (the
simulator's acceleration unit g dt^2): at the first step this is exactly the squared
error of the normalised acceleration that learned simulators train on, later steps add
the rollout's drift. It exists only for data with correspondence (the
ground-truth-particle baseline). Terms whose weight is 0 are not computed.

``thin`` (``dynamics.loss.thin_targets``) first thins each target material to the
predicted count where the target has more points: the prediction keeps the start cloud's
N points while a later inferred cloud may hold several times as many, and against all of
them the EMD is a partial matching that N points can satisfy inside the densest part of
the target (the liquid pooled in a container), leaving the rest uncovered. ``random``
keeps a uniform random subset (the target's density), ``fps`` a farthest point sample
(its extent, as the evaluation's density-matched Chamfer thins the simulator).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from intphys.shared.config import THIN_TARGETS
from intphys.shared.pointsets import chamfer_distance, emd, fps_indices, spacing_loss


@dataclass(frozen=True)
class LossWeights:
    """Weights of the loss terms, named as in ``dynamics.loss``; 0 switches a term off."""

    chamfer_weight: float = 1.0
    spacing_weight: float = 10.0
    emd_weight: float = 0.0
    position_weight: float = 0.0


def _mean(xs: list[torch.Tensor], like: torch.Tensor) -> torch.Tensor:
    return torch.stack(xs).mean() if xs else like.new_zeros(())


def thin_target(q: torch.Tensor, n: int, how: str | None, generator: torch.Generator | None = None) -> torch.Tensor:
    """``q (K, 3)`` thinned to ``n`` points when K > n (``how``: ``random`` or ``fps``;
    None keeps every point). ``generator`` draws the random subset (None: torch's)."""
    if how is None or len(q) <= n:
        return q
    if how == "random":
        return q[torch.randperm(len(q), generator=generator)[:n].to(q.device)]
    if how == "fps":
        return q[torch.as_tensor(fps_indices(q.detach().cpu().numpy(), n), device=q.device)]
    raise ValueError(f"thin_targets={how!r}; allowed: {' | '.join(map(str, THIN_TARGETS))}")


def rollout_loss(preds: Sequence[torch.Tensor], kind: torch.Tensor, batch: torch.Tensor,
                 targets: Sequence[dict], n_samples: int, materials: Sequence[str], weights: LossWeights,
                 d_min: float, correspondence: bool = False, position_scale: float = 1.0,
                 thin: str | None = None, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    """Loss terms of one rollout.

    preds: H tensors (N, 3); kind (N,) material index, batch (N,) sample index of the
    predicted points; targets: H dicts with ``pos`` (K_k, 3), ``kind`` (K_k,), ``batch``
    (K_k,). With ``correspondence`` the targets list the same points in the same order.
    ``thin`` / ``generator``: the per-material thinning of the targets for the Chamfer and
    EMD terms (module docstring); the position term always sees every target point.
    Returns ``loss`` plus each computed term (``chamfer``, ``chamfer_<material>``,
    ``spacing``, ``emd``, ``position``) and ``skipped`` (count of one-sided terms).
    """
    like = preds[0] if len(preds) else kind.new_zeros((), dtype=torch.float32)
    per_mat: dict[str, list] = {m: [] for m in materials}
    per_emd: dict[str, list] = {m: [] for m in materials}
    spacing, position = [], []
    skipped = 0
    for pred, tgt in zip(preds, targets):
        for b in range(n_samples):
            in_b = batch == b
            t_in_b = tgt["batch"] == b
            for mi, m in enumerate(materials):
                p = pred[in_b & (kind == mi)]
                q = tgt["pos"][t_in_b & (tgt["kind"] == mi)]
                if len(p) == 0 or len(q) == 0:
                    skipped += int(len(p) != len(q))
                    continue
                q = thin_target(q, len(p), thin, generator)
                if weights.chamfer_weight:
                    per_mat[m].append(chamfer_distance(p, q))
                if weights.emd_weight:
                    per_emd[m].append(emd(p, q))
            if weights.spacing_weight:
                spacing.append(spacing_loss(pred[in_b], d_min))
        if weights.position_weight and correspondence:
            position.append((pred - tgt["pos"]).square().sum(-1).mean() / position_scale ** 2)
    terms: dict[str, torch.Tensor] = {}
    total = like.new_zeros(())
    if weights.chamfer_weight:
        chamfers = {m: _mean(v, like) for m, v in per_mat.items()}
        terms.update({f"chamfer_{m}": c for m, c in chamfers.items()})
        terms["chamfer"] = sum(chamfers.values(), like.new_zeros(()))
        total = total + weights.chamfer_weight * terms["chamfer"]
    if weights.spacing_weight:
        terms["spacing"] = _mean(spacing, like)
        total = total + weights.spacing_weight * terms["spacing"]
    if weights.emd_weight:
        terms["emd"] = sum((_mean(v, like) for v in per_emd.values()), like.new_zeros(()))
        total = total + weights.emd_weight * terms["emd"]
    if weights.position_weight and correspondence:
        terms["position"] = _mean(position, like)
        total = total + weights.position_weight * terms["position"]
    terms["loss"] = total
    terms["skipped"] = like.new_tensor(float(skipped))
    return terms
