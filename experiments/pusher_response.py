"""How a trained model answers the actuated shapes: one step from observed motion and from rest.

    python -m experiments.pusher_response <dataset>/dynamics/<key>/best.ckpt
        [--split train] [--episodes 6] [--max-particles 300] [--min-motion 0.008]

For every model step of the chosen episodes in which the free matter moves (mean
displacement above ``--min-motion`` metres), one model step is run from the simulator's
particles (a random subset, as the ground-truth-particle baseline uses) twice: with
their observed velocities as history, and with zero history, at rest, as every
evaluation rollout starts. The table gives the mean displacement along the matter's
mean motion in that step, binned by each particle's distance to the nearest shape
point, against the simulator's. A model that moves the matter with observed history
and not from rest has learned persistence, not the shapes' push (docs/dynamics.md).

``--one-step`` prints instead, per model step k of the episodes (every step, moving or
not), the mean distance of each particle's one-step prediction from the simulator's
true history (teacher-forced) to its true position at k + 1, next to two references
that know no physics: constant velocity (each particle repeats its last displacement)
and rest (it stays; its error is the simulator's mean displacement), and the model's own
mean displacement. A simulator of the matter beats both at every k; a model that is
worse than constant velocity where the matter stops keeps it moving after the push.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from intphys.dynamics.data import observed_history
from intphys.dynamics.inference import load_dynamics, rollout
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode

BINS_M = ((0.0, 0.02), (0.02, 0.04), (0.04, 0.08), (0.08, np.inf))


def bin_name(lo: float, hi: float) -> str:
    return f"> {lo * 100:g} cm" if np.isinf(hi) else f"{lo * 100:g}-{hi * 100:g} cm"


def step_response(model, points: np.ndarray, class_id: np.ndarray, shapes: list[np.ndarray], k: int,
                  bins=BINS_M) -> dict[str, list[tuple[float, float, float]]] | None:
    """One model step k -> k+1 of one episode, from observed and from zero history.

    points (T', N, 3) the particles at the model's frames (every ``frame_stride``-th),
    class_id (N,), shapes per shape (T', M_i, 3) at the same frames. Returns, per distance
    bin, [(observed-history, zero-history, simulator) mean displacement along the mean
    motion] (metres), or None when the matter does not move in that step.
    """
    n_s = model.n_history
    true = points[k + 1] - points[k]
    hist = observed_history(points, k, n_s)
    n_past = min(k, n_s)
    window = [torch.from_numpy(s[k - n_past:k + 2]) for s in shapes]
    moved = {}
    for name, h in (("observed", hist), ("zero", np.zeros_like(hist))):
        pred = rollout(model, points[k], class_id, window, 1, n_past=n_past, init_history=h)[0].numpy()
        moved[name] = pred - points[k]
    direction = true.mean(0)
    direction = direction / (np.linalg.norm(direction) + 1e-12)
    shape_now = np.concatenate([s[k] for s in shapes])
    dist = np.linalg.norm(points[k][:, None] - shape_now[None], axis=-1).min(1)
    out: dict[str, list[tuple[float, float, float]]] = {}
    for lo, hi in bins:
        sel = (dist >= lo) & (dist < hi)
        if sel.any():
            out[bin_name(lo, hi)] = [(float((moved["observed"][sel] @ direction).mean()),
                                      float((moved["zero"][sel] @ direction).mean()),
                                      float((true[sel] @ direction).mean()))]
    return out


def one_step_errors(model, points: np.ndarray, class_id: np.ndarray, shapes: list[np.ndarray]) -> np.ndarray:
    """(T' - 1, 4) per model step k: mean particle distance to the truth at k + 1 of
    (model from the true history, constant velocity, rest), and the model's mean
    displacement in that step (rest's error is the simulator's). points (T', N, 3) at
    the model's frames, class_id (N,), shapes per shape (T', M_i, 3)."""
    n_s = model.n_history
    out = np.zeros((len(points) - 1, 4))
    for k in range(len(points) - 1):
        n_past = min(k, n_s)
        window = [torch.from_numpy(s[k - n_past:k + 2]) for s in shapes]
        pred = rollout(model, points[k], class_id, window, 1, n_past=n_past,
                       init_history=observed_history(points, k, n_s))[0].numpy()
        last = points[k] - points[k - 1] if k > 0 else np.zeros_like(points[k])
        true = points[k + 1]
        out[k, :3] = [np.linalg.norm(c - true, axis=1).mean() for c in (pred, points[k] + last, points[k])]
        out[k, 3] = np.linalg.norm(pred - points[k], axis=1).mean()
    return out


def one_step_table(checkpoint: str | Path, split: str = "test", episodes: int = 6, max_particles: int = 300,
                   seed: int = 0) -> np.ndarray:
    """(K, 4) ``one_step_errors`` averaged over ``episodes`` episodes of ``split`` per step
    index k (metres), episodes of different lengths pooled where they have step k."""
    model = load_dynamics(checkpoint)
    index = DatasetIndex.load(Path(checkpoint).resolve().parents[2])
    rng = np.random.default_rng(seed)
    per_episode = []
    for path in index.episode_paths(split)[:episodes]:
        ep = read_episode(path, images=False)
        keep = rng.choice(ep.positions.shape[1], min(max_particles, ep.positions.shape[1]), replace=False)
        points = ep.positions[::model.frame_stride, keep].astype(np.float32)
        shapes = [ep.shapes[name]["points"][::model.frame_stride].astype(np.float32) for name in index.shapes]
        per_episode.append(one_step_errors(model, points, ep.class_id[keep], shapes))
    if not per_episode:
        raise SystemExit(f"the {split} split has no episode")
    K = max(len(e) for e in per_episode)
    return np.array([np.mean([e[k] for e in per_episode if len(e) > k], axis=0) for k in range(K)])


def response(checkpoint: str | Path, split: str = "train", episodes: int = 6, max_particles: int = 300,
             min_motion: float = 0.008, seed: int = 0) -> dict[str, np.ndarray]:
    """Per distance bin, the mean (observed, zero, simulator) displacement over the moving
    steps of ``episodes`` episodes of ``split`` (metres); the checkpoint's dataset is
    the folder three levels above it (``<dataset>/dynamics/<key>/best.ckpt``)."""
    model = load_dynamics(checkpoint)
    index = DatasetIndex.load(Path(checkpoint).resolve().parents[2])
    rng = np.random.default_rng(seed)
    stride = model.frame_stride
    rows: dict[str, list] = {}
    for path in index.episode_paths(split)[:episodes]:
        ep = read_episode(path, images=False)
        keep = rng.choice(ep.positions.shape[1], min(max_particles, ep.positions.shape[1]), replace=False)
        points = ep.positions[::stride, keep].astype(np.float32)
        shapes = [ep.shapes[name]["points"][::stride].astype(np.float32) for name in index.shapes]
        for k in range(len(points) - 1):
            if np.linalg.norm(points[k + 1] - points[k], axis=-1).mean() < min_motion:
                continue
            for name, vals in step_response(model, points, ep.class_id[keep], shapes, k).items():
                rows.setdefault(name, []).extend(vals)
    order = [bin_name(lo, hi) for lo, hi in BINS_M]
    return {name: np.asarray(rows[name]).mean(0) for name in order if name in rows}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--split", default="train")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--max-particles", type=int, default=300)
    ap.add_argument("--min-motion", type=float, default=0.008, help="metres per model step")
    ap.add_argument("--one-step", action="store_true",
                    help="per step: teacher-forced one-step error against constant velocity and rest")
    args = ap.parse_args(argv)
    if args.one_step:
        errors = one_step_table(args.checkpoint, args.split, args.episodes, args.max_particles)
        print("| model step | model, from the true history (mm) | constant velocity (mm) | rest (mm) | "
              "model's displacement (mm; the simulator's is rest's error) |")
        print("|---|---|---|---|---|")
        for k, row in enumerate(errors):
            print(f"| {k} -> {k + 1} | " + " | ".join(f"{1000 * v:.1f}" for v in row) + " |")
        print("| mean | " + " | ".join(f"{1000 * v:.1f}" for v in errors.mean(0)) + " |")
        return
    table = response(args.checkpoint, args.split, args.episodes, args.max_particles, args.min_motion)
    if not table:
        raise SystemExit(f"no step of the {args.split} split moves more than {args.min_motion} m")
    print("| distance to the shapes | history: observed (mm) | history: zero, at rest (mm) | simulator (mm) |")
    print("|---|---|---|---|")
    for name, (obs, zero, sim) in table.items():
        print(f"| {name} | {1000 * obs:.1f} | {1000 * zero:.1f} | {1000 * sim:.1f} |")


if __name__ == "__main__":
    main()
