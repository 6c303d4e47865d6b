"""A strip of frames from an evaluation rollout GIF, for documents.

    python -m experiments.rollout_strip outputs/<scene>/small/<time>/eval/rollout_test_<episode>.gif \
        docs/figures/rollout_<scene>.png [--frames 4] [--scale 0.6]

Picks ``--frames`` frames evenly from the first to the last step, stacks them top to
bottom (each frame already shows the prediction beside the simulator and its step).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v3 as iio
import numpy as np


def strip(frames: np.ndarray, n: int, scale: float) -> np.ndarray:
    """(T, H, W, 3) frames -> (n * h, w, 3): ``n`` evenly spaced frames, each resized by
    ``scale`` (nearest pixel, so no new dependency)."""
    if len(frames) == 0:
        raise ValueError("the GIF has no frames")
    idx = np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int)
    picked = frames[idx][..., :3]
    rows = np.clip((np.arange(int(picked.shape[1] * scale)) / scale).astype(int), 0, picked.shape[1] - 1)
    cols = np.clip((np.arange(int(picked.shape[2] * scale)) / scale).astype(int), 0, picked.shape[2] - 1)
    return np.concatenate([f[rows][:, cols] for f in picked], axis=0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gif", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--scale", type=float, default=0.6)
    args = ap.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(args.out, strip(iio.imread(args.gif), args.frames, args.scale))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
