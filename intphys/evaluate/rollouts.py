"""Roll a predictor out on one test episode and score every step against the simulator.

Glossary: T frames, H horizon, N predicted points, P simulator particles, M shape points.
Errors are per free material present in the scene (Chamfer, EMD), in metres.
EMD needs equal-size sets: both the prediction and the truth are thinned by farthest
point sampling to ``min(emd_points, N_m, P_m)`` points of material m.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from intphys.shared.materials import MATERIAL_OF_CLASS
from intphys.shared.pointsets import chamfer_distance, emd, fps_indices

Predictor = Callable[..., torch.Tensor]   # rollout(model, init_points, init_class, shape_points, horizon)


@dataclass
class RolloutResult:
    """Per-step errors of one rollout: material -> (H,) arrays; plus timing and health."""

    chamfer: dict[str, np.ndarray]
    emd: dict[str, np.ndarray]
    time_s: float
    steps: int
    finite: bool
    clamped: int
    pred: np.ndarray = field(repr=False)     # (H, N, 3)
    pred_class: np.ndarray = field(repr=False)
    max_speed_m_s: float = float("nan")      # fastest predicted point (nan without a frame time)
    # (step, class) pairs a decoding predictor (NeRF-dy) found empty and held from the step
    # before; None for predictors that do not decode.
    empty_decodes: int | None = None

    @property
    def mean_chamfer(self) -> float:
        vals = [v.mean() for v in self.chamfer.values() if len(v)]
        return float(np.mean(vals)) if vals else float("nan")

    @property
    def mean_emd(self) -> float:
        vals = [v.mean() for v in self.emd.values() if len(v)]
        return float(np.mean(vals)) if vals else float("nan")


def free_classes(classes: list[str], materials: list[str]) -> dict[int, str]:
    """Class id -> material for the free (predicted) classes of the scene."""
    return {i: MATERIAL_OF_CLASS[c] for i, c in enumerate(classes)
            if c in MATERIAL_OF_CLASS and MATERIAL_OF_CLASS[c] in materials}


def material_ids(free: dict[int, str]) -> dict[str, list[int]]:
    """Material -> its class ids, materials in sorted order (``free`` from ``free_classes``)."""
    return {m: [c for c, x in free.items() if x == m] for m in sorted(set(free.values()))}


def score_step(pred: np.ndarray, pred_class: np.ndarray, truth: np.ndarray, truth_class: np.ndarray,
               free: dict[int, str], emd_points: int) -> dict[str, tuple[float, float]]:
    """Chamfer and EMD per material for one frame: material -> (chamfer, emd).
    ``emd_points=0`` skips the EMD (nan)."""
    out = {}
    for material, ids in material_ids(free).items():
        p = pred[np.isin(pred_class, ids)]
        q = truth[np.isin(truth_class, ids)]
        if len(p) == 0 or len(q) == 0:
            out[material] = (float("nan"), float("nan"))
            continue
        pt, qt = torch.from_numpy(np.ascontiguousarray(p)), torch.from_numpy(np.ascontiguousarray(q))
        n = min(emd_points, len(p), len(q))
        e = float(emd(pt[fps_indices(p, n)], qt[fps_indices(q, n)])) if n > 0 else float("nan")
        out[material] = (float(chamfer_distance(pt, qt)), e)
    return out


def run_rollout(predict: Predictor, model, init_points: np.ndarray, init_class: np.ndarray,
                shape_points: dict[str, np.ndarray], truth: np.ndarray, truth_class: np.ndarray,
                horizon: int, free: dict[int, str], emd_points: int, bounds: np.ndarray,
                dt: float | None = None) -> RolloutResult:
    """Roll ``predict`` out for ``horizon`` steps from frame 0 and score the steps for
    which the truth has a frame (``truth (T, P, 3)``; steps past T - 1 are unscored).
    With the frame time ``dt`` (s) the result holds the fastest predicted point's speed."""
    t0 = time.perf_counter()
    out = predict(model, init_points, init_class, shape_points, horizon)
    pred, info = out if isinstance(out, tuple) else (out, None)
    clamped = info.n_clamped if info is not None else 0
    empty_decodes = getattr(info, "empty_decodes", None)
    elapsed = time.perf_counter() - t0
    pred = pred.numpy() if isinstance(pred, torch.Tensor) else np.asarray(pred)
    finite = bool(np.isfinite(pred).all())
    inside = bool(((pred >= bounds[0] - 1e-6) & (pred <= bounds[1] + 1e-6)).all()) if finite else False
    if not inside:
        clamped = max(clamped, 1)
    materials = sorted(set(free.values()))
    ch = {m: [] for m in materials}
    em = {m: [] for m in materials}
    scored = min(horizon, truth.shape[0] - 1)
    for k in range(scored if finite else 0):
        for m, (c, e) in score_step(pred[k], init_class, truth[k + 1], truth_class, free, emd_points).items():
            ch[m].append(c)
            em[m].append(e)
    speed = float("nan")
    if dt and finite and len(pred) and pred.shape[1]:
        path = np.concatenate([np.asarray(init_points, dtype=np.float64)[None], pred.astype(np.float64)])
        speed = float(np.linalg.norm(np.diff(path, axis=0), axis=-1).max() / dt)
    return RolloutResult({m: np.array(v) for m, v in ch.items()}, {m: np.array(v) for m, v in em.items()},
                         elapsed, horizon, finite, int(clamped), pred, init_class, speed, empty_decodes)


def hold_last(shape_points: dict[str, np.ndarray], frames: int) -> dict[str, np.ndarray]:
    """Extend each shape's (T, M, 3) points to ``frames`` frames by holding the last one
    (the shapes stop): for rollouts longer than the episode."""
    out = {}
    for name, pts in shape_points.items():
        if len(pts) >= frames:
            out[name] = pts[:frames]
        else:
            out[name] = np.concatenate([pts, np.repeat(pts[-1:], frames - len(pts), 0)])
    return out
