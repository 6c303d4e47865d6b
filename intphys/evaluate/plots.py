"""Figures of the evaluation: per-step curves, error against run time, rollout GIFs (3-D views).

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


def _to_array(fig) -> np.ndarray:
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


def error_curves(curves: dict[str, np.ndarray], ylabel: str, title: str, path: Path,
                 references: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """One line per label: the value at each rollout step (NaN: a gap); ``references``
    (e.g. the perception floor, the simulator's value) are drawn dashed."""
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=100)
    for label, y in curves.items():
        if len(y):
            ax.plot(np.arange(1, len(y) + 1), y, label=label)
    for label, y in (references or {}).items():
        if len(y):
            ax.plot(np.arange(1, len(y) + 1), y, ls="--", lw=1.2, label=label)
    ax.set_xlabel("rollout step")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return _to_array(fig)


KEYED_ABOVE = 6     # more points than this: numbered, their labels listed beside the axes


def error_vs_runtime(points: list[dict], title: str, path: Path, engine_time: float | None = None,
                     ylabel: str = "Chamfer distance to simulator particles (m)",
                     reference: tuple[str, float] | None = None) -> np.ndarray:
    """Scatter of error (y) against run time per step (x, log): one point per method/setting.

    ``points``: dicts with label, time_s, error, and optionally low / high (an error bar
    from low to high) and baseline (the error of copy-last from the same start, drawn as
    an open grey marker at the same time, joined to the point: settings whose start
    clouds differ each have their own floor). ``reference``: (label, error) drawn as a
    dashed horizontal line (copy-last's error where all points share it, say).

    Up to ``KEYED_ABOVE`` points carry their label; with more (a sweep's settings, whose
    labels would overlap) each point carries its number and the labels are listed, by
    number, to the right of the axes."""
    keyed = len(points) > KEYED_ABOVE
    fig, ax = plt.subplots(figsize=(12 if keyed else 6, 4), dpi=100)
    baseline_labelled = False
    for number, p in enumerate(points, start=1):
        t = max(p["time_s"], 1e-7)
        if p.get("baseline") is not None:
            ax.plot([t, t], [p["error"], p["baseline"]], color="grey", ls=":", lw=0.8)
            ax.scatter([t], [p["baseline"]], s=30, facecolors="none", edgecolors="grey",
                       label=None if baseline_labelled else "copy-last, same start")
            baseline_labelled = True
        if "low" in p:
            ax.errorbar([t], [p["error"]], yerr=[[p["error"] - p["low"]], [p["high"] - p["error"]]], fmt="o",
                        capsize=3)
        else:
            ax.scatter([t], [p["error"]], s=36)
        ax.annotate(str(number) if keyed else p["label"], (t, p["error"]), fontsize=7, xytext=(4, 3),
                    textcoords="offset points")
    if engine_time:
        ax.axvline(engine_time, color="grey", ls="--", lw=1)
        ax.text(engine_time, ax.get_ylim()[1], "physics engine ", fontsize=7, va="top", ha="right", color="grey")
    if reference is not None:
        ax.axhline(reference[1], color="grey", ls="--", lw=1)
        ax.text(ax.get_xlim()[0], reference[1], f" {reference[0]}", fontsize=7, va="bottom", color="grey")
    if baseline_labelled:
        ax.legend(fontsize=7, loc="best")
    ax.set_xscale("log")
    # Over less than a decade matplotlib labels the minor ticks too: small and slanted, they
    # do not overlap.
    ax.tick_params(axis="x", which="minor", labelsize=6, labelrotation=45)
    ax.set_xlabel("run time per rollout step (s, log scale)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    if keyed:
        key = "\n".join(f"{n}: {p['label']}" for n, p in enumerate(points, start=1))
        ax.text(1.03, 1.0, key, transform=ax.transAxes, fontsize=6.5, va="top", ha="left", family="monospace")
        fig.subplots_adjust(left=0.085, right=0.5, bottom=0.2, top=0.91)   # the axes about as wide as unkeyed
    else:
        fig.tight_layout()
    fig.savefig(path)
    return _to_array(fig)


MATERIAL_COLOURS = {"fluid": "#1f77b4", "rigid": "#d62728", "granular": "#a0522d"}
SHAPE_COLOUR = "0.6"
MAX_DRAWN = 2000        # points drawn per cloud (a quarter of it per shape): more are thinned evenly (speed)


def _drawn(n: int, limit: int = MAX_DRAWN) -> np.ndarray:
    """Indices of at most ``limit`` of ``n`` points, evenly spread, the same every frame."""
    return np.arange(n) if n <= limit else np.linspace(0, n - 1, limit).astype(int)


def _scene_axes(fig, pos: int, bounds: np.ndarray, elev: float, azim: float):
    """A 3-D axes over ``bounds (2, 3)`` at one scale on every axis, viewed from (elev, azim)."""
    ax = fig.add_subplot(1, 2, pos, projection="3d")
    for axis, (lo, hi) in zip("xyz", bounds.T):
        getattr(ax, f"set_{axis}lim")(lo, hi)
    ax.set_box_aspect(bounds[1] - bounds[0])
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)", fontsize=7, labelpad=-8)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=-8)
    ax.set_zlabel("z (m)", fontsize=7, labelpad=-8)
    ax.tick_params(labelsize=5, pad=-3)
    return ax


def _xyz(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return points[:, 0], points[:, 1], points[:, 2]


def rollout_video(pred: np.ndarray, pred_colours: np.ndarray, truth: np.ndarray, truth_colours: np.ndarray,
                  shapes: list[np.ndarray], bounds: np.ndarray, method: str, path: Path, fps: int = 10,
                  dpi: int = 80, elev: float = 25.0, azim: float = -60.0) -> np.ndarray:
    """GIF of a rollout: prediction (left, titled ``method``) and simulator (right) in
    the same fixed 3-D view over the scene ``bounds (2, 3)``, the known shapes in grey.

    pred (H, N, 3), truth (H, P, 3): the matter at steps 1..H; pred_colours (N,),
    truth_colours (P,): a matplotlib colour per point; shapes: per shape its surface
    points (H, M, 3) at the same frames. Returns the frames (H, height, width, 3) uint8."""
    steps = min(len(pred), len(truth), *(len(s) for s in shapes))
    if steps == 0:
        raise ValueError("a rollout GIF needs at least one step of prediction, simulator and shapes")
    pi, ti = _drawn(pred.shape[1]), _drawn(truth.shape[1])
    shape_idx = [_drawn(s.shape[1], MAX_DRAWN // 4) for s in shapes]
    fig = plt.figure(figsize=(8, 4), dpi=dpi)
    panels = []
    for pos, (pts, idx, colours, label) in enumerate(((pred, pi, pred_colours, f"{method} (predicted)"),
                                                      (truth, ti, truth_colours, "simulator")), start=1):
        ax = _scene_axes(fig, pos, np.asarray(bounds, float), elev, azim)
        ax.set_title(label, fontsize=9)
        drawn = ax.scatter(*_xyz(pts[0, idx]), s=8, c=np.asarray(colours)[idx], depthshade=False, linewidths=0)
        known = [ax.scatter(*_xyz(s[0, i]), s=2, c=SHAPE_COLOUR, depthshade=False, linewidths=0)
                 for s, i in zip(shapes, shape_idx)]
        panels.append((pts, idx, drawn, known))
    title = fig.suptitle("", fontsize=10)
    fig.subplots_adjust(left=0, right=1, bottom=0.02, top=0.88, wspace=0.02)
    frames = []
    for k in range(steps):
        # Move the artists rather than redraw the axes (speed); 3-D scatters have no public setter.
        for pts, idx, drawn, known in panels:
            drawn._offsets3d = _xyz(pts[k, idx])
            for artist, s, i in zip(known, shapes, shape_idx):
                artist._offsets3d = _xyz(s[k, i])
        title.set_text(f"step {k + 1} / {steps}")
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    frames = np.stack(frames)
    iio.imwrite(path, frames, duration=1000 / fps, loop=0)
    return frames
