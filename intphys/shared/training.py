"""Lightning Trainer construction shared by the perception and dynamics stages."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback, LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger
from omegaconf import DictConfig


class NonFiniteError(FloatingPointError):
    """A loss or gradient became NaN/Inf; the message says where."""


class NonFiniteGuard(Callback):
    """Stop training on a NaN/Inf loss or gradient, naming the batch it came from.

    The LightningModule may put a human-readable origin (episode, frame) of the
    current batch into ``pl_module.batch_origin``; it is quoted in the error.
    """

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        loss = outputs["loss"] if isinstance(outputs, dict) else outputs
        if loss is not None and not torch.isfinite(loss).all():
            raise NonFiniteError(f"non-finite training loss {loss.item()} at epoch {trainer.current_epoch}, "
                                 f"batch {batch_idx}: {getattr(pl_module, 'batch_origin', 'origin unknown')}")

    def on_before_optimizer_step(self, trainer, pl_module, optimizer):
        for name, p in pl_module.named_parameters():
            if p.grad is not None and not torch.isfinite(p.grad).all():
                raise NonFiniteError(f"non-finite gradient in {name} at epoch {trainer.current_epoch}, "
                                     f"step {trainer.global_step}: "
                                     f"{getattr(pl_module, 'batch_origin', 'origin unknown')}")


def resolve_accelerator(device: str) -> str:
    if device == "auto":
        return "gpu" if torch.cuda.is_available() else "cpu"
    return "gpu" if device == "cuda" else "cpu"


def make_trainer(cfg: DictConfig, stage: str, ckpt_dir: Path, max_epochs: int,
                 monitor: str = "val/loss", max_steps: int = -1, extra_callbacks=()) -> L.Trainer:
    """A Trainer for ``stage`` writing checkpoints to ``ckpt_dir`` and TensorBoard
    events to ``<logger.save_dir>/<stage>``. ``fast_dev_run`` disables both (Lightning)."""
    t = cfg.trainer
    logger = False
    if cfg.logger.name == "tensorboard" and not t.fast_dev_run:
        logger = TensorBoardLogger(save_dir=str(cfg.logger.save_dir), name=stage, version="")
    callbacks = [NonFiniteGuard(), *extra_callbacks]
    if not t.fast_dev_run:
        callbacks.append(ModelCheckpoint(dirpath=str(ckpt_dir), filename="best", monitor=monitor,
                                         mode="min", save_last=True, save_top_k=1))
        if logger:
            callbacks.append(LearningRateMonitor(logging_interval="epoch"))
    return L.Trainer(
        accelerator=resolve_accelerator(str(t.accelerator)),
        devices=t.devices,
        precision=t.precision,
        max_epochs=max_epochs,
        max_steps=max_steps,
        logger=logger,
        callbacks=callbacks,
        log_every_n_steps=t.log_every_n_steps,
        enable_progress_bar=t.enable_progress_bar,
        enable_model_summary=False,
        fast_dev_run=t.fast_dev_run,
        gradient_clip_val=t.gradient_clip_val,
        deterministic=t.deterministic,
        default_root_dir=str(ckpt_dir),
    )


def resume_checkpoint(ckpt_dir: Path) -> str | None:
    """Path of ``last.ckpt`` when an interrupted run left one (Lightning resumes from it)."""
    last = Path(ckpt_dir) / "last.ckpt"
    return str(last) if last.exists() else None


def finite_or_raise(x: torch.Tensor, where: str) -> torch.Tensor:
    """Return ``x`` or raise ``NonFiniteError`` saying ``where`` it went non-finite."""
    if not torch.isfinite(x).all():
        bad = (~torch.isfinite(x)).sum().item()
        raise NonFiniteError(f"{bad} non-finite values in {where}")
    return x


