"""Adding a scene touches its class and its yaml only (docs/adding-a-scene.md): a toy
scene defined outside the library runs through every stage at tiny scale."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from intphys.generate.scenes import make_scene
from intphys.shared.compose import compose_config
from intphys.shared.config import ConfigError

ROOT = Path(__file__).resolve().parent.parent
TOY = ROOT / "tests" / "toy_scene"


@pytest.mark.slow
def test_a_toy_scene_runs_through_stage_all(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TOY), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "run"
    args = [sys.executable, str(ROOT / "run.py"), f"hydra.searchpath=[file://{TOY / 'conf'}]", "scenario=toy_tray",
            "scale=tiny", "generate.engine=analytic", f"paths.cache_dir={tmp_path / 'cache'}",
            f"hydra.run.dir={out}", "logger=none", "eval.stiff_cases=[long_horizon]"]
    r = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    metrics = json.loads((out / "eval" / "metrics.json").read_text())
    assert metrics["scenario"] == "toy_tray" and metrics["materials"] == ["granular"]
    for split in ("test", "extrapolate"):
        assert metrics["methods"]["learned"][split]["episodes"] >= 1
    meta = json.loads(next((tmp_path / "cache").rglob("dataset.json")).read_text())
    assert meta["settings"]["extrapolate"]["particles"] > meta["settings"]["env1"]["particles"]


def test_the_scene_class_is_named_by_the_scenario():
    cfg = compose_config(["scenario=granular_push"])
    assert type(make_scene(cfg.scenario)).__name__ == "GranularPush"
    cfg.scenario.scene._target_ = "intphys.generate.scenes.NoSuchScene"
    with pytest.raises(ConfigError, match="scenario.scene._target_='intphys.generate.scenes.NoSuchScene'"):
        make_scene(cfg.scenario)
    cfg.scenario.scene._target_ = "intphys.shared.config.ConfigError"      # a class, but no Scene
    with pytest.raises(ConfigError, match="subclass of intphys.generate.scenes.Scene"):
        make_scene(cfg.scenario)


def test_a_scene_checks_its_own_settings():
    cfg = compose_config(["scenario=fluid_pour"])
    cfg.scenario.settings.env1.water = 0
    with pytest.raises(ConfigError, match="scenario.settings.env1.water=0"):
        make_scene(cfg.scenario).validate()
    cfg = compose_config(["scenario=fluid_cube_shake"])
    cfg.scenario.settings.env2.container = [0.88]
    with pytest.raises(ConfigError, match="scenario.settings.env2.container"):
        make_scene(cfg.scenario).validate()
    cfg = compose_config(["scenario=granular_push"])
    make_scene(cfg.scenario).validate()
    cfg = compose_config(["scenario=granular_push", "+scenario.granular.floor_friction=-0.2"])
    with pytest.raises(ConfigError, match=r"scenario.granular.floor_friction=-0.2; allowed: a number >= 0"):
        make_scene(cfg.scenario).validate()


def test_the_granular_table_friction_reaches_the_engine():
    """The friction is part of the setting's solver settings: the engine builds the table
    with it, and every episode's attributes record it (sim.floor_friction). Unset, it is
    Genesis's own default, so the default dataset stays as it was."""
    cfg = compose_config(["scenario=granular_push"])
    assert make_scene(cfg.scenario).build_setting(cfg.scale, "env1").solver["floor_friction"] == 0.1
    cfg = compose_config(["scenario=granular_push", "+scenario.granular.floor_friction=0.5"])
    assert make_scene(cfg.scenario).build_setting(cfg.scale, "env1").solver["floor_friction"] == 0.5
