"""The dynamics stage end to end: fast_dev_run, a short real run per scene, NaN reports,
and (slow) learning that beats the copy-last prediction."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import open_dict

from intphys.dynamics import stage
from intphys.dynamics.copy_last import rollout as copy_last
from intphys.dynamics.inference import load_dynamics, rollout
from intphys.generate.synthetic import write_synthetic_dataset
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode
from intphys.shared.training import NonFiniteError

from .toy_data import pseudo_inferred_clouds

SCENES = ["fluid_pour", "fluid_cube_shake", "granular_push"]


@pytest.fixture
def synthetic(make_cfg, tmp_path, monkeypatch):
    """``synthetic(scene, overrides)`` -> cfg with the lead's analytic dataset and
    pseudo-inferred clouds; ``stage.existing_points_dir`` points at them."""

    def _make(scene, overrides=()):
        cfg = make_cfg([f"scenario={scene}", "stage=dynamics", *overrides])
        write_synthetic_dataset(cfg)
        points = pseudo_inferred_clouds(cfg, tmp_path / "points")
        monkeypatch.setattr(stage, "existing_points_dir", lambda _cfg: points)
        return cfg

    return _make


@pytest.mark.parametrize("scene", SCENES)
def test_fast_dev_run(synthetic, scene):
    cfg = synthetic(scene, ["debug=fast"])
    summary = stage.run(cfg)
    # The one-batch model is stored under a key of its own, so the evaluation can run on it
    # and no real run ever reuses it.
    assert summary["key"].endswith("-fast_dev_run") and summary["checkpoint"].endswith("fast_dev_run.ckpt")
    assert summary["avg_neighbours"] is not None
    assert summary["materials"] == list(cfg.scenario.materials)


@pytest.mark.parametrize("scene", SCENES)
def test_short_run_writes_checkpoint_events_and_reuses_them(synthetic, scene):
    cfg = synthetic(scene, ["dynamics.epochs=1"])
    summary = stage.run(cfg)
    ckpt = summary["checkpoint"]
    assert ckpt and ckpt.endswith(".ckpt")
    assert np.isfinite(summary["test_chamfer"]) and np.isfinite(summary["copy_last_chamfer"])
    assert summary["avg_neighbours"] > 0
    events = list(Path(cfg.logger.save_dir).rglob("events.out.*"))
    assert events, "no tensorboard events written"
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags = EventAccumulator(str(events[0].parent)).Reload().Tags()
    assert "val/rollout" in tags["images"]
    assert {"train/loss", "val/loss", "train/spacing", "val/avg_neighbours"} <= set(tags["scalars"])
    # Per-material terms exist for the scene's materials only.
    per_material = {t.split("chamfer_")[1] for t in tags["scalars"] if t.startswith("val/chamfer_")}
    assert per_material == set(cfg.scenario.materials)
    # The checkpoint is self-contained: the evaluation's API rolls an episode out from it.
    model = load_dynamics(ckpt)
    assert model.materials == list(cfg.scenario.materials)
    assert float(model.vel_scale) == pytest.approx(summary["vel_scale"])
    index = DatasetIndex.from_config(cfg)
    ep = read_episode(index.episode_paths("test")[0], images=False)
    free = np.isin(ep.class_id, [index.classes.index(c) for c in ("fluid", "cube", "granular") if c in index.classes])
    shapes = [ep.shapes[n]["points"] for n in index.shapes]
    pred = rollout(model, ep.positions[0, free], ep.class_id[free], shapes, horizon=ep.n_frames - 1, n_past=0)
    assert pred.shape == (ep.n_frames - 1, int(free.sum()), 3) and torch.isfinite(pred).all()
    # A second call reuses the finished key.
    again = stage.run(cfg)
    assert again == json.loads(json.dumps(summary))


def test_step_budget_stops_training_and_rollout_score_picks_the_checkpoint(synthetic):
    """``dynamics.max_steps`` ends training at that optimizer step whatever the machine's
    speed; ``checkpoint_metric=val/late_chamfer`` keeps the epoch whose validation
    rollouts scored best (the probe's curve), not the last or the lowest-loss one."""
    cfg = synthetic("granular_push", ["baseline=gt_particles", "dynamics.epochs=50", "dynamics.max_steps=7",
                                      "+trainer.limit_train_batches=3",
                                      "dynamics.checkpoint_metric=val/late_chamfer"])
    summary = stage.run(cfg)
    assert summary["steps"] == 7
    rows = (Path(summary["checkpoint"]).parent / "curve.csv").read_text().strip().splitlines()[1:]
    late = [float(r.split(",")[4]) for r in rows]
    best = torch.load(summary["checkpoint"], map_location="cpu", weights_only=False)
    monitor = next(v for k, v in best["callbacks"].items() if "ModelCheckpoint" in k and v.get("monitor"))
    assert monitor["monitor"] == "val/late_chamfer"
    assert float(monitor["best_model_score"]) == pytest.approx(min(late), rel=1e-5)


def test_training_twice_gives_bit_identical_weights(synthetic):
    """The same config trained a second time from scratch, with the same torch thread
    count, gives the same weights to the bit (seeded windows, noise and sampling); the
    summary records that thread count, which reproducing a model needs (across counts the
    reductions run in another order and the weights drift apart)."""
    import shutil

    cfg = synthetic("fluid_pour", ["dynamics.max_steps=5", "dynamics.epochs=3", "+trainer.limit_train_batches=3"])
    first = stage.run(cfg)
    weights = torch.load(first["checkpoint"], map_location="cpu", weights_only=False)["state_dict"]
    shutil.rmtree(Path(first["checkpoint"]).parent)
    second = stage.run(cfg)
    again = torch.load(second["checkpoint"], map_location="cpu", weights_only=False)["state_dict"]
    assert second["torch_threads"] == first["torch_threads"] == torch.get_num_threads()
    assert second["steps"] == first["steps"] == 5
    assert weights.keys() == again.keys()
    changed = [k for k in weights if not torch.equal(weights[k], again[k])]
    assert not changed, f"weights differ between two identical runs: {changed[:5]}"
    assert second["val_loss"] == first["val_loss"]


def test_an_epoch_cap_below_the_step_budget_is_said_at_start(synthetic, caplog):
    assert stage.epoch_cap_warning(840, 200, 3).startswith("dynamics.max_steps=840 will not be reached")
    assert "at step 600" in stage.epoch_cap_warning(840, 200, 3) and "at least 280" in stage.epoch_cap_warning(840, 200, 3)
    assert stage.epoch_cap_warning(840, 200, 5) is None and stage.epoch_cap_warning(None, 1, 1) is None
    assert stage.batches_per_epoch(10, None) == 10 and stage.batches_per_epoch(10, 3) == 3
    assert stage.batches_per_epoch(10, 0.5) == 5
    cfg = synthetic("granular_push", ["baseline=gt_particles", "dynamics.epochs=2", "dynamics.max_steps=7",
                                      "+trainer.limit_train_batches=3"])
    with caplog.at_level("WARNING", logger="intphys.dynamics"):
        summary = stage.run(cfg)
    assert summary["steps"] == 6
    assert any("dynamics.max_steps=7 will not be reached" in r.getMessage() and "at step 6" in r.getMessage()
               for r in caplog.records)


def test_weight_averaging_saves_the_averaged_weights_and_keeps_old_keys(synthetic):
    """``dynamics.ema_decay``: the checkpoints hold the averaged weights as their
    ``state_dict`` (what the evaluation loads) and the last step's under
    ``current_model_state``; null (the default) leaves every model key as it was."""
    from intphys.shared.paths import dynamics_key

    base = ["baseline=gt_particles", "dynamics.epochs=2", "dynamics.max_steps=6", "+trainer.limit_train_batches=3"]
    plain = synthetic("granular_push", base)
    cfg = synthetic("granular_push", [*base, "dynamics.ema_decay=0.5"])
    assert dynamics_key(plain, "src") != dynamics_key(cfg, "src")
    no_field = plain.copy()
    with open_dict(no_field):
        del no_field.dynamics["ema_decay"]
    assert dynamics_key(plain, "src") == dynamics_key(no_field, "src")
    assert [type(c).__name__ for c in stage.weight_averaging(0.5)] == ["EMAWeightAveraging"]
    assert stage.weight_averaging(None) == []
    summary = stage.run(cfg)
    assert summary["steps"] == 6 and np.isfinite(summary["test_chamfer"])
    last = torch.load(Path(summary["checkpoint"]).parent / "last.ckpt", map_location="cpu", weights_only=False)
    averaged, current = last["state_dict"], last["current_model_state"]
    assert averaged.keys() == current.keys()
    assert any(not torch.equal(averaged[k], current[k]) for k in averaged if averaged[k].is_floating_point())
    model = load_dynamics(str(Path(summary["checkpoint"]).parent / "last.ckpt"))
    name, value = next((k, v) for k, v in averaged.items() if k.startswith("simulator.") and v.is_floating_point()
                       and not torch.equal(v, current[k]))
    assert torch.equal(model.state_dict()[name[len("simulator."):]], value)      # the averaged one, not the last


def test_gradient_clip_reaches_the_dynamics_trainer_and_only_its_key(synthetic, monkeypatch):
    """``dynamics.gradient_clip_val``: the dynamics stage's Trainer clips the global norm at
    that value (the trainer group's own setting stays for the other stages); null, the
    default, leaves every model key as it was, any value makes a new one."""
    from intphys.shared.paths import dynamics_key

    base = ["baseline=gt_particles", "dynamics.epochs=1", "dynamics.max_steps=2", "+trainer.limit_train_batches=2"]
    plain, clipped = synthetic("granular_push", base), synthetic("granular_push", [*base, "dynamics.gradient_clip_val=0.5"])
    no_field = plain.copy()
    with open_dict(no_field):
        del no_field.dynamics["gradient_clip_val"]
    assert dynamics_key(plain, "src") == dynamics_key(no_field, "src") != dynamics_key(clipped, "src")
    assert plain.trainer.gradient_clip_val is None
    made = []
    real = stage.make_trainer

    def spy(*args, **kwargs):
        made.append(real(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(stage, "make_trainer", spy)
    norms = []
    # Lightning passes the step a closure that runs the backward pass and then clips: run
    # it, read the norm the update will use, then step on those gradients.
    real_step = torch.optim.Adam.step

    def seen_step(self, closure=None):
        with torch.enable_grad():
            loss = closure() if closure is not None else None
        grads = [p.grad for g in self.param_groups for p in g["params"] if p.grad is not None]
        norms.append(float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(x) for x in grads]))))
        real_step(self)
        return loss

    monkeypatch.setattr(torch.optim.Adam, "step", seen_step)
    summary = stage.run(clipped)
    assert summary["steps"] == 2 and np.isfinite(summary["test_chamfer"])
    assert made[-1].gradient_clip_val == 0.5 and made[-1].gradient_clip_algorithm == "norm"
    assert len(norms) == 2 and max(norms) <= 0.5 + 1e-5
    norms.clear()
    stage.run(synthetic("granular_push", [*base, "dynamics.max_steps=1"]))     # unclipped: a norm above 0.5 seen
    assert made[-1].gradient_clip_val is None and norms and max(norms) > 0.5


def test_a_gradient_clip_that_is_not_positive_fails_at_start(make_cfg):
    from intphys.shared.config import ConfigError, validate_dynamics

    for bad in (0, -1.0, "big"):
        cfg = make_cfg([f"dynamics.gradient_clip_val={bad}"])
        with pytest.raises(ConfigError, match=r"dynamics.gradient_clip_val="):
            validate_dynamics(cfg.dynamics)


def test_an_ema_decay_outside_0_1_fails_at_start(make_cfg):
    from intphys.shared.config import ConfigError, validate_dynamics

    for bad in (1.0, 0, -0.1, True):
        cfg = make_cfg([f"dynamics.ema_decay={bad}"])
        with pytest.raises(ConfigError, match=r"dynamics.ema_decay=.*allowed: a decay in \(0, 1\), or null"):
            validate_dynamics(cfg.dynamics)


def test_nan_loss_is_reported_with_episode_and_frames(synthetic, monkeypatch):
    cfg = synthetic("fluid_pour", ["debug=fast"])
    real_build = stage.build_simulator

    def poisoned(*args, **kwargs):
        sim = real_build(*args, **kwargs)
        sim.network.decoder[-1].bias.data[0] = float("nan")
        return sim

    monkeypatch.setattr(stage, "build_simulator", poisoned)
    with pytest.raises(NonFiniteError, match=r"episode \S+ frames \d+-\d+"):
        stage.run(cfg)


def test_copy_last_baseline_trains_nothing(synthetic):
    cfg = synthetic("granular_push", ["baseline=copy_last"])
    assert stage.run(cfg)["checkpoint"] is None
    pts = torch.rand(5, 3)
    out = copy_last(None, pts, None, None, horizon=3)
    assert out.shape == (3, 5, 3) and torch.equal(out[2], pts)


@pytest.mark.slow
def test_learned_dynamics_beats_copy_last(toy_dataset, monkeypatch):
    """Tiny toy data (a plate drags a blob): the trained model's test rollouts are closer
    to the clouds than copying the last frame."""
    cfg, points = toy_dataset(["scenario=fluid_pour", "dynamics.epochs=4", "dynamics.data.horizon=4"],
                              T=24, splits={"train": 8, "val": 1, "test": 2})
    monkeypatch.setattr(stage, "existing_points_dir", lambda _cfg: points)
    summary = stage.run(cfg)
    assert summary["test_chamfer"] < 0.8 * summary["copy_last_chamfer"], summary


@pytest.mark.slow
def test_gns_baseline_learns_the_toy_motion(toy_dataset):
    """The GNS-style baseline (simulator particles, 5 past velocities, 10 message-passing
    steps, one-step loss) learns the toy motion: its test rollouts beat copy-last."""
    cfg, _ = toy_dataset(["scenario=fluid_pour", "baseline=gns", "dynamics.epochs=6", "dynamics.network.hidden=64"],
                         T=24, splits={"train": 8, "val": 1, "test": 2})
    assert cfg.dynamics.network.steps == 10 and cfg.dynamics.n_history == 5 and cfg.dynamics.data.horizon == 1
    summary = stage.run(cfg)
    assert summary["source"] == "particles"
    assert summary["test_chamfer"] < 0.8 * summary["copy_last_chamfer"], summary
