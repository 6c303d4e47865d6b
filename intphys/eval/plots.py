"""Figures of the evaluation: per-step error curves, error against run time, rollout GIFs.

Every figure is written as a file in the run folder and returned as an RGB array
(H, W, 3) uint8 so it can also go to TensorBoard.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from intphys.render.cameras import project  # noqa: E402


def _to_array(fig) -> np.ndarray:
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


def error_curves(curves: dict[str, np.ndarray], ylabel: str, title: str, path: Path) -> np.ndarray:
    """One line per label: mean error at each rollout step."""
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=100)
    for label, y in curves.items():
        if len(y):
            ax.plot(np.arange(1, len(y) + 1), y, label=label)
    ax.set_xlabel("rollout step")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return _to_array(fig)


def error_vs_runtime(points: list[dict], title: str, path: Path, engine_time: float | None = None) -> np.ndarray:
    """Scatter of error (y) against run time per step (x, log): one point per method/setting.

    ``points``: dicts with label, time_s, error."""
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for p in points:
        t = max(p["time_s"], 1e-7)
        ax.scatter([t], [p["error"]], s=36)
        ax.annotate(p["label"], (t, p["error"]), fontsize=7, xytext=(4, 3), textcoords="offset points")
    if engine_time:
        ax.axvline(engine_time, color="grey", ls="--", lw=1)
        ax.text(engine_time, ax.get_ylim()[1], " physics engine", fontsize=7, va="top", color="grey")
    ax.set_xscale("log")
    ax.set_xlabel("run time per rollout step (s, log scale)")
    ax.set_ylabel("Chamfer distance to simulator particles (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path)
    return _to_array(fig)


def splat(points: np.ndarray, K: np.ndarray, E: np.ndarray, size: int, colour, img: np.ndarray) -> None:
    """Draw ``points (N, 3)`` into ``img (size, size, 3)`` as 2x2 dots seen by camera (K, E)."""
    if len(points) == 0:
        return
    scale = size / (2 * K[0, 2])
    uv, z = project(points, K, E)
    px = np.floor(uv * scale).astype(int)
    ok = (z > 0) & (px >= 0).all(1) & (px < size - 1).all(1)
    for du in (0, 1):
        for dv in (0, 1):
            img[px[ok, 1] + dv, px[ok, 0] + du] = colour


def rollout_gif(pred: np.ndarray, truth: np.ndarray, K: np.ndarray, E: np.ndarray, path: Path,
                size: int = 192, fps: int = 10) -> np.ndarray:
    """GIF of predicted (left, orange) vs true (right, blue) points from one camera;
    returns the frames (T, size, 2 * size, 3) uint8."""
    T = min(len(pred), len(truth))
    frames = np.full((T, size, 2 * size, 3), 255, np.uint8)
    for t in range(T):
        splat(pred[t], K, E, size, (230, 120, 30), frames[t, :, :size])
        splat(truth[t], K, E, size, (40, 110, 230), frames[t, :, size:])
        frames[t, :, size - 1:size + 1] = 120
    iio.imwrite(path, frames, duration=1000 / fps, loop=0)
    return frames
