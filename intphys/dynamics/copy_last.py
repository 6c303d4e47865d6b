"""Copy-last baseline: every future frame is the start cloud (nothing moves).

Same call as ``intphys.dynamics.inference.rollout`` (glossary there: N points, H
horizon), so the evaluation treats both alike. A learned model must beat it.
"""

from __future__ import annotations

import numpy as np
import torch


def rollout(model, init_points, init_class=None, shape_points=None, horizon: int = 1, **_) -> torch.Tensor:
    """(H, N, 3): ``init_points`` (N, 3) repeated ``horizon`` times. ``model`` is ignored (None)."""
    pos = init_points if isinstance(init_points, torch.Tensor) else torch.as_tensor(np.asarray(init_points))
    pos = pos.to(torch.float32).reshape(-1, 3)
    return pos[None].expand(int(horizon), -1, -1).clone()
