"""Point-set operations shared by the stages: distances, sampling, thinning.

Glossary: N, K points in the two sets (no correspondence between them), D = 3.
All distances are Euclidean (not squared) in the clouds' units (metres here), so
Chamfer, EMD and the spacing loss share one unit and their weights mean what they say.

- ``chamfer_distance(x, y)``: mean over x of the distance to the nearest y, plus the
  same from y to x, halved (symmetric, 0 for equal sets).
- ``emd(x, y)``: exact earth mover's distance for equal-size sets: the mean matched
  distance of the optimal one-to-one assignment (``scipy.optimize.linear_sum_assignment``
  on ``torch.cdist``). Unequal sizes match ``min(N, K)`` pairs (a partial matching).
- ``spacing_loss(x, d_min)``: penalises pairs closer than ``d_min``: the mean over points
  of ``sum_{j != i} relu(d_min - |x_i - x_j|)``.
- ``matched_chamfer(pred, truth)``: Chamfer with ``truth`` first thinned by farthest point
  sampling (``fps_indices``) to the size of ``pred``, so sparsity does not set the number;
  ``late_start(H)``: the first step of a rollout's late third, where it is scored.
- ``voxel_subsample(points, voxel)``: one point per occupied voxel (shape surfaces).
- ``median_nearest_distance(clouds)``: the typical spacing of a set of clouds (the
  spacing loss's d_min, the stiff cases' jitter).

Empty sets: two empty sets are at distance 0; one empty and one non-empty set have no
defined Chamfer/EMD and raise ``ValueError`` (callers that can meet them, such as the
training loss, skip such terms explicitly).
"""

from __future__ import annotations

import fpsample
import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

# Exact pairwise distances (no |x|^2 + |y|^2 - 2xy cancellation for nearby points).
_CDIST_MODE = "donot_use_mm_for_euclid_dist"
# Rows of the distance matrix computed at once, bounding memory for large sets.
_CHUNK = 2048


def _check(x: torch.Tensor, name: str) -> None:
    if x.ndim != 2 or x.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {tuple(x.shape)}")


def _nearest(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(N,) distance from each x to its nearest y; computed in row chunks."""
    return torch.cat([torch.cdist(x[i:i + _CHUNK], y, compute_mode=_CDIST_MODE).min(dim=1).values
                      for i in range(0, len(x), _CHUNK)])


def _both_or_neither(x: torch.Tensor, y: torch.Tensor, what: str) -> bool:
    """True when both sets are empty (distance 0); raise when exactly one is."""
    if len(x) == 0 and len(y) == 0:
        return True
    if len(x) == 0 or len(y) == 0:
        raise ValueError(f"{what} of an empty and a non-empty point set is undefined "
                         f"(sizes {len(x)} and {len(y)})")
    return False


def chamfer_distance(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Symmetric Chamfer distance between point sets x (N, 3) and y (K, 3); a scalar.

    ``0.5 * (mean_i min_j |x_i - y_j| + mean_j min_i |x_i - y_j|)``. Differentiable.
    """
    _check(x, "x")
    _check(y, "y")
    if _both_or_neither(x, y, "Chamfer distance"):
        return x.new_zeros(())
    return 0.5 * (_nearest(x, y).mean() + _nearest(y, x).mean())


def emd_assignment(x: torch.Tensor, y: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Optimal one-to-one matching (rows of x, columns of y) minimising total distance."""
    cost = torch.cdist(x.detach().double(), y.detach().double(), compute_mode=_CDIST_MODE)
    return linear_sum_assignment(cost.cpu().numpy())


def emd(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Exact EMD between x (N, 3) and y (K, 3): mean distance of the optimal matching.

    For N == K this is the earth mover's distance with unit masses; otherwise the best
    partial matching of min(N, K) pairs. Differentiable w.r.t. the positions (the
    matching itself is piecewise constant).
    """
    _check(x, "x")
    _check(y, "y")
    if _both_or_neither(x, y, "EMD"):
        return x.new_zeros(())
    rows, cols = emd_assignment(x, y)
    rows, cols = torch.as_tensor(rows, device=x.device), torch.as_tensor(cols, device=x.device)
    return (x[rows] - y[cols]).norm(dim=-1).mean()


def spacing_loss(x: torch.Tensor, d_min: float) -> torch.Tensor:
    """Spacing penalty of one cloud x (N, 3): ``mean_i sum_{j != i} relu(d_min - |x_i - x_j|)``.

    Zero for clouds with fewer than two points. Differentiable.
    """
    _check(x, "x")
    if len(x) < 2:
        return x.new_zeros(())
    total = x.new_zeros(())
    for i in range(0, len(x), _CHUNK):
        d = torch.cdist(x[i:i + _CHUNK], x, compute_mode=_CDIST_MODE)
        pen = torch.relu(d_min - d)
        # The diagonal (a point with itself, distance 0) is not a pair.
        rows = torch.arange(len(pen), device=x.device)
        pen = pen.index_put((rows, rows + i), x.new_zeros(()))
        total = total + pen.sum()
    return total / len(x)


def fps_indices(points: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` farthest-point samples of ``points (K, 3)`` (all when K <= n);
    deterministic: sampling starts at point 0."""
    if len(points) <= n:
        return np.arange(len(points))
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    if n == 1:
        return np.zeros(1, dtype=np.int64)
    # KD-tree height: fpsample's advice (3 small, 5-7 medium, 9 large), and 2**h <= K.
    log_k = int(np.floor(np.log2(len(points))))
    h = min(log_k, max(3, min(9, log_k - 7)))
    # A fixed first sample: fpsample picks a random one otherwise (scores would vary run to run).
    return np.asarray(fpsample.bucket_fps_kdline_sampling(points.astype(np.float32), n, h=h, start_idx=0),
                      dtype=np.int64)


def late_start(steps: int) -> int:
    """First step of the late third of ``steps`` steps (0-based): floor(2H / 3)."""
    return (2 * steps) // 3


def matched_chamfer(pred: np.ndarray, truth: np.ndarray) -> float:
    """Chamfer of ``pred (N, 3)`` against ``truth (P, 3)`` thinned by FPS to N points.

    Both must be non-empty (callers skip and count empty steps)."""
    if len(pred) == 0 or len(truth) == 0:
        raise ValueError(f"density-matched Chamfer needs two non-empty clouds (sizes {len(pred)}, {len(truth)})")
    thinned = truth[fps_indices(truth, len(pred))]
    return float(chamfer_distance(torch.from_numpy(np.ascontiguousarray(pred, dtype=np.float32)),
                                  torch.from_numpy(np.ascontiguousarray(thinned, dtype=np.float32))))


def voxel_subsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices (M',) of one point per occupied voxel of edge ``voxel`` in points (M, 3).

    Deterministic (the first point of each voxel, in index order), so the same indices
    applied to every frame of a moving shape keep its point correspondence. The grid is
    anchored at the points' minimum corner, so shifting the points selects the same ones.
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0 or voxel <= 0:
        return np.arange(len(points))
    cells = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


def median_nearest_distance(clouds, max_clouds: int = 64) -> float | None:
    """Median distance from a point to its nearest neighbour in its own cloud (metres),
    pooled over up to ``max_clouds`` of ``clouds`` (a sequence of (N_i, 3) arrays) spread
    evenly through them; None when no cloud has 2 points."""
    usable = [c for c in clouds if len(c) >= 2]
    if not usable:
        return None
    step = max(1, len(usable) // max_clouds)
    nearest = []
    for pts in usable[::step]:
        t = torch.as_tensor(np.asarray(pts))
        d = torch.cdist(t, t)
        d.fill_diagonal_(float("inf"))
        nearest.append(d.min(1).values)
    return float(torch.cat(nearest).median())
