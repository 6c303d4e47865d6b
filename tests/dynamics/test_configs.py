"""The dynamics configs compose and reach the objects they are meant to change."""

from __future__ import annotations

import re

import pytest

from intphys.dynamics import stage
from intphys.shared.config import delta_m

from intphys.shared.config import dynamics_epochs

from .conftest import small_simulator


def assert_neutral_until_set(make_cfg, base, without, path: str, setting: str) -> None:
    """Deleting ``dynamics.<path>`` from ``without`` keeps its model key equal to ``base``'s,
    and ``dynamics.<path>=<setting>`` changes it."""
    from omegaconf import open_dict

    *parents, leaf = path.split(".")
    node = without.dynamics
    for part in parents:
        node = node[part]
    with open_dict(without):
        del node[leaf]
    assert stage.dynamics_key(base, "p") == stage.dynamics_key(without, "p"), path
    assert stage.dynamics_key(make_cfg([f"dynamics.{path}={setting}"]), "p") != stage.dynamics_key(base, "p"), path


def test_paper_scale_carries_the_supplement_numbers(make_cfg):
    cfg = make_cfg(["scale=paper"])
    d = cfg.dynamics
    assert d.optimizer.lr == 1e-4 and d.scheduler.factor == 0.2 and d.scheduler.patience == 3
    assert d.data.batch_size == 4 and d.epochs is None     # each scene's own (supplement 2.3)
    assert d.network.hidden == 150 and d.network.encoder_layers == 3
    assert d.loss.spacing_weight == 10.0 and "spacing" not in d.loss   # one key per switch
    for scene, delta, epochs in (("fluid_pour", 0.2, 20), ("fluid_cube_shake", 0.15, 30),
                                 ("granular_push", 0.15, 40)):
        c = make_cfg(["scale=paper", f"scenario={scene}"])
        assert c.scenario.delta == delta and stage.radius_m(c) == pytest.approx(delta * c.scenario.unit_m)
        assert dynamics_epochs(c.dynamics, c.scenario) == epochs


def test_ablations_change_the_loss_and_the_radius(make_cfg):
    base = make_cfg([])
    sim = small_simulator()
    assert stage.build_module(base, sim, 0.01).weights.spacing_weight == 10.0
    assert stage.build_module(make_cfg(["ablation=no_spacing"]), sim, 0.01).weights.spacing_weight == 0.0
    assert stage.build_module(make_cfg(["ablation=emd"]), sim, 0.01).weights.emd_weight == 1.0
    # The ablations scale whatever delta the scale uses (tiny doubles the paper's).
    own = stage.radius_m(base)
    assert own == pytest.approx(base.dynamics.graph.scale_delta_factor * delta_m(base.scenario))
    assert stage.radius_m(make_cfg(["ablation=delta_small"])) == pytest.approx(0.5 * own)
    assert stage.radius_m(make_cfg(["ablation=delta_large"])) == pytest.approx(1.5 * own)
    # An ablation changes the dynamics key, never the data.
    assert stage.dynamics_key(make_cfg(["ablation=no_spacing"]), "p") != stage.dynamics_key(base, "p")


def test_gt_particle_baseline_switches_the_data(make_cfg):
    cfg = make_cfg(["baseline=gt_particles"])
    d = cfg.dynamics
    assert d.data.source == "particles" and d.module.observed_history and not d.data.burn_in
    module = stage.build_module(cfg, small_simulator(), 0.01)
    assert module.hparams.observed_history and module.hparams.input_noise_m == pytest.approx(0.001)
    w = module.weights
    assert w.position_weight == 1.0 and w.spacing_weight == 0.0


def test_observed_history_needs_particles(make_cfg):
    from intphys.shared.config import ConfigError

    cfg = make_cfg(["dynamics.module.observed_history=true"])
    with pytest.raises(ConfigError, match="source=particles"):
        stage.build_datamodule(cfg, None, None)


def test_late_keys_are_hashed_only_when_set_and_checkpoint_metric_needs_particles(make_cfg):
    from omegaconf import open_dict

    from intphys.shared.config import ConfigError, validate_dynamics

    base = make_cfg([])
    without = make_cfg([])
    with open_dict(without):
        del without.dynamics["checkpoint_metric"]
    # The keys added later keep the models cached before them valid at their neutral values ...
    assert stage.dynamics_key(base, "p") == stage.dynamics_key(without, "p")
    with open_dict(without):
        del without.dynamics["max_steps"]
    assert stage.dynamics_key(base, "p") == stage.dynamics_key(without, "p")
    assert stage.dynamics_key(make_cfg(["dynamics.max_steps=500"]), "p") != stage.dynamics_key(base, "p")
    with open_dict(without):
        del without.dynamics["shape_pose"]
    assert stage.dynamics_key(base, "p") == stage.dynamics_key(without, "p")
    assert stage.dynamics_key(make_cfg(["dynamics.shape_pose=next"]), "p") != stage.dynamics_key(base, "p")
    with open_dict(without):     # a nested one
        del without.dynamics.network["global_context"]
    assert stage.dynamics_key(base, "p") == stage.dynamics_key(without, "p")
    assert "global_context" in base.dynamics.network           # popped from a copy, not from the config
    assert (stage.dynamics_key(make_cfg(["dynamics.network.global_context=true"]), "p")
            != stage.dynamics_key(base, "p"))
    # (FluidPour, the default scene, sets bounds_gradient: its neutral value is none.)
    clamped, straight = make_cfg(["dynamics.bounds_gradient=none"]), make_cfg([])
    assert straight.dynamics.bounds_gradient == "straight_through"
    unset = make_cfg(["dynamics.bounds_gradient=none"])
    with open_dict(unset):
        del unset.dynamics["bounds_gradient"]
    assert stage.dynamics_key(clamped, "p") == stage.dynamics_key(unset, "p")
    assert stage.dynamics_key(straight, "p") != stage.dynamics_key(clamped, "p")
    for path, setting in (("network.zero_init_output", "true"), ("acceleration_unit", "data")):
        assert_neutral_until_set(make_cfg, base, without, path, setting)
    with open_dict(without):
        del without.dynamics.data["observed_windows"]
    assert stage.dynamics_key(base, "p") == stage.dynamics_key(without, "p")
    mixed = make_cfg(["scenario=granular_push", "baseline=gt_particles", "dynamics.data.observed_windows=true"])
    assert stage.dynamics_key(mixed, "p") != stage.dynamics_key(
        make_cfg(["scenario=granular_push", "baseline=gt_particles"]), "p")
    for path, setting in (("data.rotate_z", "true"), ("integrator", "first_order"),
                          ("network.coarse_steps", "2"), ("graph.coarse_cell_scale", "3.0"),
                          ("data.train_episodes", "10")):
        assert_neutral_until_set(make_cfg, base, without, path, setting)
    with open_dict(without):
        del without.dynamics.loss["thin_targets"]
    assert stage.dynamics_key(base, "p") == stage.dynamics_key(without, "p")
    thinned = make_cfg(["dynamics.loss.thin_targets=random"])
    assert stage.dynamics_key(thinned, "p") != stage.dynamics_key(base, "p")
    assert stage.build_module(thinned, small_simulator(), 0.01).hparams.thin_targets == "random"
    assert stage.build_module(base, small_simulator(), 0.01).hparams.thin_targets is None
    with pytest.raises(ConfigError, match=re.escape("dynamics.loss.thin_targets='every'; allowed: None | random | fps")):
        validate_dynamics(make_cfg(["dynamics.loss.thin_targets=every"]).dynamics)
    # FluidPour sets its own reach (scenario.shape_radius_scale): at the neutral 1.0 the key
    # drops out, and FluidPour's 5 is another model.
    neutral, without_reach = (make_cfg(["dynamics.graph.shape_radius_scale=1.0"]) for _ in range(2))
    with open_dict(without_reach):
        del without_reach.dynamics.graph["shape_radius_scale"]
    assert stage.dynamics_key(neutral, "p") == stage.dynamics_key(without_reach, "p")
    assert base.dynamics.graph.shape_radius_scale == 5
    assert stage.dynamics_key(base, "p") != stage.dynamics_key(neutral, "p")
    assert make_cfg(["scenario=granular_push"]).dynamics.graph.shape_radius_scale == 1.0
    with pytest.raises(ConfigError, match=re.escape("dynamics.graph.shape_radius_scale=0")):
        validate_dynamics(make_cfg(["dynamics.graph.shape_radius_scale=0"]).dynamics)
    # The thread count changes the speed, not the model.
    assert stage.dynamics_key(make_cfg(["dynamics.num_threads=1"]), "p") == stage.dynamics_key(base, "p")
    # ... and any other value is another model.
    gt = make_cfg(["baseline=gt_particles"])
    other = make_cfg(["baseline=gt_particles", "dynamics.checkpoint_metric=val/loss"])
    assert stage.dynamics_key(gt, "p") != stage.dynamics_key(other, "p")
    validate_dynamics(gt.dynamics)
    with pytest.raises(ConfigError, match="dynamics.checkpoint_metric=val/late_chamfer.*allowed with "
                                          "dynamics.data.source=inferred: val/loss"):
        validate_dynamics(make_cfg(["dynamics.checkpoint_metric=val/late_chamfer"]).dynamics)
    with pytest.raises(ConfigError, match=re.escape("dynamics.checkpoint_metric='val/psnr'; "
                                                    "allowed: val/loss | val/late_chamfer")):
        validate_dynamics(make_cfg(["dynamics.checkpoint_metric=val/psnr"]).dynamics)


def test_only_granular_push_trains_its_particle_baseline_on_burn_in_windows(make_cfg):
    """scenario.gt_particles sets the baseline's windows per scene; a scene without it keeps
    observed-history windows of 2 steps, and a command-line value still wins."""
    push = make_cfg(["scenario=granular_push", "baseline=gt_particles"]).dynamics.data
    pour = make_cfg(["scenario=fluid_pour", "baseline=gt_particles"]).dynamics.data
    assert (push.burn_in, push.horizon) == (True, 3)
    assert (pour.burn_in, pour.horizon) == (False, 2)
    forced = make_cfg(["scenario=granular_push", "baseline=gt_particles", "dynamics.data.burn_in=false"])
    assert forced.dynamics.data.burn_in is False


def test_fluid_pour_passes_the_loss_through_the_bounds_clamp_and_only_its_learned_models_do(make_cfg):
    """scenario.bounds_gradient: FluidPour's models from inferred clouds train with the
    straight-through clamp; its particle baselines and the other scenes keep none; the
    dataset key does not see the entry."""
    from intphys.shared.dataset import generation_key

    def mode(*o):
        return make_cfg(list(o)).dynamics.bounds_gradient
    assert mode("scenario=fluid_pour") == "straight_through"
    assert mode("scenario=fluid_pour", "baseline=gns_inferred") == "straight_through"
    assert mode("scenario=fluid_pour", "baseline=gt_particles") == "none"
    assert mode("scenario=fluid_pour", "baseline=gns") == "none"
    assert mode("scenario=granular_push") == mode("scenario=fluid_cube_shake") == "none"
    assert mode("scenario=fluid_pour", "dynamics.bounds_gradient=none") == "none"
    assert generation_key(make_cfg(["scenario=fluid_pour", "scenario.bounds_gradient=none"])) == \
        generation_key(make_cfg(["scenario=fluid_pour"]))


def test_fluid_pour_clips_the_gradient_of_its_learned_models_only(make_cfg):
    """scenario.gradient_clip_val: FluidPour's models from inferred clouds (ours and
    gns_inferred) clip the gradient's norm at 20; its particle baselines, NeRF-dy (whose
    trainer does not clip) and the other scenes keep null; the dataset key does not see it."""
    from intphys.shared.dataset import generation_key

    def clip(*o):
        return make_cfg(list(o)).dynamics.gradient_clip_val
    assert clip("scenario=fluid_pour") == clip("scenario=fluid_pour", "baseline=gns_inferred") == 20.0
    for baseline in ("gt_particles", "gns", "nerf_dy"):
        assert clip("scenario=fluid_pour", f"baseline={baseline}") is None
    assert clip("scenario=granular_push") is None and clip("scenario=fluid_cube_shake") is None
    assert clip("scenario=fluid_pour", "dynamics.gradient_clip_val=null") is None
    assert generation_key(make_cfg(["scenario=fluid_pour", "scenario.gradient_clip_val=null"])) == \
        generation_key(make_cfg(["scenario=fluid_pour"]))


@pytest.mark.parametrize("key, other", [("min_neighbours", 3), ("see_through_glass", "true"),
                                        ("carve_known_solids", "true")])
def test_read_out_keys_added_later_keep_the_clouds_cached_before_them(make_cfg, key, other):
    """At its old behaviour a later read-out key enters no points key; any other value does."""
    from omegaconf import open_dict

    from intphys.shared.paths import READOUT_KEYS_HASHED_ONLY_WHEN_SET, points_key

    base, without = make_cfg([f"perception.readout.{key}={READOUT_KEYS_HASHED_ONLY_WHEN_SET[key]}"]), make_cfg([])
    with open_dict(without):
        del without.perception.readout[key]
    assert points_key(base) == points_key(without)
    assert points_key(make_cfg([f"perception.readout.{key}={other}"])) != points_key(base)


def test_only_granular_push_gives_its_oracle_the_cell_level(make_cfg):
    """GranularPush's ground-truth-particle baseline: the context latent and 2 steps on
    cells of 2 delta (scenario.gt_particles); every other scene and method: no cell level."""
    oracle = make_cfg(["scenario=granular_push", "baseline=gt_particles"])
    assert oracle.dynamics.network.coarse_steps == 2 and oracle.dynamics.graph.coarse_cell_scale == 2.0
    assert oracle.dynamics.network.global_context is True
    for overrides in (["scenario=granular_push"], ["scenario=fluid_pour", "baseline=gt_particles"],
                      ["scenario=fluid_cube_shake", "baseline=gt_particles"]):
        cfg = make_cfg(overrides)
        assert cfg.dynamics.network.coarse_steps == 0, overrides
