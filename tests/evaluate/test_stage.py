"""The evaluate stage's ``run`` end to end on a synthetic FluidPour dataset (the analytic stand-in), with
stand-ins for the trained parts: inferred clouds made from the particles and a "model"
that lets the liquid sink 1 mm per step. Checks what the stage writes, not the physics."""

import json
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
import torch
from omegaconf import open_dict

from intphys.dynamics import inference
from intphys.evaluate import stage
from intphys.points.stage import points_dir
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode
from intphys.shared.points_io import write_point_clouds


def sinking(model, init_points, init_class, shape_points, horizon, **_):
    pos = torch.as_tensor(np.asarray(init_points), dtype=torch.float32)
    steps = torch.arange(1, horizon + 1, dtype=torch.float32)[:, None, None] * torch.tensor([0.0, 0.0, -0.001])
    return pos[None] + steps, SimpleNamespace(n_clamped=0)


def fake_clouds(cfg, index: DatasetIndex) -> None:
    """Every other liquid particle, 1 mm off, plus the shapes' surface points (dropped by the evaluation)."""
    out = points_dir(cfg)
    shape_class = index.classes.index("target_container")
    for split in ("test", "extrapolate"):
        for path in index.episode_paths(split):
            ep = read_episode(path, images=False)
            liquid = ep.class_id == index.classes.index("fluid")
            clouds = [(np.concatenate([p[liquid][::2] + 0.001, ep.shapes["target_container"]["points"][t]]),
                       np.concatenate([ep.class_id[liquid][::2], np.full(ep.shapes["target_container"]["points"].shape[1],
                                                                          shape_class)]))
                      for t, p in enumerate(ep.positions)]
            write_point_clouds(out / f"{path.stem}.h5", clouds, {"episode": path.stem})


def strict_json(text: str) -> dict:
    def refuse(name):
        raise ValueError(f"{name} in metrics.json")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.slow
def test_run_evaluate_writes_motion_quantities_floor_and_rollouts(pour, monkeypatch):
    cfg = pour
    with open_dict(cfg):
        cfg.eval.stiff_cases = []
        cfg.eval.max_episodes = 1
        cfg.eval.bf16_rollouts = True      # on every CPU (emulated where it has no bfloat16)
    index = DatasetIndex.from_config(cfg)
    fake_clouds(cfg, index)
    # The stand-in model's folder holds a training curve: its tail is the validation score.
    model_dir = Path(cfg.paths.output_dir) / "model"
    model_dir.mkdir(parents=True)
    (model_dir / "curve.csv").write_text("epoch,step,train_time_s,motion_ratio,late_chamfer,val_loss,"
                                         "copy_last_late_chamfer\n0,4,1.0,0.5,0.03,0.1,0.08\n1,8,2.0,0.7,0.02,0.1,0.08\n")
    monkeypatch.setattr(stage, "dynamics_summary", lambda cfg, index: {"checkpoint": str(model_dir / "best.ckpt")})
    monkeypatch.setattr(inference, "load_dynamics", lambda path: None)
    monkeypatch.setattr(inference, "rollout", sinking)
    summary = stage.run(cfg)
    out = Path(cfg.paths.output_dir) / "eval"
    m = strict_json((out / "metrics.json").read_text())
    assert m["validation"] == pytest.approx({"epochs": 2, "late_chamfer": 0.025, "motion_ratio": 0.6,
                                             "copy_last_late_chamfer": 0.08})
    assert m["quantities"] == ["poured_fraction"] and set(m["perception_floor"]) == {"test", "extrapolate"}
    for method in ("learned", "learned_bf16", "copy_last"):
        for split in ("test", "extrapolate"):
            v = m["methods"][method][split]
            assert v["episodes"] == 1 and v["motion_skipped_steps"] == {"fluid": 0}
            assert v["late_chamfer"]["fluid"] > 0 and v["above_floor"]["fluid"]["ratio"] > 0
            q = v["quantities"]["poured_fraction"]
            assert q["episodes"] == 1 and 0 <= q["pred_last"] <= 1 and len(q["pred_per_step"]) == 11
    assert m["methods"]["copy_last"]["test"]["motion_ratio"]["fluid"] in (0.0, None)
    assert summary["versus_copy_last"].keys() == {"test", "extrapolate"}
    assert summary["late_chamfer"]["test"] == m["methods"]["learned"]["test"]["late_chamfer_mean"]
    saved = list((out / "rollouts" / "test").glob("*.h5"))
    assert len(saved) == 1
    with h5py.File(saved[0]) as f:
        assert set(f) == {"learned", "learned_bf16", "copy_last"} and f["learned"].attrs["split"] == "test"
        copy, start = f["copy_last/points"][()], f["copy_last/points"][0]
        assert copy.shape[0] == 11 and (copy == start).all()
        np.testing.assert_allclose(f["learned/points"][3], start + [0, 0, -0.004], atol=1e-6)
    report = (out / "report.md").read_text()
    assert "late Chamfer 0.0250 against copy-last's 0.0800" in report
    assert "## Motion and density-matched Chamfer" in report and "| learned | test | poured_fraction |" in report
    for name in ("chamfer_matched_per_step.png", "poured_fraction_per_step.png", "chamfer_per_step.png"):
        assert (out / name).exists()
    assert list(out.glob("rollout_test_*.gif")) and list((Path(cfg.logger.save_dir) / "evaluate").rglob("events.*"))


def test_missing_inputs_name_the_command_that_makes_them(pour):
    """Without inferred clouds the stage names the points stage; with clouds but no trained
    model, the dynamics stage; both before any rollout runs."""
    from intphys.shared.dataset import MissingStageOutput

    cfg = pour
    with pytest.raises(MissingStageOutput, match=r"no inferred point clouds .*stage=points scenario=fluid_pour"):
        stage.run(cfg)
    fake_clouds(cfg, DatasetIndex.from_config(cfg))
    with pytest.raises(MissingStageOutput, match=r"no trained dynamics model .*stage=dynamics scenario=fluid_pour"):
        stage.run(cfg)


def test_particle_baseline_gets_the_per_particle_error(pour, monkeypatch):
    """source=particles: every method also gets the per-particle error against the same
    simulator particles; copy-last's last-step error is how far the subset moved."""
    cfg = pour
    with open_dict(cfg):
        cfg.eval.stiff_cases = []
        cfg.eval.max_episodes = 1
        cfg.eval.splits = ["test"]
        cfg.eval.videos = False
        cfg.dynamics.data.source, cfg.dynamics.data.max_particles = "particles", 30
    monkeypatch.setattr(stage, "dynamics_summary", lambda cfg, index: {"checkpoint": "stand-in"})
    monkeypatch.setattr(inference, "load_dynamics", lambda path: None)
    monkeypatch.setattr(inference, "rollout", sinking)
    stage.run(cfg)
    out = Path(cfg.paths.output_dir) / "eval"
    m = strict_json((out / "metrics.json").read_text())
    index = DatasetIndex.from_config(cfg)
    path = index.episode_paths("test")[0]
    ep = read_episode(path, images=False, frame_stride=stage.frame_stride(cfg))
    subset = stage._subset(cfg, ep, path.stem)
    steps = ep.n_frames - 1
    moved = np.linalg.norm(ep.positions[steps, subset] - ep.positions[0, subset], axis=-1).mean()
    copy = m["methods"]["copy_last"]["test"]["particle_error"]
    assert copy["last"] == pytest.approx(moved, rel=1e-5) and copy["skipped_steps"] == 0
    assert m["methods"]["learned"]["test"]["particle_error"]["mean"] > 0
    assert "## Per-particle error (with correspondence)" in (out / "report.md").read_text()
