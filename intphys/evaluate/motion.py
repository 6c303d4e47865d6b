"""Scores that see motion, per free material: centroid motion against the simulator's,
centroid error and the density-matched Chamfer (also for the perception floor).

Glossary: H scored steps, N predicted points, P simulator particles, T frames. Step k
(0-based) of a rollout predicts frame k + 1; frame 0 is the start.

- ``motion_ratio``: with d_pred(k) = centroid of the prediction at step k minus the
  centroid of the start cloud and d_sim(k) = the simulator's centroid at frame k + 1 minus
  at frame 0, ``sum d_pred . d_sim / sum |d_sim|^2`` over every step of every episode of a
  split (sums, not a mean of ratios): 0 for copy-last, 1 for a cloud moved like the
  simulator's matter, 0.5 for one moved half as far.
- ``centroid_error``: mean over steps and episodes of |c_pred(k) - c_sim(k + 1)|, metres.
- ``chamfer_matched``: the Chamfer distance after the simulator's particles are thinned
  by farthest point sampling to the predicted cloud's size (the truth's density matched
  to the prediction's, so a sparse cloud is not charged for the particles it cannot
  have); mean over the whole rollout. ``late_chamfer``: mean over the last third, steps
  k >= floor(2H / 3) of each rollout's H steps.
- The perception floor: the same density-matched Chamfer of the inferred cloud of frame
  k + 1 against the simulator's particles at that frame, over the rollout's steps.
- ``particle_error`` (only where the prediction has correspondence: the
  ground-truth-particle baselines start from a subset of the simulator's particles and
  keep their order): mean over points of |x_pred(k) - x_sim(k + 1)| for the same
  particle, per step; ``mean`` over all steps, ``late`` over the last third, ``last`` at
  each rollout's last step, means over episodes. What the Chamfer cannot see: a sheet
  of grains slid in the wrong shape may still overlap the simulator's.

A step where the prediction or the simulator has no (finite) points of a material is
skipped and counted (``skipped_steps``), never averaged in as NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from intphys.evaluate.rollouts import material_ids
from intphys.shared.pointsets import late_start, matched_chamfer

# What sets the floor (``floor_source`` in metrics.json) -> the name the report, the plots
# and the CLI give it.
FLOOR_NAMES = {"inferred clouds": "perception floor", "particle subset": "subset floor"}

Series = tuple[np.ndarray, np.ndarray]   # values (H,) and valid (H,) bool: one score over one rollout


@dataclass
class MaterialMotion:
    """One material over one rollout's H steps; values are NaN where ``valid`` is False.

    d_pred, d_sim (H, 3): centroid displacements from frame 0 (predicted, simulated);
    centroid_error (H,) metres; chamfer (H,) density-matched Chamfer, metres."""

    d_pred: np.ndarray
    d_sim: np.ndarray
    centroid_error: np.ndarray
    chamfer: np.ndarray
    valid: np.ndarray


def _empty_motion(steps: int) -> MaterialMotion:
    nan3, nan = np.full((steps, 3), np.nan), np.full(steps, np.nan)
    return MaterialMotion(nan3, nan3.copy(), nan, nan.copy(), np.zeros(steps, bool))


def score_motion(pred: np.ndarray, pred_class: np.ndarray, start: np.ndarray, truth: np.ndarray,
                 truth_class: np.ndarray, free: dict[int, str]) -> dict[str, MaterialMotion]:
    """Motion scores per material of ``pred (H, N, 3)`` rolled out from ``start (N, 3)``
    (classes ``pred_class (N,)``) against ``truth (T, P, 3)`` (classes ``truth_class (P,)``);
    steps past frame T - 1 are not scored."""
    if pred.ndim != 3 or pred.shape[1:] != start.shape or len(pred_class) != len(start):
        raise ValueError(f"pred must be (H, N, 3) for start (N, 3) and pred_class (N,); got {pred.shape}, "
                         f"{start.shape}, {pred_class.shape}")
    steps = min(len(pred), len(truth) - 1)
    out = {}
    for material, ids in material_ids(free).items():
        p_mask, q_mask = np.isin(pred_class, ids), np.isin(truth_class, ids)
        if not p_mask.any() or not q_mask.any():
            out[material] = _empty_motion(steps)
            continue
        p = pred[:steps, p_mask].astype(np.float64)
        q = truth[:steps + 1, q_mask].astype(np.float64)
        m = _empty_motion(steps)
        m.valid = np.isfinite(p).all(axis=(1, 2))
        # One reduction per cloud, the same for the start: copy-last moves by exactly 0.
        c_pred = np.stack([x.mean(0) for x in p[m.valid]]).reshape(-1, 3)
        c_sim = np.stack([x.mean(0) for x in q[1:][m.valid]]).reshape(-1, 3)
        m.d_pred[m.valid] = c_pred - start[p_mask].astype(np.float64).mean(0)
        m.d_sim[m.valid] = c_sim - q[0].mean(0)
        m.centroid_error[m.valid] = np.linalg.norm(c_pred - c_sim, axis=1)
        for k in np.nonzero(m.valid)[0]:
            m.chamfer[k] = matched_chamfer(p[k], q[k + 1])
        out[material] = m
    return out


def floor_name(floor_source: str | None) -> str:
    """'perception floor' (inferred clouds, also when unknown) or 'subset floor' (the
    ground-truth-particle baseline's own particle subset)."""
    return FLOOR_NAMES.get(floor_source or "inferred clouds", "perception floor")


def perception_floor(clouds: list[tuple[np.ndarray, np.ndarray]], truth: np.ndarray, truth_class: np.ndarray,
                     free: dict[int, str], steps: int) -> dict[str, Series]:
    """Density-matched Chamfer per material of the inferred cloud of frame k + 1 against
    the simulator's particles of that frame, k = 0 .. steps - 1. ``clouds``: T pairs
    (points (K_t, 3), class_id (K_t,)); ``truth (T, P, 3)``, ``truth_class (P,)``."""
    if steps > min(len(clouds), len(truth)) - 1:
        raise ValueError(f"{steps} steps need {steps + 1} frames; the clouds have {len(clouds)}, "
                         f"the simulator {len(truth)}")
    out = {}
    for material, ids in material_ids(free).items():
        q_mask = np.isin(truth_class, ids)
        values, valid = np.full(steps, np.nan), np.zeros(steps, bool)
        for k in range(steps):
            pts, cls = clouds[k + 1]
            p = pts[np.isin(cls, ids)]
            if len(p) and q_mask.any():
                values[k], valid[k] = matched_chamfer(p, truth[k + 1, q_mask]), True
        out[material] = (values, valid)
    return out


def pooled_mean(series: list[Series], late: bool = False) -> float | None:
    """Mean of the valid values of all ``series`` pooled (each series' late third only
    with ``late``); None when there are none."""
    picked = []
    for values, valid in series:
        keep = valid.copy()
        if late:
            keep[:late_start(len(values))] = False
        picked.append(values[keep])
    vals = np.concatenate(picked) if picked else np.zeros(0)
    return float(vals.mean()) if len(vals) else None


def per_step_mean(series: list[Series]) -> list[float | None]:
    """Mean of the valid values at each step over ``series`` (they may differ in length);
    None at a step none of them has."""
    steps = max((len(v) for v, _ in series), default=0)
    total, count = np.zeros(steps), np.zeros(steps, int)
    for values, valid in series:
        idx = np.nonzero(valid)[0]
        total[idx] += values[idx]
        count[idx] += 1
    return [float(t / c) if c else None for t, c in zip(total, count)]


def skipped_steps(series: list[Series]) -> int:
    return int(sum((~valid).sum() for _, valid in series))


def motion_ratio(motions: list[MaterialMotion]) -> float | None:
    """``sum d_pred . d_sim / sum |d_sim|^2`` over the valid steps of ``motions``; None
    when the simulator's matter did not move (or no step is valid)."""
    dot = sum(float((m.d_pred[m.valid] * m.d_sim[m.valid]).sum()) for m in motions)
    sq = sum(float((m.d_sim[m.valid] ** 2).sum()) for m in motions)
    return dot / sq if sq > 0 else None


def _mean_of(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def summarise_motion(scores: list[dict[str, MaterialMotion]]) -> dict:
    """Split-level motion scores from per-episode ``score_motion`` results: per material
    motion_ratio, centroid_error, chamfer_matched, late_chamfer, skipped_steps; their
    means over materials; the matched Chamfer per step (mean over materials and episodes)."""
    mats = sorted({m for s in scores for m in s})
    by_mat = {m: [s[m] for s in scores if m in s] for m in mats}
    chamfer = {m: [(x.chamfer, x.valid) for x in xs] for m, xs in by_mat.items()}
    out = {
        "motion_ratio": {m: motion_ratio(xs) for m, xs in by_mat.items()},
        "centroid_error": {m: pooled_mean([(x.centroid_error, x.valid) for x in xs]) for m, xs in by_mat.items()},
        "chamfer_matched": {m: pooled_mean(s) for m, s in chamfer.items()},
        "late_chamfer": {m: pooled_mean(s, late=True) for m, s in chamfer.items()},
        "motion_skipped_steps": {m: skipped_steps(s) for m, s in chamfer.items()},
        "chamfer_matched_per_step": per_step_mean([x for s in chamfer.values() for x in s]),
    }
    out["chamfer_matched_mean"] = _mean_of(out["chamfer_matched"].values())
    out["late_chamfer_mean"] = _mean_of(out["late_chamfer"].values())
    return out


def particle_error(pred: np.ndarray, truth: np.ndarray, subset: np.ndarray, steps: int) -> np.ndarray:
    """Per step k = 0 .. steps - 1 the mean distance (m) of predicted point i to simulator
    particle ``subset[i]`` at frame k + 1: pred (H, N, 3), truth (T, P, 3), subset (N,)
    indices into the P particles -> (steps,). Not finite at a step with a non-finite point
    (``summarise_particle_error`` skips and counts it)."""
    if pred.shape[1] != len(subset):
        raise ValueError(f"the prediction has {pred.shape[1]} points for a subset of {len(subset)} particles")
    if steps > min(len(pred), len(truth) - 1):
        raise ValueError(f"{steps} steps need {steps} predicted and {steps + 1} simulator frames; "
                         f"there are {len(pred)} and {len(truth)}")
    d = np.linalg.norm(pred[:steps].astype(np.float64) - truth[1:steps + 1, subset], axis=-1)
    return d.mean(axis=1)


def summarise_particle_error(errors: list[np.ndarray]) -> dict:
    """Split-level ``particle_error`` from per-episode per-step errors: mean over all
    finite steps, over the late third, at the last step (means over episodes), and the
    per-step mean (None past an episode's end)."""
    series = [(e, np.isfinite(e)) for e in errors]
    lasts = [float(e[-1]) for e in errors if len(e) and np.isfinite(e[-1])]
    return {"mean": pooled_mean(series), "late": pooled_mean(series, late=True),
            "last": float(np.mean(lasts)) if lasts else None, "per_step": per_step_mean(series),
            "skipped_steps": skipped_steps(series)}


def summarise_floor(floors: list[dict[str, Series]]) -> dict:
    """Split-level perception floor from per-episode ``perception_floor`` results."""
    mats = sorted({m for f in floors for m in f})
    by_mat = {m: [f[m] for f in floors if m in f] for m in mats}
    return {"chamfer_matched": {m: pooled_mean(s) for m, s in by_mat.items()},
            "late_chamfer": {m: pooled_mean(s, late=True) for m, s in by_mat.items()},
            "skipped_steps": {m: skipped_steps(s) for m, s in by_mat.items()},
            "per_step": per_step_mean([x for s in by_mat.values() for x in s])}


def above_floor(late_chamfer: dict[str, float | None], floor_late: dict[str, float | None]) -> dict:
    """Per material: ``ratio`` late_chamfer / floor late mean and ``difference_m``
    late_chamfer - floor (None where either is missing; ratio None for a zero floor)."""
    out = {}
    for m, late in late_chamfer.items():
        floor = floor_late.get(m)
        if late is None or floor is None:
            out[m] = {"ratio": None, "difference_m": None}
        else:
            out[m] = {"ratio": late / floor if floor > 0 else None, "difference_m": late - floor}
    return out
