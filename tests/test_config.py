"""Config validation: bad values fail at start-up naming the key and what is allowed."""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import compose_cfg
from hydra.errors import MissingConfigException
from omegaconf import open_dict

from intphys.cli import validate_all
from intphys.shared.config import ConfigError, d_min_m, delta_m, grid_extent_m, validate

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("scenario", ["fluid_pour", "fluid_cube_shake", "granular_push"])
@pytest.mark.parametrize("scale", ["tiny", "small", "paper"])
def test_every_shipped_config_validates(scenario, scale):
    validate(compose_cfg([f"scenario={scenario}", f"scale={scale}"]))


def test_unknown_scenario_names_the_available_options():
    with pytest.raises(MissingConfigException) as e:
        compose_cfg(["scenario=lava_lamp"])
    assert "scenario" in str(e.value) and "fluid_pour" in str(e.value)


@pytest.mark.parametrize("key,value,expect", [
    ("stage", "train", "stage='train'"),
    ("device", "tpu", "device='tpu'"),
    ("scale.trajectories_per_setting", -1, "scale.trajectories_per_setting=-1"),
    ("scale.views", 0, "scale.views=0"),
    ("scale.resolution", 0, "scale.resolution=0"),
    ("scale.frames", 2, "scale.frames=2"),
    ("scale.particle_count_factor", 2.0, "scale.particle_count_factor=2.0"),
    ("generate.engine", "flex", "generate.engine='flex'"),
    ("scenario.fps_ratio", 0.0, "scenario.fps_ratio=0.0"),
    ("scenario.settings.env1.water", -5, "scenario.settings.env1.water=-5"),
    ("scenario.render.opacity.source_container", 1.5, "scenario.render.opacity.source_container=1.5"),
    ("scenario.render.opacity.lid", 0.5, "scenario.render.opacity.lid=0.5"),
    ("eval.splits", ["test", "holdout"], "eval.splits=['test', 'holdout']"),
    ("eval.stiff_cases", ["long_horizon", "earthquake"], "eval.stiff_cases=['long_horizon', 'earthquake']"),
    ("eval.horizon", 0, "eval.horizon=0"),
    ("eval.emd_points", -1, "eval.emd_points=-1"),
    ("eval.bf16_rollouts", "yes", "eval.bf16_rollouts='yes'"),
    ("eval.tie_tolerance", 1.5, "eval.tie_tolerance=1.5"),
    ("dynamics.network.hidden", 0, "dynamics.network.hidden=0"),
    ("dynamics.data.source", "lidar", "dynamics.data.source='lidar'"),
    ("dynamics.data.burn_in", "sometimes", "dynamics.data.burn_in='sometimes'"),
    ("dynamics.module.input_noise_m", -0.001, "dynamics.module.input_noise_m=-0.001"),
    ("dynamics.loss.d_min_factor", 0.0, "dynamics.loss.d_min_factor=0.0"),
    ("scale.fps_ratio_factor", 0.0, "scale.fps_ratio_factor=0.0"),
    ("scenario.fps_ratio_factor", 4.0, "scenario.fps_ratio_factor=4.0"),
    ("scenario.trajectories_per_setting", 10, "scenario.trajectories_per_setting=10"),
    ("scenario.trajectories_per_setting", {"small": 0}, "scenario.trajectories_per_setting.small=0"),
    ("scenario.gt_particles", {"max_steps": {"small": 0}}, "scenario.gt_particles.max_steps.small=0"),
    ("scenario.gt_particles", {"max_steps": {"paper": 100}},
     "scenario.gt_particles.max_steps={'paper': 100}; allowed: a mapping from small"),
    ("dynamics.frame_stride", 0, "dynamics.frame_stride=0"),
    ("dynamics.graph.max_neighbours", 0, "dynamics.graph.max_neighbours=0"),
    ("dynamics.graph.delta_scale", -1.0, "dynamics.graph.delta_scale=-1.0"),
    ("dynamics.loss.emd_weight", -1.0, "dynamics.loss.emd_weight=-1.0"),
    ("dynamics.loss.spacing_weight", -1.0, "dynamics.loss.spacing_weight=-1.0"),
    ("dynamics.data.start_stride", 0, "dynamics.data.start_stride=0"),
    ("dynamics.optimizer.lr", 0.0, "dynamics.optimizer.lr=0.0"),
    ("dynamics.max_time_s", -5, "dynamics.max_time_s=-5"),
    ("dynamics.max_steps", 0, "dynamics.max_steps=0"),
    ("dynamics.checkpoint_metric", "val/psnr", "dynamics.checkpoint_metric='val/psnr'"),
    ("dynamics.shape_pose", "previous", "dynamics.shape_pose='previous'"),
    ("dynamics.bounds_gradient", "soft", "dynamics.bounds_gradient='soft'"),
    ("dynamics.acceleration_unit", "metric", "dynamics.acceleration_unit='metric'"),
    ("dynamics.data.rotate_z", "yes", "dynamics.data.rotate_z='yes'"),
    ("dynamics.data.train_episodes", 0, "dynamics.data.train_episodes=0"),
    ("dynamics.integrator", "euler", "dynamics.integrator='euler'"),
    ("dynamics.network.global_context", "yes", "dynamics.network.global_context='yes'"),
    ("dynamics.network.zero_init_output", 1, "dynamics.network.zero_init_output=1"),
    ("dynamics.network.coarse_steps", -1, "dynamics.network.coarse_steps=-1"),
    ("dynamics.graph.coarse_cell_scale", 0, "dynamics.graph.coarse_cell_scale=0"),
    ("perception.encoder.backbone", "vgg16", "perception.encoder.backbone='vgg16'"),
    ("perception.field.width", 0, "perception.field.width=0"),
    ("perception.field.combine_layer", 99, "perception.field.combine_layer=99"),
    ("perception.renderer.n_samples", 0, "perception.renderer.n_samples=0"),
    ("perception.module.hull", "maybe", "perception.module.hull='maybe'"),
    ("perception.optimizer.lr", -1e-4, "perception.optimizer.lr=-0.0001"),
    ("perception.data.n_source", 99, "perception.data.n_source=99"),
    ("perception.data.fg_fraction", 1.5, "perception.data.fg_fraction=1.5"),
    ("perception.train.max_epochs", 0, "perception.train.max_epochs=0"),
    ("perception.readout.threshold", 1.0, "perception.readout.threshold=1.0"),
    ("perception.readout.min_views", 0, "perception.readout.min_views=0"),
    ("perception.readout.see_through_glass", "yes", "perception.readout.see_through_glass='yes'"),
    ("dynamics.data.horizon", 1000, "dynamics.data.horizon=1000"),
    ("dynamics.module._target_", "intphys.dynamics.module.NoModule", "dynamics.module._target_='intphys.dynamics.module.NoModule'"),
    ("perception.data._target_", "nowhere.DataModule", "perception.data._target_='nowhere.DataModule'"),
    ("scenario.scene._target_", "intphys.generate.scenes.Nope", "scenario.scene._target_='intphys.generate.scenes.Nope'"),
    ("scenario.settings.env1.water", 0, "scenario.settings.env1.water=0"),
    # every group, down to the keys a stage reads late
    ("eval.fast_actions_settings", ["nope"], "eval.fast_actions_settings=['nope']"),
    ("generate.strict", "maybe", "generate.strict='maybe'"),
    ("generate.workers", "many", "generate.workers='many'"),
    ("generate.workers", 0, "generate.workers=0"),
    ("generate.workers", 1.5, "generate.workers=1.5"),
    ("scale.gt_max_particles", -5, "scale.gt_max_particles=-5"),
    ("dynamics.module.figure_steps", -1, "dynamics.module.figure_steps=-1"),
    ("dynamics.module.observed_history", True, "dynamics.module.observed_history=true needs"),
    ("dynamics.data.observed_windows", True, "dynamics.data.observed_windows=true needs dynamics.data.burn_in=true"),
    ("dynamics.data.observed_windows", "yes", "dynamics.data.observed_windows='yes'"),
    ("dynamics.optimizer._target_", "torch.optim.Nope", "dynamics.optimizer._target_='torch.optim.Nope'"),
    ("dynamics.scheduler", {"_target_": "nope.Nope", "_partial_": True}, "dynamics.scheduler._target_='nope.Nope'"),
    ("perception.field.density_bias", "abc", "perception.field.density_bias='abc'"),
    ("perception.scheduler.mode", "sideways", "perception.scheduler.mode='sideways'"),
    ("perception.scheduler.factor", 2.0, "perception.scheduler.factor=2.0"),
    ("perception.encoder.weights", "/nonexistent/resnet34.pth", "perception.encoder.weights='/nonexistent"),
    ("trainer.precision", "banana", "trainer.precision='banana'"),
    ("trainer.devices", 0, "trainer.devices=0"),
    ("trainer.accelerator", "abacus", "trainer.accelerator='abacus'"),
    ("trainer._target_", "lightning.Nope", "trainer._target_='lightning.Nope'"),
    ("trainer.max_epochs", 2, "trainer.max_epochs=2 is set by each stage"),
    ("trainer.max_steps", 5, "dynamics.max_steps (dynamics)"),
    ("trainer.logger", False, "the logger group"),
    ("logger._target_", "lightning.pytorch.loggers.NoLogger", "logger._target_='lightning.pytorch.loggers.NoLogger'"),
    ("callbacks.extra", {"monitor": "val/loss"}, "callbacks.extra="),
    ("callbacks.checkpoint._target_", "lightning.pytorch.callbacks.Nope", "callbacks.checkpoint._target_="),
])
def test_bad_value_names_key_and_allowed(key, value, expect):
    cfg = compose_cfg()
    with open_dict(cfg):
        node, leaf = cfg, key.split(".")
        for part in leaf[:-1]:
            node = node[part]
        node[leaf[-1]] = value
    with pytest.raises(ConfigError) as e:
        validate_all(cfg)
    assert expect in str(e.value) and "allowed" in str(e.value)


def test_a_callback_set_to_null_is_left_out(tmp_path):
    from intphys.shared.training import make_callbacks

    cfg = compose_cfg(["callbacks.lr_monitor=null"])
    validate_all(cfg)
    names = [type(c).__name__ for c in make_callbacks(cfg, tmp_path, "val/loss", with_logger=True)]
    assert "LearningRateMonitor" not in names and "ModelCheckpoint" in names


def test_cli_rejects_bad_stage_at_start_up(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "run.py"), "stage=train", f"hydra.run.dir={tmp_path}"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    assert "stage='train'" in r.stderr and "generate | perception" in r.stderr


def test_cli_rejects_bad_perception_and_dynamics_keys_before_any_stage(tmp_path):
    # Neither key is read before its stage; both fail at start-up, before generation.
    for bad, expect in (("perception.data.n_source=40", "perception.data.n_source=40"),
                        ("dynamics.network.hidden=0", "dynamics.network.hidden=0"),
                        ("scenario.quantities=[poured_volume]", "scenario.quantities=['poured_volume']")):
        r = subprocess.run([sys.executable, str(ROOT / "run.py"), bad, f"hydra.run.dir={tmp_path}",
                            f"paths.cache_dir={tmp_path}/cache"], capture_output=True, text=True, cwd=tmp_path,
                           timeout=120)
        assert r.returncode == 2, r.stderr[-500:]
        assert expect in r.stderr and "allowed" in r.stderr and not (tmp_path / "cache").exists()


def test_lengths_use_the_scene_unit():
    pour = compose_cfg(["scenario=fluid_pour"]).scenario
    push = compose_cfg(["scenario=granular_push"]).scenario
    assert delta_m(pour) == pytest.approx(0.2 * pour.unit_m)
    assert d_min_m(push) == pytest.approx(0.08 * push.unit_m)
    assert grid_extent_m(pour) == pytest.approx(0.55)          # paper: 55 cm
    assert grid_extent_m(push) == pytest.approx(6 * push.unit_m)


def test_scales_keep_the_extrapolate_setting_largest():
    from intphys.generate.scenes import make_scene

    for scenario in ("fluid_pour", "fluid_cube_shake", "granular_push"):
        cfg = compose_cfg([f"scenario={scenario}", "scale=small"])
        scene = make_scene(cfg.scenario)
        counts = {s: scene.build_setting(cfg.scale, s).particles.n for s in cfg.scenario.settings}
        assert counts["extrapolate"] == max(counts.values()), (scenario, counts)


def test_epochs_come_from_the_scale_or_else_the_scene():
    from intphys.shared.config import dynamics_epochs

    small = compose_cfg(["scenario=granular_push", "scale=small"])
    assert dynamics_epochs(small.dynamics, small.scenario) == 200
    paper = compose_cfg(["scenario=granular_push", "scale=paper"])
    assert dynamics_epochs(paper.dynamics, paper.scenario) == 40
    with open_dict(paper):
        del paper.scenario.dynamics_epochs
    with pytest.raises(ConfigError, match="scenario.dynamics_epochs"):
        validate(paper)
    with pytest.raises(ConfigError, match="dynamics.epochs=0"):
        validate(compose_cfg(["dynamics.epochs=0"]))


@pytest.mark.parametrize("experiment", sorted(p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml")))
def test_every_experiment_composes_and_each_swept_value_validates(experiment):
    """The experiment file composes, and every job of its sweep is a valid config."""
    from omegaconf import OmegaConf

    validate(compose_cfg([f"experiment={experiment}"]))
    params = OmegaConf.load(ROOT / "conf" / "experiment" / f"{experiment}.yaml").hydra.sweeper.params
    assert params, f"{experiment}: no swept parameters"
    for key, values in params.items():
        for value in str(values).split(","):
            validate(compose_cfg([f"experiment={experiment}", f"{key}={value.strip()}"]))


def test_fps_ratio_factor_per_scene():
    from intphys.shared.config import fps_ratio

    shake, push = compose_cfg(["scenario=fluid_cube_shake", "scale=small"]), compose_cfg(["scenario=granular_push", "scale=small"])
    pour = compose_cfg(["scenario=fluid_pour", "scale=small"])
    assert fps_ratio(shake.scenario, shake.scale) == pytest.approx(0.4)      # 10 % x the scene's own 4
    assert fps_ratio(push.scenario, push.scale) == pytest.approx(0.4)        # 10 % x 4
    assert fps_ratio(pour.scenario, pour.scale) == pytest.approx(0.4)        # 5 % x the scale's 8
    paper = compose_cfg(["scenario=granular_push", "scale=paper"])
    assert fps_ratio(paper.scenario, paper.scale) == pytest.approx(0.1)      # no entry for paper: the scale's 1
    with open_dict(shake):
        del shake.scenario.fps_ratio_factor["small"]
    assert fps_ratio(shake.scenario, shake.scale) == pytest.approx(0.8)      # the scale's factor
    with open_dict(shake):
        shake.scenario.fps_ratio_factor["small"] = 0.0
    with pytest.raises(ConfigError, match="scenario.fps_ratio_factor.small=0.0"):
        validate(shake)


def test_a_scene_may_give_a_baseline_its_own_step_budget():
    """``scenario.<baseline>.max_steps.small`` replaces the small scale's budget for that
    baseline only (the cosine schedule follows it); a command-line value still wins, and
    the scales that train for epochs ignore it."""
    own = "+scenario.gt_particles.max_steps={small: 1234}"
    oracle = compose_cfg(["scale=small", "scenario=fluid_pour", "baseline=gt_particles", own])
    assert oracle.dynamics.max_steps == 1234 and oracle.dynamics.scheduler.T_max == 1234
    assert compose_cfg(["scale=small", "scenario=fluid_pour", own]).dynamics.max_steps == 840
    assert compose_cfg(["scale=small", "scenario=fluid_pour", "baseline=gt_particles"]).dynamics.max_steps == 840
    typed = compose_cfg(["scale=small", "scenario=fluid_pour", "baseline=gt_particles", own, "dynamics.max_steps=50"])
    assert typed.dynamics.max_steps == 50
    assert compose_cfg(["scale=tiny", "scenario=fluid_pour", "baseline=gt_particles", own]).dynamics.max_steps is None
    # the one scene that uses it: GranularPush's oracle trains four times the steps
    assert compose_cfg(["scale=small", "scenario=granular_push", "baseline=gt_particles"]).dynamics.max_steps == 3360
    assert compose_cfg(["scale=small", "scenario=granular_push"]).dynamics.max_steps == 840


def test_a_scene_may_settle_longer_than_the_default(make_cfg):
    from intphys.shared.config import settle_frames

    assert settle_frames(make_cfg(["scenario=granular_push"])) == 20
    assert settle_frames(make_cfg(["scenario=fluid_pour", "generate.settle_frames=7"])) == 7
    with pytest.raises(ConfigError, match="scenario.settle_frames=-1"):
        validate(make_cfg(["scenario=granular_push", "scenario.settle_frames=-1"]))


def test_fast_actions_settings_default_to_the_scenes_last_interpolate_setting():
    from intphys.shared.config import fast_actions_settings

    assert fast_actions_settings(compose_cfg(["scenario=granular_push"])) == ["env4"]
    assert fast_actions_settings(compose_cfg(["eval.fast_actions_settings=[env1,env2]"])) == ["env1", "env2"]



@pytest.mark.parametrize("experiment", [None, "paper_table", "ablations", "delta_ablation", "spacing_ablation",
                                        "tradeoff"])
def test_two_runs_started_in_the_same_second_write_to_different_folders(experiment):
    # A folder per second let two runs launched together (a shell loop, a queue) share
    # one: the second's .hydra and eval/ landed in the first's.
    import re
    from datetime import datetime

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from intphys.shared.compose import CONF_DIR

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"experiment={experiment}"] if experiment else [],
                      return_hydra_config=True)
    first = datetime(2026, 12, 20, 4, 36, 23, 1000)
    second = first.replace(microsecond=2000)
    for group in ("run", "sweep"):
        raw = OmegaConf.to_container(cfg.hydra[group], resolve=False)["dir"]
        pattern = re.search(r"\$\{now:([^}]*)\}", raw).group(1)
        assert first.strftime(pattern) != second.strftime(pattern), f"hydra.{group}.dir={raw}"


def test_a_first_order_integrator_refuses_the_gravity_prior():
    cfg = compose_cfg(["dynamics.integrator=first_order", "dynamics.gravity_prior=true"])
    with pytest.raises(ConfigError, match="dynamics.gravity_prior=True.*false with dynamics.integrator=first_order"):
        validate(cfg)
    validate(compose_cfg(["dynamics.integrator=first_order"]))
