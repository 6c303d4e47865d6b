"""The real engine: all three scenes at tiny scale, determinism, and the stiff and
extreme variants (twice the action speed, twice the time step, extrapolate counts).

Genesis compiles its kernels on first use (~1 min, cached in ~/.cache), so each scene
is generated once per module and shared by the tests.
"""

import numpy as np
import pytest
from conftest import compose_cfg
from omegaconf import open_dict

from intphys.generate.engine import GenesisSetting
from intphys.generate.episodes import container_walls, generate_dataset
from intphys.generate.scenes import make_scene
from intphys.generate.stability import check_episode
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode

SCENES = ["fluid_pour", "fluid_cube_shake", "granular_push"]


def one_setting_cfg(tmp, scenario, setting="extrapolate", extra=()):
    """Tiny config with only ``setting`` (plus env1, so there is an interpolate split)."""
    cfg = compose_cfg([f"scenario={scenario}", "scale.trajectories_per_setting=1", *extra], tmp)
    with open_dict(cfg):
        keep = {k: cfg.scenario.settings[k] for k in ("env1", setting)}
        cfg.scenario.settings = keep
    return cfg


@pytest.fixture(scope="module")
def datasets(genesis_cache):
    out = {}
    for scenario in SCENES:
        cfg = compose_cfg([f"scenario={scenario}"], genesis_cache)
        out[scenario] = (cfg, generate_dataset(cfg))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENES)
def test_tiny_dataset_of_every_scene(datasets, scenario):
    cfg, summary = datasets[scenario]
    ds = DatasetIndex.from_config(cfg)
    stored = [p for s in ("train", "val", "test", "extrapolate") for p in ds.episode_paths(s)]
    assert len(stored) >= 8, summary  # at most 2 of 10 may fail the checks after retries
    sizes = {}
    for path in stored:
        ep = read_episode(path)
        assert np.isfinite(ep.positions).all()
        assert ep.attrs["sim"]["stability"]["ok"] and ep.attrs["sim"]["engine"] == "genesis"
        assert set(np.unique(ep.masks)) <= set(range(len(ds.classes)))
        assert (np.unique(ep.masks) > 0).any(), f"{path}: no object visible"
        sizes[ep.attrs["setting"]] = ep.positions.shape[1]
    present = {c for c in ds.classes[1:]}
    if scenario != "fluid_cube_shake":
        assert "cube" not in present
    if scenario == "granular_push":
        assert "fluid" not in present
    assert sizes.get("extrapolate", 0) >= max(sizes.values())
    # The free matter moves: the actuated shapes pass momentum to it.
    ep = read_episode(stored[0], images=False)
    assert np.abs(ep.positions[-1] - ep.positions[0]).max() > 0.005


@pytest.mark.slow
def test_two_workers_make_the_dataset_one_process_made(datasets, tmp_path):
    """The generate stage's worker processes (``intphys.generate.pool``, 2 here) store the
    episodes the module's single in-process generation stored, to the bit: each setting
    runs on a fresh engine, whatever ran before it in the process."""
    from intphys.generate.pool import generate_in_workers

    cfg = compose_cfg(["scenario=fluid_pour"], tmp_path)
    summary = generate_in_workers([cfg], workers=2)[0]
    assert summary["workers"] == 2
    reference = DatasetIndex.from_config(datasets["fluid_pour"][0])
    made = DatasetIndex.from_config(cfg)
    assert made.meta["splits"] == reference.meta["splits"]
    for split in ("train", "val", "test", "extrapolate"):
        for a, b in zip(reference.episode_paths(split), made.episode_paths(split), strict=True):
            ea, eb = read_episode(a), read_episode(b)
            np.testing.assert_array_equal(ea.positions, eb.positions, err_msg=a.name)
            np.testing.assert_array_equal(ea.images, eb.images, err_msg=a.name)


@pytest.mark.slow
def test_same_seed_same_arrays():
    """Two fresh builds of a setting give bit-identical episodes for the same seed, on one
    Quadrants CPU thread (the default, ``engine.DEFAULT_SIM_THREADS``).

    With more threads the SPH solver's parallel sums change order from run to run (on CI,
    at two threads, two builds were 1.6e-7 m apart after 8 frames). Re-running on an
    engine that already ran an episode differs alike (``scene.reset()`` keeps the
    previous run's SPH neighbour order). See docs/simulation.md, "Determinism"."""
    import os

    from intphys.generate.engine import DEFAULT_SIM_THREADS

    cfg = compose_cfg(["scenario=fluid_cube_shake"])
    spec = make_scene(cfg.scenario).build_setting(cfg.scale, "env3")
    runs = []
    for _ in range(2):
        engine = GenesisSetting(spec)
        ep = make_scene(cfg.scenario).sample_episode(spec, np.random.default_rng(11), 8)
        runs.append(engine.run(ep, settle_frames=2))
    threads = os.environ.get("QD_NUM_THREADS")
    assert threads == str(DEFAULT_SIM_THREADS), f"QD_NUM_THREADS={threads} set outside: unset it for this test"
    np.testing.assert_array_equal(runs[0].particles, runs[1].particles)
    np.testing.assert_array_equal(runs[0].cube_pos, runs[1].cube_pos)
    # Another seed gives another episode: the equality above is not that of a frozen scene.
    other = make_scene(cfg.scenario).sample_episode(spec, np.random.default_rng(12), 8)
    moved = GenesisSetting(spec).run(other, settle_frames=2)
    assert np.abs(moved.particles[-1] - runs[0].particles[-1]).max() > 1e-3


@pytest.mark.slow
def test_a_stored_episode_is_simulated_again_from_its_own_stream(datasets):
    """``experiments.sim_twin`` rebuilds a stored episode's setting, substeps and random
    stream: the rerun gives back the stored grains, and a pusher moved by 0.1 mm gives a
    twin that differs, by little (docs/dynamics.md, "The simulator against itself")."""
    from experiments.sim_twin import simulate_twins

    cfg, _ = datasets["granular_push"]
    path = DatasetIndex.from_config(cfg).episode_paths("train")[0]
    stored = read_episode(path, images=False).positions
    twins = simulate_twins(cfg, path, ["rerun", "pusher"], 1e-4, {})
    n = twins["rerun"].shape[1]
    np.testing.assert_allclose(twins["rerun"], stored[:, :n], atol=1e-5, err_msg=path.name)
    moved = np.abs(twins["pusher"] - stored[:, :n]).max()
    assert 0.0 < moved < 0.01, moved


@pytest.mark.slow
@pytest.mark.parametrize("variant", [["generate.speed_factor=2.0"], ["generate.substep_multiplier=0.5"]],
                         ids=["twice_action_speed", "twice_time_step"])
@pytest.mark.parametrize("scenario", SCENES)
def test_stiff_variants_pass_the_checks_or_fail_clearly(tmp_path, scenario, variant):
    cfg = one_setting_cfg(tmp_path, scenario, extra=["generate.strict=true", *variant])
    try:
        summary = generate_dataset(cfg)
    except RuntimeError as e:  # strict: still failing after the retries -> a clear error
        msg = str(e)
        assert "failed the stability checks" in msg and ("extrapolate_0000" in msg or "env1_0000" in msg)
        return
    assert not summary["failed"]
    # Whatever was stored passes an independent re-check.
    ds = DatasetIndex.from_config(cfg)
    for path in ds.episode_paths("extrapolate"):
        ep = read_episode(path, images=False)
        spec = make_scene(cfg.scenario).build_setting(cfg.scale, "extrapolate")
        r = check_episode(ep.positions[:, ep.class_id == spec.particles.class_id], spec.dt, spec.bounds,
                          spec.particles.size, container_walls(spec, ep), cfg.generate.checks, spec.particles.n)
        assert r.ok, r.reason


@pytest.mark.slow
def test_a_too_large_step_is_caught_and_retried(tmp_path):
    """4x the time step makes SPH explode silently; the checks catch it and the retry
    with more substeps stores a sound episode (or reports the failure)."""
    cfg = one_setting_cfg(tmp_path, "fluid_pour", extra=["generate.substep_multiplier=0.2"])
    summary = generate_dataset(cfg)
    assert summary["retried"], summary
    ds = DatasetIndex.from_config(cfg)
    for split in ("train", "val", "test", "extrapolate"):
        for path in ds.episode_paths(split):
            assert read_episode(path, images=False).attrs["sim"]["stability"]["ok"]
