"""From rollouts to numbers: per-episode scores (motion, quantities), split-level
aggregates (mean Chamfer / EMD, timing, finite, bounded), the verdict against copy-last
and the numbers the CLI prints."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from intphys.evaluate.motion import MaterialMotion, score_motion, summarise_motion
from intphys.evaluate.quantities import Quantity, QuantitySeries, summarise_quantity
from intphys.evaluate.rollouts import RolloutResult
from intphys.shared.episode import Episode


@dataclass
class EpisodeScores:
    """One method's rollout of one episode: per-step errors, motion per material, scene quantities."""

    rollout: RolloutResult
    motion: dict[str, MaterialMotion]
    quantities: dict[str, QuantitySeries]


def score_episode(r: RolloutResult, ep: Episode, init_p: np.ndarray, free: dict[int, str],
                  quantities: dict[str, Quantity]) -> EpisodeScores:
    """Motion and scene quantities of rollout ``r`` (from ``init_p (N, 3)``) over the steps the simulator has."""
    pred = r.pred[:min(r.steps, ep.n_frames - 1)]
    return EpisodeScores(r, score_motion(pred, r.pred_class, init_p, ep.positions, ep.class_id, free),
                         {n: q.compute(ep, init_p, pred, r.pred_class) for n, q in quantities.items()})


def summarise_method(scores: list[EpisodeScores], quantities: dict[str, Quantity]) -> dict:
    """One method's split-level numbers (``aggregate``, ``summarise_motion``, quantities)."""
    return {**aggregate([s.rollout for s in scores]), **summarise_motion([s.motion for s in scores]),
            "quantities": {n: summarise_quantity([s.quantities[n] for s in scores], q.unit)
                           for n, q in quantities.items()}}


def versus_copy_last(ours: float, base: float, tolerance: float) -> str:
    """"beats copy-last" when ``ours`` is at least ``tolerance`` (relative) below the
    copy-last error ``base``, "does not beat copy-last" when that far above, else "ties copy-last"."""
    if not 0 <= tolerance < 1:
        raise ValueError(f"eval.tie_tolerance={tolerance}; allowed: a relative tolerance in [0, 1)")
    if abs(ours - base) < tolerance * base:
        return "ties copy-last"
    return "beats copy-last" if ours < base else "does not beat copy-last"


def copy_last_verdicts(results: dict, tolerance: float) -> dict[str, str]:
    """Per split with episodes: the learned mean Chamfer against copy-last's (``versus_copy_last``)."""
    ours, base = results["learned"], results["copy_last"]
    return {s: versus_copy_last(v["chamfer_mean"], base[s]["chamfer_mean"], tolerance) for s, v in ours.items()
            if v["episodes"] and v["chamfer_mean"] is not None and base[s]["chamfer_mean"] is not None}


def _first(by_split: dict, key: str):
    vals = [v[key] for v in by_split.values() if v.get(key) is not None]
    return vals[0] if vals else None


def aggregate(rs: list) -> dict:
    """Means over episodes: per material and overall, per-step curves, timing, health."""
    if not rs:
        return {"episodes": 0, "chamfer_mean": None, "emd_mean": None}
    mats = sorted(rs[0].chamfer)
    out = {"episodes": len(rs), "finite": all(r.finite for r in rs), "clamped": sum(r.clamped for r in rs),
           "max_speed_m_s": max_speed(rs)}
    if any(r.empty_decodes is not None for r in rs):
        out["empty_decodes"] = sum(r.empty_decodes or 0 for r in rs)
    for metric in ("chamfer", "emd"):
        per_mat = {}
        for m in mats:
            vals = [getattr(r, metric)[m] for r in rs if len(getattr(r, metric)[m])]
            per_mat[m] = float(np.nanmean(np.concatenate(vals))) if vals else None
        out[metric] = per_mat
        out[f"{metric}_mean"] = float(np.nanmean([v for v in per_mat.values() if v is not None])) \
            if any(v is not None for v in per_mat.values()) else None
        # Per-step curve averaged over materials and episodes (episodes may differ in length).
        steps = max(len(getattr(r, metric)[m]) for r in rs for m in mats)
        curve = np.full((len(rs) * len(mats), steps), np.nan)
        for i, r in enumerate(rs):
            for j, m in enumerate(mats):
                v = getattr(r, metric)[m]
                curve[i * len(mats) + j, :len(v)] = v
        out[f"{metric}_per_step"] = np.nanmean(curve, axis=0).tolist() if steps else []
    out["time_per_rollout_s"] = float(np.median([r.time_s for r in rs]))
    out["time_per_step_s"] = float(np.median([r.time_s / max(r.steps, 1) for r in rs]))
    return out


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def summary_numbers(metrics: dict) -> dict:
    """What the CLI prints after a run (``intphys.run_summary.pipeline_summary``)."""
    ours, base = metrics["methods"]["learned"], metrics["methods"]["copy_last"]
    return {
        "chamfer": {s: v["chamfer_mean"] for s, v in ours.items()},
        "emd": {s: v["emd_mean"] for s, v in ours.items()},
        "copy_last_chamfer": {s: v["chamfer_mean"] for s, v in base.items()},
        "bf16_chamfer": {s: v["chamfer_mean"] for s, v in metrics["methods"].get("learned_bf16", {}).items()},
        "beats_copy_last": metrics["beats_copy_last"],
        "versus_copy_last": metrics["versus_copy_last"],
        "late_chamfer": {s: v.get("late_chamfer_mean") for s, v in ours.items()},
        "copy_last_late_chamfer": {s: v.get("late_chamfer_mean") for s, v in base.items()},
        "floor_late_chamfer": {s: _mean(f["late_chamfer"].values()) for s, f in metrics["perception_floor"].items()},
        "floor_source": metrics.get("floor_source", "inferred clouds"),
        "motion_ratio": {s: v.get("motion_ratio") or {} for s, v in ours.items()},
        "quantity_last_error": {s: {n: q["last_abs_error"] for n, q in v.get("quantities", {}).items()}
                                for s, v in ours.items()},
        "perception_chamfer": metrics["perception_chamfer"],
        "timings": metrics["timings"],
        "stability": [{k: r[k] for k in ("case", "finite", "bounded") if k in r} for r in metrics["stability"]],
    }


def max_speed(rs: list) -> float | None:
    """Fastest predicted point over rollouts ``rs`` (m/s); None when no rollout has one."""
    speeds = [r.max_speed_m_s for r in rs if np.isfinite(r.max_speed_m_s)]
    return float(max(speeds)) if speeds else None


def bounded(finite: bool, speed: float | None, cfg) -> bool:
    """A rollout stays physical: finite, and no predicted point faster than the speed
    every simulated episode must stay under (``generate.checks.max_speed_m_s``). Points
    clamped at the scene's floor are matter resting on the table, not a divergence, so
    the clamp count is reported beside this, not part of it."""
    return bool(finite and speed is not None and speed <= float(cfg.generate.checks.max_speed_m_s))
