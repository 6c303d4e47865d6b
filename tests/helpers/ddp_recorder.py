"""A callback for the DDP test: each rank appends the windows it trains on to its own file."""

from __future__ import annotations

from pathlib import Path

from lightning.pytorch.callbacks import Callback


class RecordSamples(Callback):
    def __init__(self, out_dir: str):
        self.out_dir = Path(out_dir)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        self.out_dir.mkdir(parents=True, exist_ok=True)
        with open(self.out_dir / f"rank{trainer.global_rank}.txt", "a") as fh:
            fh.write("\n".join(f"{trainer.current_epoch} {o}" for o in batch["origins"]) + "\n")
