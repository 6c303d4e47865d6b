"""Point-set distances as pure functions, plus torchmetrics wrappers.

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

Empty sets: two empty sets are at distance 0; one empty and one non-empty set have no
defined Chamfer/EMD and raise ``ValueError`` (callers that can meet them, such as the
training loss, skip such terms explicitly).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torchmetrics import Metric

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


class _MeanOfDistances(Metric):
    """Mean of a per-pair distance over all updates (sum and count states)."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_state("total", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def _distance(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def update(self, x: torch.Tensor, y: torch.Tensor) -> None:
        """Add one pair of clouds x (N, 3), y (K, 3)."""
        self.total += self._distance(x.detach(), y.detach()).double()
        self.count += 1

    def compute(self) -> torch.Tensor:
        return (self.total / self.count.clamp(min=1)).float()


class ChamferMetric(_MeanOfDistances):
    """Mean ``chamfer_distance`` over the pairs passed to ``update``."""

    def _distance(self, x, y):
        return chamfer_distance(x, y)


class EMDMetric(_MeanOfDistances):
    """Mean exact ``emd`` over the pairs passed to ``update``."""

    def _distance(self, x, y):
        return emd(x, y)
