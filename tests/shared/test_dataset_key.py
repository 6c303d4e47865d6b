"""The generation key: what makes a new dataset, and what must not."""

from __future__ import annotations

import pytest
from omegaconf import open_dict

from intphys.shared.dataset import MODEL_ONLY_SCENARIO_KEYS, generation_key

# The small-scale datasets of 2026-12-16 (GranularPush: of 2026-12-23, 10 trajectories per
# setting). A change here regenerates every user's data (5-20 min per scene on 2 cores):
# make it on purpose, and say so in docs/data.md.
SMALL_KEYS = {"fluid_pour": "786627c55419", "fluid_cube_shake": "8ff50579ef1a", "granular_push": "84744ae107c1"}


@pytest.mark.parametrize("scenario", sorted(SMALL_KEYS))
def test_the_default_small_datasets_keep_their_keys(make_cfg, scenario):
    assert generation_key(make_cfg([f"scenario={scenario}", "scale=small"])) == SMALL_KEYS[scenario]


def test_model_only_scenario_entries_do_not_change_the_dataset(make_cfg):
    cfg = make_cfg(["scenario=granular_push"])
    key = generation_key(cfg)
    with open_dict(cfg):
        for name in MODEL_ONLY_SCENARIO_KEYS:
            cfg.scenario[name] = "changed"
    assert generation_key(cfg) == key
    with open_dict(cfg):
        cfg.scenario.settle_frames = 7               # the data does depend on this one
    assert generation_key(cfg) != key


def test_a_scenes_own_trajectory_count_is_its_scales(make_cfg):
    """``scenario.trajectories_per_setting.<scale>`` replaces the scale's count for that
    scale only, and makes the same dataset as setting the scale's count by hand."""
    own = make_cfg(["scenario=fluid_pour", "scale=small", "+scenario.trajectories_per_setting={small: 7}"])
    assert own.scale.trajectories_per_setting == 7
    assert generation_key(own) == generation_key(
        make_cfg(["scenario=fluid_pour", "scale=small", "scale.trajectories_per_setting=7"]))
    assert generation_key(own) != generation_key(make_cfg(["scenario=fluid_pour", "scale=small"]))
    tiny = make_cfg(["scenario=fluid_pour", "scale=tiny", "+scenario.trajectories_per_setting={small: 7}"])
    assert tiny.scale.trajectories_per_setting == 2
    assert generation_key(tiny) == generation_key(make_cfg(["scenario=fluid_pour", "scale=tiny"]))
