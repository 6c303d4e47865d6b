"""Where a rollout's late error comes from: rollouts cut at one step and continued.

    python -m experiments.rollout_surgery <dataset>/dynamics/<key>/best.ckpt
        [--split test] [--episodes 6] [--max-particles 300] [--at <model step>]

For each episode of the split the model rolls out from rest at frame 0 on the
simulator's particles (the ground-truth-particle baseline's subset, as the evaluation
uses), and at the switch step k -> k + 1 (``--at``; by default the step in which the
actuated shapes rise most, GranularPush's plate lifting off the pile) the rollout is
changed five ways, then continued by the model to the episode's end:

- ``free``: not changed (the evaluation's rollout);
- ``hold``: the matter does not move in the switch step;
- ``simulator step``: it moves by the simulator's displacement in that step;
- ``truth``: the model restarts from the simulator's state and history at k + 1;
- ``truth held``: the simulator's state at k + 1, then held still (no model).

Each is scored with the evaluation's density-matched late Chamfer (the rollout's last
third against every particle of the free matter), next to copy-last. If the ``truth``
row is no better than ``truth held``, the model's error after the switch is not drift
carried in from before it: from the true state it moves the matter worse than not
moving it at all. A second table gives, per step after the switch (from the truth),
the share of particles that move more than ``--moving`` metres in the step, the
simulator's against the model's (docs/dynamics.md, "Where the late error comes from").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from intphys.dynamics.data import observed_history, particle_subset
from intphys.dynamics.inference import load_dynamics, rollout
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode
from intphys.shared.pointsets import late_start, matched_chamfer

VARIANTS = ("copy-last", "free", "hold", "simulator step", "truth", "truth held")
PHASES = ("before the switch", "the switch", "after the switch")
DISTANCE_BINS_M = (0.0, 0.02, 0.04, 0.08, np.inf)


def switch_step(shapes: list[np.ndarray]) -> int:
    """The step k (k -> k + 1) in which the shapes' mean height rises most; shapes per
    shape (T', M_i, 3) at the model's frames. Raises when no shape rises."""
    heights = np.concatenate(shapes, axis=1).mean(1)[:, 2]
    rise = np.diff(heights)
    if not len(rise) or rise.max() <= 0:
        raise ValueError("no shape rises in this episode: give the switch step with --at")
    return int(np.argmax(rise))


def _continue(model, states: list[np.ndarray], class_id: np.ndarray, shapes: list[np.ndarray],
              steps: int) -> np.ndarray:
    """Roll out ``steps`` steps from the last of ``states`` (frames 0 .. k, one array
    (N, 3) each; the history is their differences). Returns (steps, N, 3)."""
    k = len(states) - 1
    n_past = min(k, model.n_history)
    window = [torch.from_numpy(s[k - n_past:k + steps + 1]) for s in shapes]
    hist = observed_history(states, k, model.n_history)
    return rollout(model, states[-1], class_id, window, steps, n_past=n_past, init_history=hist).numpy()


def surgery(model, points: np.ndarray, class_id: np.ndarray, shapes: list[np.ndarray],
            k: int) -> dict[str, np.ndarray]:
    """The variants' trajectories (T' - 1, N, 3), frames 1 .. T' - 1, cut at step k.

    points (T', N, 3) the particles at the model's frames, class_id (N,), shapes per
    shape (T', M_i, 3); 0 <= k < T' - 1."""
    steps = len(points) - 1
    if not 0 <= k < steps:
        raise ValueError(f"switch step {k}; allowed: 0 .. {steps - 1}")
    free = _continue(model, [points[0]], class_id, shapes, steps)
    before = [points[0], *free[:k]]                                  # frames 0 .. k, the model's
    after = steps - k - 1
    out = {"copy-last": np.repeat(points[:1], steps, 0), "free": free}
    for name, x1 in (("hold", before[-1]), ("simulator step", before[-1] + points[k + 1] - points[k])):
        rest = _continue(model, [*before, x1], class_id, shapes, after) if after else free[:0]
        out[name] = np.concatenate([free[:k], x1[None], rest])
    true_rest = _continue(model, list(points[:k + 2]), class_id, shapes, after) if after else free[:0]
    out["truth"] = np.concatenate([points[1:k + 2], true_rest])
    out["truth held"] = np.concatenate([points[1:k + 2], np.repeat(points[k + 1:k + 2], after, 0)])
    return out


def late_scores(trajectories: dict[str, np.ndarray], every: np.ndarray) -> dict[str, float]:
    """Density-matched late Chamfer of each trajectory (T' - 1, N, 3) against ``every``
    (T', P, 3), all particles of the free matter, over the last third of the steps."""
    steps = len(every) - 1
    return {name: float(np.mean([matched_chamfer(traj[j].astype(np.float64), every[j + 1].astype(np.float64))
                                 for j in range(late_start(steps), steps)]))
            for name, traj in trajectories.items()}


def moving_shares(traj: np.ndarray, points: np.ndarray, k: int, threshold: float) -> np.ndarray:
    """(T' - 2 - k, 2) per step after the switch: the share of particles that move more
    than ``threshold`` metres in it, the simulator's and the trajectory's (frames 1 ..)."""
    rows = []
    for j in range(k + 2, len(points)):
        sim = np.linalg.norm(points[j] - points[j - 1], axis=1) > threshold
        mod = np.linalg.norm(traj[j - 1] - traj[j - 2], axis=1) > threshold
        rows.append((sim.mean(), mod.mean()))
    return np.asarray(rows).reshape(-1, 2)


def one_step_by_distance(model, points: np.ndarray, class_id: np.ndarray, shapes: list[np.ndarray], k: int,
                         bins=DISTANCE_BINS_M) -> dict[tuple[str, int], list[tuple[float, float, float]]]:
    """Per (phase, distance bin i): [(model displacement, simulator displacement, share of
    the particles)] of each step j -> j + 1 from the simulator's state and history, the
    phase set by j against the switch step k, the distance from each particle to the
    nearest shape point at frame j (metres; bins[i] <= d < bins[i + 1])."""
    out: dict[tuple[str, int], list] = {}
    for j in range(len(points) - 1):
        phase = PHASES[0] if j < k else PHASES[1] if j == k else PHASES[2]
        pred = _continue(model, list(points[:j + 1]), class_id, shapes, 1)[0]
        moved = np.linalg.norm(pred - points[j], axis=1)
        true = np.linalg.norm(points[j + 1] - points[j], axis=1)
        shape_now = np.concatenate([s[j] for s in shapes])
        dist = np.sqrt(((points[j][:, None] - shape_now[None]) ** 2).sum(-1)).min(1)
        for i in range(len(bins) - 1):
            sel = (dist >= bins[i]) & (dist < bins[i + 1])
            if sel.any():
                out.setdefault((phase, i), []).append((float(moved[sel].mean()), float(true[sel].mean()),
                                                       float(sel.mean())))
    return out


def run(checkpoint: str | Path, split: str = "test", episodes: int = 6, max_particles: int = 300,
        at: int | None = None, moving: float = 0.002, seed: int = 0) -> tuple[dict, dict, dict]:
    """Mean late Chamfer per variant over the split's episodes; per step after the
    switch (counted from it: 1, 2, ...) the mean (simulator, model) moving shares; per
    (phase, distance bin) the mean (model, simulator displacement, share) of
    ``one_step_by_distance``."""
    model = load_dynamics(checkpoint)
    index = DatasetIndex.load(Path(checkpoint).resolve().parents[2])
    stride = model.frame_stride
    scores: dict[str, list[float]] = {name: [] for name in VARIANTS}
    shares: dict[int, list] = {}
    by_distance: dict[tuple[str, int], list] = {}
    for path in index.episode_paths(split)[:episodes]:
        ep = read_episode(path, images=False)
        free = model.kind_of_class.numpy()[ep.class_id.astype(np.int64)] >= 0
        keep = particle_subset(ep.class_id, ep.classes, model.materials, max_particles, seed, path.stem)
        points = ep.positions[::stride, keep].astype(np.float32)
        every = ep.positions[::stride][:, free].astype(np.float32)
        shapes = [ep.shapes[name]["points"][::stride].astype(np.float32) for name in index.shapes]
        k = switch_step(shapes) if at is None else int(at)
        trajectories = surgery(model, points, ep.class_id[keep], shapes, k)
        for name, value in late_scores(trajectories, every).items():
            scores[name].append(value)
        for j, row in enumerate(moving_shares(trajectories["truth"], points, k, moving), start=1):
            shares.setdefault(j, []).append(row)
        for key, rows in one_step_by_distance(model, points, ep.class_id[keep], shapes, k).items():
            by_distance.setdefault(key, []).extend(rows)
    if not scores["free"]:
        raise SystemExit(f"the {split} split has no episode")
    return ({name: float(np.mean(v)) for name, v in scores.items()},
            {j: np.mean(rows, axis=0).tolist() for j, rows in shares.items()},
            {key: np.mean(by_distance[key], axis=0).tolist() for key in sorted(
                by_distance, key=lambda key: (PHASES.index(key[0]), key[1]))})


def _bin_name(i: int, bins=DISTANCE_BINS_M) -> str:
    lo, hi = bins[i], bins[i + 1]
    return f"> {lo * 100:g} cm" if np.isinf(hi) else f"{lo * 100:g}-{hi * 100:g} cm"


def markdown(scores: dict[str, float], shares: dict[int, list], by_distance: dict | None = None) -> str:
    floor = scores["copy-last"]
    lines = ["| rollout | late Chamfer (m) | x copy-last |", "|---|---|---|"]
    lines += [f"| {name} | {value:.4f} | {value / floor:.2f} x |" for name, value in scores.items()]
    lines += ["", "| step after the switch | moving share, simulator | moving share, model from the truth |",
              "|---|---|---|"]
    lines += [f"| {j} | {sim:.2f} | {mod:.2f} |" for j, (sim, mod) in shares.items()]
    if by_distance:
        lines += ["", "| one step from the truth | distance to the shapes | share of the particles | "
                  "model's displacement (mm) | simulator's (mm) |", "|---|---|---|---|---|"]
        lines += [f"| {phase} | {_bin_name(i)} | {share:.2f} | {1e3 * mod:.1f} | {1e3 * sim:.1f} |"
                  for (phase, i), (mod, sim, share) in by_distance.items()]
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--split", default="test")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--max-particles", type=int, default=300)
    ap.add_argument("--at", type=int, default=None, help="switch step k (k -> k+1); default: the shapes' largest rise")
    ap.add_argument("--moving", type=float, default=0.002, help="metres per step that count as moving")
    args = ap.parse_args(argv)
    print(markdown(*run(args.checkpoint, args.split, args.episodes, args.max_particles, args.at, args.moving)))


if __name__ == "__main__":
    main()
