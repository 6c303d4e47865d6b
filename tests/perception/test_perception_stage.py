"""stage=perception and stage=points at tiny scale on the synthetic dataset."""

from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import open_dict

from intphys.cli import run
from intphys.generate.synthetic import write_synthetic_dataset
from intphys.perception.stage import build_datamodule, build_module, load_trained, perception_dir, perception_key
from intphys.points.stage import points_dir, points_key
from intphys.shared.dataset import DatasetIndex, MissingStageOutput
from intphys.shared.points_io import read_point_clouds


def val_loss(module, dm) -> float:
    module.eval()
    total, n = 0.0, 0
    with torch.no_grad():
        for batch in dm.val_dataloader():
            total += float(module.losses(module.render_batch(batch, perturb=False), batch)["loss"])
            n += 1
    return total / n


def test_missing_inputs_name_the_command(make_cfg):
    cfg = make_cfg(["scenario=granular_push", "generate.engine=analytic"])
    with pytest.raises(MissingStageOutput, match="python run.py stage=generate scenario=granular_push scale=tiny"):
        run(_with(cfg, stage="perception"))
    write_synthetic_dataset(cfg)
    with pytest.raises(MissingStageOutput, match="python run.py stage=perception scenario=granular_push scale=tiny"):
        run(_with(cfg, stage="points"))


def _with(cfg, **kw):
    with open_dict(cfg):
        for k, v in kw.items():
            cfg[k] = v
    return cfg


def test_fast_dev_run_trains_one_batch_and_stores_it_apart(pour):
    real_dir = perception_dir(pour)
    fast = _with(pour, stage="perception", trainer={**pour.trainer, "fast_dev_run": True})
    out = run(fast)["perception"]
    assert out["steps"] == 1 and out["checkpoint"].endswith("fast_dev_run.ckpt")
    assert perception_dir(fast) == real_dir.with_name(real_dir.name + "-fast_dev_run")
    assert (perception_dir(fast) / "done.json").exists()
    assert not real_dir.exists()                        # the real run's key holds nothing


@pytest.mark.slow
def test_short_training_lowers_the_loss_and_writes_checkpoint_and_events(pour):
    import lightning as L

    with open_dict(pour):
        pour.perception.train.max_epochs = 4
        # The tiny scale's 1e-3 is tuned to reach the read-out's occupancy threshold
        # quickly; this test asks only that a short run lowers the validation loss.
        pour.perception.optimizer.lr = 3.0e-4
    L.seed_everything(pour.seed, workers=True, verbose=False)
    dm = build_datamodule(pour, DatasetIndex.from_config(pour))
    dm.setup()
    before = val_loss(build_module(pour), dm)
    summary = run(_with(pour, stage="perception"))["perception"]
    assert Path(summary["checkpoint"]).exists() and (perception_dir(pour) / "last.ckpt").exists()
    assert summary["key"] == perception_key(pour) and summary["steps"] == 4 * pour.perception.data.train_frames_per_epoch // pour.perception.data.frames_per_batch
    assert np.isfinite(summary["val_psnr"]) and summary["train_time_s"] > 0
    events = list(Path(pour.logger.save_dir, "perception").rglob("events.out.tfevents.*"))
    assert events
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(events[0].parent)).Reload()
    tags = acc.Tags()
    assert {"train/loss_step", "val/loss", "val/psnr", "val/psnr_const", "val/mask_iou"} <= set(tags["scalars"])
    assert {"val/rendered_vs_true", "val/opacity_vs_mask", "val/depth"} <= set(tags["images"])
    encoder, field, ckpt = load_trained(pour)
    trained = build_module(pour)
    trained.load_state_dict(torch.load(ckpt, weights_only=False)["state_dict"])
    after = val_loss(trained, dm)
    assert after < before
    # A rerun reuses the finished model instead of training again.
    again = run(_with(pour, stage="perception"))["perception"]
    assert again["reused"] and again["checkpoint"] == summary["checkpoint"]


def test_interrupted_training_resumes_from_last(pour, monkeypatch):
    import intphys.perception.stage as stage

    with open_dict(pour):
        pour.perception.train.max_epochs = 1
    run(_with(pour, stage="perception"))
    (perception_dir(pour) / "done.json").unlink()          # as if killed after the checkpoint
    seen = {}
    real = stage.make_trainer

    def spy(*a, **kw):
        tr = real(*a, **kw)
        orig = tr.fit
        tr.fit = lambda *fa, **fkw: (seen.setdefault("ckpt", fkw.get("ckpt_path")), orig(*fa, **fkw))[1]
        return tr

    monkeypatch.setattr(stage, "make_trainer", spy)
    out = run(_with(pour, stage="perception"))["perception"]
    assert seen["ckpt"] and seen["ckpt"].endswith("last.ckpt") and not out.get("reused")
    assert (perception_dir(pour) / "done.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["fluid_pour", "fluid_cube_shake", "granular_push"])
def test_perception_then_points_for_every_scene(make_cfg, scenario):
    cfg = make_cfg([f"scenario={scenario}"])
    write_synthetic_dataset(cfg)
    p = run(_with(cfg, stage="perception"))["perception"]
    assert Path(p["checkpoint"]).exists()
    s = run(_with(cfg, stage="points"))["points"]
    index = DatasetIndex.from_config(cfg)
    out = points_dir(cfg)
    assert Path(s["points_dir"]) == out and s["key"] == points_key(cfg) and (out / "summary.json").exists()
    names = [p for split in ("train", "val", "test", "extrapolate") for p in index.episode_paths(split)]
    assert s["n_frames"] == len(names) * cfg.scale.frames
    for path in names:
        clouds, attrs = read_point_clouds(out / path.name)
        assert len(clouds) == cfg.scale.frames and attrs["checkpoint"] == p["checkpoint"]
        for pts, cls in clouds:
            assert pts.shape[1] == 3 and np.isfinite(pts).all()
            assert set(np.unique(cls)) <= set(range(1, len(index.classes)))   # never background
    assert s["time_per_frame_s"] > 0 and set(s["chamfer"]) <= {"train", "val", "test", "extrapolate"}
    # Only the scene's classes: nothing named that the scene does not have.
    for per_class in s["chamfer"].values():
        assert set(per_class) <= set(index.classes[1:])
    # A rerun reads the clouds back instead of extracting them again, and keeps their timing.
    again = run(_with(cfg, stage="points"))["points"]
    assert again["n_extracted"] == 0 and again["time_per_frame_s"] == pytest.approx(s["time_per_frame_s"])
    assert again["chamfer"] == s["chamfer"] and again["chamfer_before_fps"] == s["chamfer_before_fps"]
