"""Plot how the validation motion ratio and late Chamfer grow with training time.

    python -m experiments.training_curves LABEL=<dynamics stage dir> [LABEL=<dir> ...] --out curve.png

Each dynamics stage folder (``<dataset>/dynamics/<key>/``, printed by the dynamics stage
and named in ``summary.json``) holds ``curve.csv`` from ``intphys.dynamics.probe``: one
row per validation epoch with the training time and the whole-episode rollout scores
against the simulator. One line per folder in each of the two panels.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from intphys.dynamics.probe import read_curve  # noqa: E402


def plot(curves: dict[str, dict[str, list[float]]], out: Path) -> Path:
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6), dpi=100)
    for label, c in curves.items():
        ax1.plot(c["train_time_s"], c["motion_ratio"], marker="o", ms=3, label=label)
        ax2.plot(c["train_time_s"], c["late_chamfer"], marker="o", ms=3, label=label)
    ax1.axhline(1.0, color="grey", ls="--", lw=1)
    ax1.axhline(0.0, color="grey", ls=":", lw=1)
    ax1.set_ylabel("validation motion ratio (1 = simulator)")
    ax2.set_ylabel("validation late Chamfer (m)")
    for ax in (ax1, ax2):
        ax.set_xlabel("training time (s)")
        ax.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="LABEL=<dynamics stage folder>")
    ap.add_argument("--out", type=Path, default=Path("training_curve.png"))
    args = ap.parse_args(argv)
    curves = {}
    for item in args.runs:
        label, _, folder = item.rpartition("=")
        curves[label or folder] = read_curve(Path(folder) / "curve.csv")
    print(f"wrote {plot(curves, args.out)}")


if __name__ == "__main__":
    main()
