"""Picture of one episode frame: the V views side by side (RGB above, masks below).

    python -m scripts.episode_views EPISODE.h5 --frame 20 --out docs/figures/x.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from intphys.shared.episode import read_episode

MASK_PALETTE = np.array([[255, 255, 255], [40, 110, 230], [220, 60, 50], [100, 165, 105], [70, 170, 70],
                         [170, 170, 185]], dtype=np.uint8)


def views_image(episode_path: str | Path, frame: int, with_masks: bool = True) -> np.ndarray:
    """(H or 2H, V*W, 3) uint8 picture of frame ``frame``."""
    ep = read_episode(episode_path, frames=slice(frame, frame + 1))
    rgb = np.concatenate(list(ep.images[0]), axis=1)
    if not with_masks:
        return rgb
    masks = np.concatenate(list(ep.masks[0]), axis=1)
    return np.concatenate([rgb, MASK_PALETTE[masks % len(MASK_PALETTE)]], axis=0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episode")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(args.out, views_image(args.episode, args.frame))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
