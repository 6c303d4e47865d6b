"""``RolloutProbe``: how the motion of whole validation rollouts grows with training time.

After every validation epoch the callback rolls the model out from frame 0 of each
validation episode over the whole episode, exactly as the evaluation does (start cloud
of the training source, zero free-point history, the known shape states), and scores it
against the simulator's particles of the free materials:

- ``motion_ratio``: sum_k d_pred(k) . d_sim(k) / sum_k |d_sim(k)|^2 with d the centroid
  displacement from frame 0 (0 = no motion, 1 = moved like the simulator);
- ``late_chamfer``: Chamfer over the last third of the steps, the simulator's particles
  thinned (FPS) to the prediction's size.

Both are logged (``val/motion_ratio``, ``val/late_chamfer``, with ``val/train_time_s``)
and appended to ``curve.csv`` in the stage folder with the epoch's ``val/loss`` and copy-last's
late Chamfer on the same episodes (the reference), one row per epoch: the curve of
docs/dynamics.md that sets the default training budget. The particles are read only
here, for this report; the model never trains on them unless its source is particles.

``curve_tail`` reads the curve back: the mean of its last ``CURVE_TAIL_EPOCHS`` epochs is
the validation score the evaluation records next to test and extrapolate (and the docs'
"validation late Chamfer, last 10 epochs"), the split that picks defaults.

Glossary: H rollout steps, N start points, P simulator particles.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch

from intphys.dynamics.data import EpisodeClouds
from intphys.shared.episode import read_episode
from intphys.shared.pointsets import late_start, matched_chamfer


# Epochs of the curve's tail whose mean is a model's validation score: one epoch's
# rollout scores move by several per cent from epoch to epoch at small scale.
CURVE_TAIL_EPOCHS = 10


def read_curve(path: Path) -> dict[str, list[float]]:
    """Columns of a ``curve.csv`` as float lists (epoch, train_time_s, motion_ratio,
    late_chamfer, val_loss, copy_last_late_chamfer), one entry per validation epoch."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{path}: no rows (did a validation epoch finish?)")
    return {k: [float(r[k]) for r in rows] for k in rows[0]}


def curve_tail(path: Path, epochs: int = CURVE_TAIL_EPOCHS) -> dict | None:
    """The validation score of a trained model: the means of ``late_chamfer``,
    ``motion_ratio`` and copy-last's late Chamfer over the last ``epochs`` rows of its
    ``curve.csv`` (fewer where it has fewer), with ``epochs`` the rows used. None where
    the model has no curve (a baseline without the probe) or the curve holds no finite
    score; a NaN epoch (a diverged rollout) makes the mean NaN, as it should."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        curve = read_curve(path)
    except ValueError:
        return None
    tail = {k: v[-epochs:] for k, v in curve.items()}
    if not np.isfinite(tail["late_chamfer"]).any():
        return None
    return {"epochs": len(tail["late_chamfer"]), "late_chamfer": float(np.mean(tail["late_chamfer"])),
            "motion_ratio": float(np.mean(tail["motion_ratio"])),
            "copy_last_late_chamfer": float(np.mean(tail["copy_last_late_chamfer"]))}


def late_matched_chamfer(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean density-matched Chamfer over the last third of ``pred (H, N, 3)`` against
    ``truth (H, P, 3)`` (truth thinned to N points per step), as the evaluation scores it."""
    H = len(pred)
    return float(np.mean([matched_chamfer(pred[k], truth[k]) for k in range(late_start(H), H)]))


class RolloutProbe(L.Callback):
    """Args: episodes: the validation ``EpisodeClouds`` (their frame 0 starts the rollout);
    episode_paths: their HDF5 files (the simulator's particles); free_classes: class ids
    of the free materials; out_csv: where the curve goes (None: only logged);
    frame_stride: the frames one model step spans (the episodes' own stride)."""

    def __init__(self, episodes: list[EpisodeClouds], episode_paths: list[Path], free_classes: list[int],
                 out_csv: Path | None = None, frame_stride: int = 1):
        self.starts, self.shapes, self.truths = [], [], []
        for ep, path in zip(episodes, episode_paths):
            if len(ep.frames[0][0]) == 0 or ep.n_frames < 4:
                continue
            sim = read_episode(path, images=False, frame_stride=frame_stride)
            keep = np.isin(sim.class_id, free_classes)
            self.starts.append(ep.frames[0])
            self.shapes.append(torch.from_numpy(ep.shapes))
            self.truths.append(sim.positions[:, keep].astype(np.float32))
        self.out_csv = Path(out_csv) if out_csv else None
        self.t0 = None
        # The reference the late Chamfer is read against: copy-last (the start cloud kept
        # at every step) on the same episodes, computed once.
        self.copy_last_late_chamfer = (float(np.mean([
            late_matched_chamfer(np.repeat(start[0][None], len(truth) - 1, axis=0), truth[1:])
            for start, truth in zip(self.starts, self.truths)])) if self.starts else float("nan"))

    def on_train_start(self, trainer, pl_module) -> None:
        self.t0 = time.perf_counter()

    @torch.no_grad()
    def measure(self, sim) -> dict[str, float]:
        """Roll ``sim`` (a ``ParticleSimulator``) out on every probe episode; the two scores."""
        dot = sq = 0.0
        late = []
        for (pos, kind), shapes, truth in zip(self.starts, self.shapes, self.truths):
            H = len(truth) - 1
            n_s = sim.n_history
            seq = torch.cat([shapes[:1].expand(n_s - 1, -1, -1), shapes[:H + 1]]).to(sim.bounds.device)
            p0 = torch.from_numpy(pos).to(sim.bounds.device)
            batch = torch.zeros(len(p0), dtype=torch.long, device=p0.device)
            state = sim.init_state(p0, torch.from_numpy(kind).to(p0.device), batch)
            shape_batch = torch.zeros(seq.shape[1], dtype=torch.long, device=p0.device)
            pred = torch.stack(sim.rollout(state, seq, shape_batch, 1, H)).cpu().numpy()
            d_pred = pred.mean(1) - pos.mean(0)
            d_sim = truth[1:].mean(1) - truth[0].mean(0)
            dot += float((d_pred * d_sim).sum())
            sq += float((d_sim * d_sim).sum())
            late.append(late_matched_chamfer(pred, truth[1:]))
        return {"motion_ratio": dot / sq if sq > 0 else float("nan"),
                "late_chamfer": float(np.mean(late)) if late else float("nan")}

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if trainer.sanity_checking or not self.starts:
            return
        was_training = pl_module.training
        pl_module.eval()
        scores = self.measure(pl_module.simulator)
        pl_module.train(was_training)
        elapsed = time.perf_counter() - self.t0 if self.t0 else 0.0
        logged = {**scores, "train_time_s": elapsed, "copy_last_late_chamfer": self.copy_last_late_chamfer}
        for name, value in logged.items():
            pl_module.log(f"val/{name}", value)
        if self.out_csv is not None and trainer.is_global_zero:     # under DDP every rank scores, one writes
            new = not self.out_csv.exists()
            with open(self.out_csv, "a", newline="") as fh:
                w = csv.writer(fh)
                if new:
                    w.writerow(["epoch", "step", "train_time_s", "motion_ratio", "late_chamfer", "val_loss",
                                "copy_last_late_chamfer"])
                # The checkpoint is chosen by val/loss: the column shows what that choice tracks.
                val_loss = trainer.callback_metrics.get("val/loss")
                w.writerow([trainer.current_epoch, trainer.global_step, round(elapsed, 2),
                            scores["motion_ratio"], scores["late_chamfer"],
                            float(val_loss) if val_loss is not None else float("nan"),
                            self.copy_last_late_chamfer])
