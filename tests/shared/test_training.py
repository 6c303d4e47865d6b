"""The Trainer, logger and callbacks are built from the config."""

from __future__ import annotations

from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger

from intphys.shared.compose import compose_config
from intphys.shared.training import NonFiniteGuard, make_trainer


def test_any_trainer_flag_reaches_the_trainer(tmp_path):
    cfg = compose_config(["+trainer.limit_train_batches=0.1", "trainer.log_every_n_steps=7"], tmp_path)
    trainer = make_trainer(cfg, "dynamics", tmp_path / "ckpt", max_epochs=3)
    assert trainer.limit_train_batches == 0.1 and trainer.log_every_n_steps == 7 and trainer.max_epochs == 3


def test_logger_and_callbacks_come_from_their_groups(tmp_path):
    cfg = compose_config([], tmp_path)
    trainer = make_trainer(cfg, "perception", tmp_path / "ckpt", max_epochs=1, monitor="val/psnr")
    assert isinstance(trainer.logger, TensorBoardLogger) and trainer.logger.name == "perception"
    kinds = {type(c) for c in trainer.callbacks}
    assert {NonFiniteGuard, ModelCheckpoint, LearningRateMonitor} <= kinds
    ckpt = next(c for c in trainer.callbacks if isinstance(c, ModelCheckpoint))
    assert ckpt.monitor == "val/psnr" and ckpt.dirpath == str(tmp_path / "ckpt")


def test_no_logger_drops_what_needs_one(tmp_path):
    cfg = compose_config(["logger=none"], tmp_path)
    trainer = make_trainer(cfg, "dynamics", tmp_path / "ckpt", max_epochs=1)
    assert trainer.logger is None
    assert not any(isinstance(c, LearningRateMonitor) for c in trainer.callbacks)
    fast = make_trainer(compose_config(["debug=fast"], tmp_path), "dynamics", tmp_path / "c2", max_epochs=1)
    # Lightning keeps a default (suppressed) checkpoint of its own; ours is not built.
    assert not any(isinstance(c, ModelCheckpoint) and c.dirpath == str(tmp_path / "c2") for c in fast.callbacks)


def test_corrupt_checkpoint_is_named(tmp_path):
    import pytest

    from intphys.dynamics.inference import load_dynamics
    from intphys.shared.training import CorruptCheckpointError

    bad = tmp_path / "best.ckpt"
    bad.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(CorruptCheckpointError, match=r"checkpoint .*best.ckpt is unreadable"):
        load_dynamics(bad)


def test_a_plateau_rule_steps_per_epoch_any_other_scheduler_per_optimizer_step():
    from functools import partial

    import torch

    from intphys.shared.training import optimizers

    params = [torch.nn.Parameter(torch.zeros(2))]
    adam = partial(torch.optim.Adam, lr=1e-3)
    assert isinstance(optimizers(params, adam), torch.optim.Adam)
    plateau = optimizers(params, adam, partial(torch.optim.lr_scheduler.ReduceLROnPlateau, factor=0.2))
    assert plateau["lr_scheduler"]["interval"] == "epoch" and plateau["lr_scheduler"]["monitor"] == "val/loss"
    cosine = optimizers(params, adam, partial(torch.optim.lr_scheduler.CosineAnnealingLR, T_max=10, eta_min=1e-4))
    assert cosine["lr_scheduler"]["interval"] == "step" and "monitor" not in cosine["lr_scheduler"]
    sched = cosine["lr_scheduler"]["scheduler"]
    for _ in range(10):
        cosine["optimizer"].step()
        sched.step()
    assert abs(cosine["optimizer"].param_groups[0]["lr"] - 1e-4) < 1e-12     # at eta_min after T_max steps
