"""From a NeRF-dy latent to a labelled cloud, and NeRF-dy's rollout for the evaluation.

Decoding follows our read-out (``intphys.points.extract``) where it can: the field's
density on the read-out grid, occupancy ``1 - exp(-sigma * voxel) > threshold``, then per
class farthest point sampling. Two steps differ because a predicted frame has no images:
no carving with the masks, and each point's label is the field's own class (argmax of
its class logits) instead of a vote of the masks.

The evaluation compares clouds of a fixed size per material (the start cloud's), so a
decoded frame is brought to the start cloud's per-class counts: FPS when it has more
points, every point plus repeats (farthest first) when it has fewer. A class with no
occupied voxel at a step keeps its points of the step before (counted in
``RolloutInfo.empty_decodes``, logged, and reported per method and split in
``metrics.json`` and the report: the decoder lost that material).

Glossary: G grid points, K kept points, N start-cloud points, H horizon, Z latent size.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from intphys.dynamics.nerf_dy.model import NerfDy
from intphys.points.extract import Grid, occupancy_from_density
from intphys.shared.episode import open_episode
from intphys.shared.pointsets import chamfer_distance, fps_indices
from intphys.shared.training import finite_or_raise

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Readout:
    """The read-out grid's cell centres (G, 3), computed once, and its voxel (m)."""

    points: torch.Tensor
    voxel: float

    @classmethod
    def of(cls, grid: Grid) -> Readout:
        return cls(grid.points(), grid.voxel)


@torch.inference_mode()
def grid_occupancy(model: NerfDy, z: torch.Tensor, readout: Readout,
                   block: int = 65536) -> tuple[torch.Tensor, torch.Tensor]:
    """The decoder of latent z (Z,) on every grid cell: one-voxel occupancy (G,) and the
    predicted class id (G,) (argmax of the class logits; 0, the background, never)."""
    sig, lab = [], []
    for chunk in readout.points.split(block):
        s, logits, _ = model.field(chunk[None], z[None])
        sig.append(s[0])
        lab.append(logits[0].argmax(-1) + 1)
    sigma = finite_or_raise(torch.cat(sig), "NeRF-dy decoded density")
    return occupancy_from_density(sigma, readout.voxel), torch.cat(lab)


def decode_cloud(model: NerfDy, z: torch.Tensor, readout: Readout, threshold: float,
                 classes: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """z (Z,) -> points (K, 3) float32 and class ids (K,) of the occupied grid cells whose
    predicted class is in ``classes``."""
    occ, label = grid_occupancy(model, z, readout)
    keep = (occ > threshold) & torch.isin(label, torch.tensor(classes))
    return readout.points[keep].numpy().astype(np.float32), label[keep].numpy().astype(np.uint8)


@torch.inference_mode()
def choose_threshold(model: NerfDy, latents: list[torch.Tensor], truths: list[tuple[np.ndarray, np.ndarray]],
                     readout: Readout, classes: tuple[int, ...],
                     candidates: list[float]) -> tuple[float, dict[float, float]]:
    """The occupancy threshold whose decoded clouds of encoded frames lie closest to the
    simulator's particles (Chamfer, mean over frames and free classes; a frame whose
    class decodes empty costs 1 m). ``latents`` (Z,) and ``truths`` (particles (P, 3),
    class ids (P,)) per validation frame. Returns the threshold (the higher one on a tie)
    and the score of every candidate."""
    pts = readout.points
    scores = {float(t): [] for t in candidates}
    for z, (truth, truth_class) in zip(latents, truths):
        occ, label = grid_occupancy(model, z, readout)
        for t, values in scores.items():
            for c in classes:
                q = torch.as_tensor(truth[truth_class == c])
                if not len(q):
                    continue
                p = pts[(occ > t) & (label == c)]
                values.append(float(chamfer_distance(p, q)) if len(p) else 1.0)
    mean = {t: float(np.mean(v)) if v else float("inf") for t, v in scores.items()}
    best = min(sorted(mean, reverse=True), key=lambda t: mean[t])
    return best, mean


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """Exactly n of ``points`` (K >= 1, 3): FPS when K >= n, else all K and repeats in FPS order."""
    order = fps_indices(points, min(n, len(points)))
    if len(order) < n:
        order = np.resize(fps_indices(points, len(points)), n)
    return points[order]


def match_counts(points: np.ndarray, class_id: np.ndarray, init_class: np.ndarray,
                 previous: np.ndarray) -> tuple[np.ndarray, int]:
    """A decoded cloud arranged like the start cloud: (N, 3) where row i has class
    ``init_class[i]``; classes the decode lacks keep ``previous`` (N, 3). Returns it and
    the number of classes that were missing."""
    out = previous.copy()
    missing = 0
    for c in np.unique(init_class):
        rows = np.nonzero(init_class == c)[0]
        have = points[class_id == c]
        if len(have) == 0:
            missing += 1
            continue
        out[rows] = resample(have, len(rows))
    return out, missing


@dataclass
class RolloutInfo:
    """What a NeRF-dy rollout reports besides its points."""

    empty_decodes: int = 0
    n_clamped: int = 0      # the evaluation's field for clamped points: NeRF-dy clamps none


class NerfDyPredictor:
    """The trained model with its read-out (the scene's grid, the decoder's threshold, the
    free classes), bound to an episode by ``bind`` / ``for_episode``."""

    starts_from_images = True

    def __init__(self, model: NerfDy, grid: Grid, threshold: float, classes: tuple[int, ...]):
        self.model, self.readout = model.eval(), Readout.of(grid)
        self.threshold, self.classes = float(threshold), tuple(classes)
        self.frame_stride = model.frame_stride

    def bind(self, images0: np.ndarray, extrinsics: np.ndarray) -> EpisodeModel:
        """images0 (V, H, W, 3) uint8 of frame 0, extrinsics (V, 4, 4) -> the bound model."""
        with torch.inference_mode():
            z0 = self.model.encode(torch.from_numpy(np.ascontiguousarray(images0))[None],
                                   torch.as_tensor(extrinsics, dtype=torch.float32)[None])[0]
        return EpisodeModel(self, z0)

    def for_episode(self, path: str | Path) -> EpisodeModel:
        with open_episode(path) as f:
            return self.bind(f["images"][0], f["cameras/extrinsics"][()])


@dataclass
class EpisodeModel:
    """NeRF-dy bound to one episode: the latent of its frame-0 images is the start state."""

    predictor: NerfDyPredictor
    z0: torch.Tensor
    starts_from_images = True

    @property
    def frame_stride(self) -> int:
        return self.predictor.frame_stride


@torch.inference_mode()
def nerf_dy_rollout(bound: EpisodeModel, init_points, init_class, shape_points, horizon: int):
    """The evaluation's rollout signature: the start cloud only sets the per-class counts
    (and the points kept for a class a decode loses); the start state is the latent of
    frame 0's images. Returns pred (H, N, 3) and a ``RolloutInfo``."""
    init_points = np.asarray(init_points, dtype=np.float32)
    init_class = np.asarray(init_class)
    p = bound.predictor
    actions = p.model.actions(shape_points, horizon)
    z, prev, info, out = bound.z0, init_points, RolloutInfo(), []
    for k in range(horizon):
        z = finite_or_raise(p.model.step(z[None], actions[k][None])[0], f"NeRF-dy latent at step {k + 1}")
        pts, cls = decode_cloud(p.model, z, p.readout, p.threshold, p.classes)
        prev, missing = match_counts(pts, cls, init_class, prev)
        info.empty_decodes += missing
        out.append(prev)
    if info.empty_decodes:
        log.warning("NeRF-dy: %d (step, class) decodes had no occupied voxel; those points were held",
                    info.empty_decodes)
    return torch.from_numpy(np.stack(out)) if out else torch.zeros((0, len(init_points), 3)), info
