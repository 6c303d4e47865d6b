"""Stiff and extreme cases: rollouts twice the episode long, clouds 4x denser and 4x
sparser than inferred, and episodes generated with actions twice as fast. Each case
reports finite, bounded (no point faster than the simulator's own speed limit), the
clamped count and the mean Chamfer."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from intphys.evaluate.methods import learned_rollout
from intphys.evaluate.rollouts import hold_last, run_rollout
from intphys.evaluate.summary import bounded, max_speed
from intphys.generate.stage import generate_isolated
from intphys.shared.config import fast_actions_config
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode
from intphys.shared.pointsets import fps_indices, median_nearest_distance

log = logging.getLogger("intphys.evaluate")


@dataclass
class StiffInput:
    """A test episode the stiff cases start from: its start cloud, shapes, horizon and the
    model bound to it (for a model that starts from images, ``for_episode``'s result)."""

    name: str
    ep: object
    init_points: np.ndarray
    init_class: np.ndarray
    shapes: dict
    horizon: int
    model: object


def stiff_cases(cfg, model, inputs: list[StiffInput], free, bounds, learned=learned_rollout) -> list[dict]:
    """The stiff/extreme cases; each: finite, bounded, error (mean Chamfer). ``learned`` is
    the rollout method of the model. A model that starts from images
    (``starts_from_images``: NeRF-dy) has no start cloud to make denser or sparser, so
    those two cases are left out for it."""
    ev = cfg.eval
    rows = []
    from_images = bool(getattr(model, "starts_from_images", False))

    def record(case, rs, note):
        if not rs:
            return
        finite = all(r.finite for r in rs)
        rows.append({"case": case, "episodes": len(rs), "finite": finite,
                     "bounded": bounded(finite, max_speed(rs), cfg), "max_speed_m_s": max_speed(rs),
                     "clamped": sum(r.clamped for r in rs),
                     "chamfer": float(np.nanmean([r.mean_chamfer for r in rs])), "note": note})

    def roll(bound, init_p, init_c, shapes, ep, horizon):
        return run_rollout(learned, bound, init_p, init_c, shapes, ep.positions, ep.class_id, horizon, free,
                           int(ev.emd_points), bounds, float(ep.attrs["dt"]))

    if "long_horizon" in ev.stiff_cases:
        rs = [roll(i.model, i.init_points, i.init_class, hold_last(i.shapes, 2 * i.horizon + 1), i.ep, 2 * i.horizon)
              for i in inputs]
        record("long_horizon", rs, "2x the evaluation horizon; shapes held still after the episode ends; "
                                   "error over the frames the simulator has")
    for case, factor in (("dense_cloud", 4), ("sparse_cloud", 0.25)):
        if case not in ev.stiff_cases:
            continue
        if from_images:
            log.info("stiff case %s left out: this model starts from images, not from a cloud", case)
            continue
        rs = []
        for i in inputs:
            ep, p, c, s, h = i.ep, i.init_points, i.init_class, i.shapes, i.horizon
            if factor > 1:
                spacing = _median_spacing(p)
                rng = np.random.default_rng(0)
                p2 = np.concatenate([p] + [p + rng.normal(0, 0.2 * spacing, p.shape) for _ in range(factor - 1)])
                c2 = np.tile(c, factor)
            else:
                idx = fps_indices(p, max(1, int(len(p) * factor)))
                p2, c2 = p[idx], c[idx]
            rs.append(roll(i.model, p2.astype(np.float32), c2, s, ep, h))
        record(case, rs, f"start cloud with {factor}x the inferred points")
    if "fast_actions" in ev.stiff_cases:
        rs = fast_action_rollouts(cfg, roll, inputs, free, int(cfg.dynamics.frame_stride), model)
        record("fast_actions", rs, "episodes generated with actions 2x as fast; start from simulator "
                                   "particles thinned (FPS) to the inferred cloud size")
    return rows


def fast_action_rollouts(cfg, roll, inputs, free, frame_stride: int = 1, model=None) -> list:
    """Rollouts on the fast-action episodes (made by the generate stage; generated here
    when they are missing), each from the simulator's particles thinned (FPS) to the
    inferred clouds' median size (for a model that starts from images: from the episode's
    frame-0 images, the thinned particles setting its cloud size)."""
    try:
        ds = DatasetIndex.load(generate_isolated([fast_actions_config(cfg)])[0]["root"])
    except Exception as e:  # noqa: BLE001 - reported in the stability table, not fatal
        log.warning("fast-action episodes could not be generated: %s", e)
        return []
    n_init = int(np.median([len(i.init_points) for i in inputs])) if inputs else 64
    rs = []
    for path in [p for split in ("train", "val", "test", "extrapolate") for p in ds.episode_paths(split)]:
        ep = read_episode(path, images=False, frame_stride=frame_stride)
        keep = np.isin(ep.class_id, list(free))
        p0, c0 = ep.positions[0][keep], ep.class_id[keep]
        idx = fps_indices(p0, n_init)
        shapes = {n: ep.shapes[n]["points"] for n in ds.shapes}
        bound = model.for_episode(path) if hasattr(model, "for_episode") else model
        rs.append(roll(bound, p0[idx], c0[idx], shapes, ep, ep.n_frames - 1))
    return rs


def _median_spacing(p: np.ndarray) -> float:
    """The start cloud's typical spacing (its first 512 points), 1 cm for a single point."""
    return median_nearest_distance([p[:512]]) or 0.01
