"""Rollout figures for TensorBoard: predicted vs. target points, side by side in time.

Glossary: N predicted points, K target points, H steps shown.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def rollout_figure(preds: Sequence[np.ndarray], targets: Sequence[np.ndarray], title: str = ""):
    """A matplotlib figure with one 3-D panel per step: preds[k] (N, 3) in blue,
    targets[k] (K, 3) in orange, all panels on the same axes limits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    H = len(preds)
    every = np.concatenate([np.asarray(p).reshape(-1, 3) for p in (*preds, *targets)] or [np.zeros((1, 3))])
    lo, hi = every.min(0), every.max(0)
    pad = 0.05 * float(max((hi - lo).max(), 1e-3))
    fig = plt.figure(figsize=(3 * H, 3.2))
    for k in range(H):
        ax = fig.add_subplot(1, H, k + 1, projection="3d")
        for pts, colour, label in ((targets[k], "tab:orange", "target"), (preds[k], "tab:blue", "predicted")):
            pts = np.asarray(pts).reshape(-1, 3)
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=2, c=colour, label=label, depthshade=False)
        for setlim, a, b in ((ax.set_xlim, lo[0], hi[0]), (ax.set_ylim, lo[1], hi[1]), (ax.set_zlim, lo[2], hi[2])):
            setlim(a - pad, b + pad)
        ax.set_title(f"step {k + 1}", fontsize=8)
        ax.tick_params(labelsize=5)
    fig.axes[0].legend(fontsize=6, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    return fig
