"""Lightning Trainer, logger and callbacks built from the config (``conf/trainer``,
``conf/logger``, ``conf/callbacks``), shared by the perception and dynamics stages; the
NaN/Inf guard."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback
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


def make_logger(cfg: DictConfig, stage: str):
    """The configured logger (``conf/logger``) for ``stage``'s events, or None when the
    logger group builds nothing (``logger=none``) or the run is a ``fast_dev_run``."""
    if not cfg.logger.get("_target_") or cfg.trainer.get("fast_dev_run"):
        return None
    return instantiate(cfg.logger, name=stage)


def make_callbacks(cfg: DictConfig, ckpt_dir: Path, monitor: str, with_logger: bool) -> list[Callback]:
    """The configured callbacks (``conf/callbacks``), the checkpoint writing ``best`` (by
    ``monitor``) and ``last`` into ``ckpt_dir``; none that needs what the run lacks."""
    out = []
    for name, node in (cfg.get("callbacks") or {}).items():
        if node is None:                      # `callbacks.<name>=null` removes one
            continue
        if name in ("checkpoint", "last_checkpoint"):
            if cfg.trainer.get("fast_dev_run"):
                continue
            out.append(instantiate(node, dirpath=str(ckpt_dir), monitor=monitor if name == "checkpoint" else None))
        elif name == "lr_monitor" and not with_logger:
            continue
        else:
            out.append(instantiate(node))
    return out


def make_trainer(cfg: DictConfig, stage: str, ckpt_dir: Path, max_epochs: int,
                 monitor: str = "val/loss", max_steps: int = -1, extra_callbacks=(), **overrides) -> L.Trainer:
    """``cfg.trainer`` instantiated for ``stage``: checkpoints in ``ckpt_dir``, events of the
    configured logger under ``<logger.save_dir>/<stage>``, the configured callbacks plus
    the stage's own; ``overrides``: Trainer arguments of this stage that win over
    ``cfg.trainer`` (e.g. ``gradient_clip_val``). ``fast_dev_run`` disables checkpoints
    and logger (Lightning)."""
    logger = make_logger(cfg, stage)
    callbacks = [*make_callbacks(cfg, ckpt_dir, monitor, logger is not None), *extra_callbacks]
    return instantiate(cfg.trainer, max_epochs=max_epochs, max_steps=max_steps, logger=logger or False,
                       callbacks=callbacks, default_root_dir=str(ckpt_dir), _convert_="all", **overrides)


def optimizers(parameters, optimizer_factory, scheduler_factory=None, monitor: str = "val/loss"):
    """``configure_optimizers``'s answer for both trained stages: the optimizer from its
    ``_partial_`` config (``optimizer_factory(params=...)``) and, when given, the scheduler
    (``scheduler_factory(optimizer=...)``).

    One convention for every scheduler: a plateau rule (``ReduceLROnPlateau``) steps once
    per epoch on ``monitor``; any other steps after every optimizer step, so its lengths
    (``T_max``, ``step_size``, ...) count optimizer steps, as the step budget does
    (``dynamics.max_steps``)."""
    opt = optimizer_factory(params=parameters)
    if scheduler_factory is None:
        return opt
    scheduler = scheduler_factory(optimizer=opt)
    if isinstance(scheduler, torch.optim.lr_scheduler.ReduceLROnPlateau):
        return {"optimizer": opt, "lr_scheduler": {"scheduler": scheduler, "monitor": monitor, "interval": "epoch"}}
    return {"optimizer": opt, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}


def fast_dev_run_suffix(cfg: DictConfig) -> str:
    """Appended to the cache key of a trained stage under ``trainer.fast_dev_run``: its
    one-batch model is stored apart (so ``stage=all debug=fast`` runs every stage on it)
    and never reused by, nor mistaken for, a real run."""
    return "-fast_dev_run" if cfg.trainer.get("fast_dev_run") else ""


def save_fast_dev_run(trainer: L.Trainer, ckpt_dir: Path) -> str:
    """Lightning writes no checkpoint under ``fast_dev_run``; this one lets the next stage run."""
    path = Path(ckpt_dir) / "fast_dev_run.ckpt"
    trainer.save_checkpoint(path)
    return str(path)


class CorruptCheckpointError(RuntimeError):
    """A checkpoint file cannot be read; the message names it."""


def load_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """``torch.load`` of a checkpoint of ours, with an error naming the file when it is
    truncated or not a checkpoint (instead of pickle's bare message)."""
    try:
        ckpt = torch.load(str(path), map_location=map_location, weights_only=False)
    except FileNotFoundError:
        raise
    except Exception as e:  # noqa: BLE001 - unpickling raises many kinds; all mean "unreadable"
        raise CorruptCheckpointError(f"checkpoint {path} is unreadable (truncated or not a checkpoint: "
                                     f"{type(e).__name__}: {e}); delete it and rerun its stage") from e
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise CorruptCheckpointError(f"checkpoint {path} is unreadable (no state_dict); delete it and rerun its stage")
    return ckpt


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


