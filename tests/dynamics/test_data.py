"""PointCloudDataModule: windows, packing, the particle switch, NaN reports, statistics."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import open_dict

from intphys.dynamics import stage
from intphys.dynamics.physics import ParticleSimulator
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import CorruptEpisodeError
from intphys.shared.points_io import read_point_clouds, write_point_clouds


def datamodule(cfg, points, **over):
    index = DatasetIndex.from_config(cfg)
    dm = stage.build_datamodule(cfg, index, points)
    for k, v in over.items():
        setattr(dm, k, v)
    dm.setup("fit")
    return index, dm


def test_windows_are_packed_and_complete(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_cube_shake"], T=12)
    _, dm = datamodule(cfg, points)
    batch = next(iter(dm.train_dataloader()))
    n_s, H, B = cfg.dynamics.n_history, cfg.dynamics.data.horizon, cfg.dynamics.data.batch_size
    assert batch["n_samples"] == B and len(batch["origins"]) == B
    assert batch["pos"].shape[1] == 3 and batch["batch"].shape == batch["kind"].shape == batch["pos"].shape[:1]
    assert (torch.diff(batch["batch"]) >= 0).all() and set(batch["batch"].tolist()) == set(range(B))
    assert set(batch["kind"].tolist()) <= {0, 1}          # fluid, rigid: shape classes are dropped
    assert batch["shape_seq"].shape[0] == n_s + H and batch["shape_seq"].shape[1] == len(batch["shape_batch"])
    assert len(batch["targets"]) == H and not batch["correspondence"] and batch["hist"] is None
    assert "episode train_" in batch["origins"][0] and "frames" in batch["origins"][0]
    # Windows end where the episode does.
    ds = dm.train_dataloader().dataset
    assert len(ds) == 4 * (12 - H)


def test_particle_source_has_correspondence_and_history(toy_dataset):
    # Windows from the observed history at any frame (GranularPush's baseline trains on
    # burn-in windows by default: every one starts at frame 0, at rest).
    cfg, _ = toy_dataset(["scenario=granular_push", "baseline=gt_particles", "dynamics.data.burn_in=false"], T=12)
    _, dm = datamodule(cfg, None)
    ds = dm.train_dataloader().dataset
    item = ds[3]                                   # t0 = 3: real history
    assert item["correspondence"] and item["hist"].shape == (len(item["pos"]), cfg.dynamics.n_history, 3)
    t1 = item["targets"][0][0]
    assert t1.shape == item["pos"].shape
    ep = dm.episodes("train")[0]
    np.testing.assert_allclose(item["hist"][:, -1].numpy(), ep.frames[3][0] - ep.frames[2][0], atol=1e-6)


def test_non_finite_cloud_is_reported_with_its_frame(toy_dataset, tmp_path):
    cfg, points = toy_dataset(["scenario=fluid_pour"], T=10)
    path = points / "train_0001.h5"
    clouds, attrs = read_point_clouds(path)
    clouds[6][0][2, 0] = np.nan
    write_point_clouds(path, clouds, attrs)
    with pytest.raises(CorruptEpisodeError, match=r"train_0001.*frame 6"):
        datamodule(cfg, points)


def test_missing_clouds_name_the_command(toy_dataset, monkeypatch):
    cfg, _ = toy_dataset(["scenario=fluid_pour"], T=8)
    import sys

    monkeypatch.setitem(sys.modules, "intphys.perception.stage", None)   # perception not built
    with pytest.raises(FileNotFoundError, match="stage=points scenario=fluid_pour scale=tiny"):
        stage.existing_points_dir(cfg)


def test_velocity_scale_ignores_static_shapes(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour"], T=12)
    index, dm = datamodule(cfg, points)
    scale = stage.normalisation_scale(index, dm, stage.radius_m(cfg))
    # The toy's first shape moves by diff(action) along x each frame; the second stands still.
    steps = np.concatenate([np.diff(e.actions[:, 0]) for e in dm.episodes("train")])
    assert scale == pytest.approx(float(np.sqrt((steps ** 2).mean())), rel=1e-4)


def test_acceleration_rms_of_particles_and_of_moving_shapes():
    from intphys.dynamics.data import EpisodeClouds, acceleration_rms

    T = 6
    t = np.arange(T, dtype=np.float64)[:, None, None]
    # Two particles: one falls with 2 mm/step^2 along z, one stays: RMS sqrt((4e-6 + 0) / 2).
    falling = np.concatenate([np.zeros((T, 1, 3)), np.zeros((T, 1, 3))], axis=1)
    falling[:, 0, 2] = -0.5 * 0.002 * t[:, 0, 0] ** 2
    shapes = np.zeros((T, 2, 3))
    shapes[:, 0, 0] = 0.5 * 0.01 * t[:, 0, 0] ** 2          # a moving shape point at 1 cm/step^2; one static
    frames = [(falling[k].astype(np.float32), np.zeros(2, np.int64)) for k in range(T)]
    with_corr = EpisodeClouds("a", frames, shapes.astype(np.float32), np.zeros((T, 1)), True)
    assert acceleration_rms([with_corr], floor=0.0) == pytest.approx(np.sqrt(0.002 ** 2 / 2), rel=1e-3)
    without = EpisodeClouds("b", frames, shapes.astype(np.float32), np.zeros((T, 1)), False)
    assert acceleration_rms([without], floor=0.0) == pytest.approx(0.01, rel=1e-3)   # the static point left out
    still = EpisodeClouds("c", frames[:2], shapes[:2].astype(np.float32), np.zeros((2, 1)), True)
    assert acceleration_rms([still], floor=0.123) == 0.123                              # too short: the floor


def test_the_acceleration_unit_is_gravity_or_the_data(toy_dataset):
    cfg, _ = toy_dataset(["scenario=granular_push", "baseline=gt_particles"], T=12)
    index, dm = datamodule(cfg, None)
    gravity = stage.acceleration_scale(cfg.scenario.frame_dt * stage.frame_stride(cfg))
    assert stage.acceleration_unit(cfg, dm) == pytest.approx(gravity)
    with open_dict(cfg):
        cfg.dynamics.acceleration_unit = "data"
        cfg.dynamics.gravity_prior = True
    from intphys.dynamics.data import acceleration_rms

    unit = stage.acceleration_unit(cfg, dm)
    assert unit == pytest.approx(acceleration_rms(dm.episodes("train"), floor=0.0)) and unit != pytest.approx(gravity)
    sim = stage.build_simulator(cfg, index, vel_scale=1.0, acc_scale=unit)
    assert sim.config["acc_scale"] == pytest.approx(unit)
    # The gravity prior is still free fall, in the new unit.
    assert float(sim.gravity[2]) * unit == pytest.approx(-gravity)


def test_empty_frames_are_skipped_with_a_warning_naming_them(toy_dataset, caplog):
    cfg, points = toy_dataset(["scenario=fluid_pour"], T=10)
    path = points / "train_0001.h5"
    clouds, attrs = read_point_clouds(path)
    for t in (0, 4):
        clouds[t] = (np.zeros((0, 3), np.float32), np.zeros(0, np.uint8))
    write_point_clouds(path, clouds, attrs)
    with caplog.at_level("WARNING"):
        _, dm = datamodule(cfg, points)
    assert any("train_0001" in r.message and "[0, 4]" in r.message for r in caplog.records)
    ds = dm.train_dataloader().dataset
    H = cfg.dynamics.data.horizon
    starts = [t0 for e, t0 in ds.items if dm.episodes("train")[e].name == "train_0001"]
    assert 0 not in starts and 4 not in starts and len(starts) == len(range(0, 10 - H)) - 2
    batch = next(iter(dm.train_dataloader()))            # empty targets still batch
    assert all(t["pos"].shape[1] == 3 for t in batch["targets"])


def test_all_empty_clouds_say_what_to_do(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour"], T=8)
    for path in points.glob("*.h5"):
        clouds, attrs = read_point_clouds(path)
        write_point_clouds(path, [(np.zeros((0, 3), np.float32), np.zeros(0, np.uint8))] * len(clouds), attrs)
    _, dm = datamodule(cfg, points)
    with pytest.raises(CorruptEpisodeError, match="train perception longer"):
        dm.train_dataloader()


def test_episodes_shorter_than_the_horizon_say_so(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour"], T=4)
    _, dm = datamodule(cfg, points)
    dm.horizon = 5
    with pytest.raises(CorruptEpisodeError, match="too short for dynamics.data.horizon=5"):
        dm.train_dataloader()


def test_burn_in_windows_start_at_frame_0_and_batch_by_start(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour", "dynamics.data.burn_in=true"], T=12)
    _, dm = datamodule(cfg, points)
    ds = dm.train_dataloader().dataset
    n_s, H = cfg.dynamics.n_history, cfg.dynamics.data.horizon
    e, t0 = ds.items[5]
    item = ds[5]
    ep = ds.episodes[e]
    np.testing.assert_array_equal(item["pos"].numpy(), ep.frames[0][0])     # the frame-0 cloud
    assert item["warmup"] == t0 and item["shape_seq"].shape[0] == n_s + t0 + H
    np.testing.assert_array_equal(item["targets"][0][0].numpy(), ep.frames[t0 + 1][0])
    seen = 0
    for batch in dm.train_dataloader():
        starts = {int(o.split("frames ")[1].split("-")[0]) for o in batch["origins"]}
        assert starts == {batch["warmup"]}                                  # one t0 per batch
        seen += batch["n_samples"]
    assert seen == len(ds)                                                  # every window once


def test_observed_windows_add_every_window_from_the_simulators_state(toy_dataset):
    over = ["scenario=granular_push", "baseline=gt_particles", "dynamics.data.burn_in=true"]
    cfg, _ = toy_dataset(over, T=12)
    _, plain = datamodule(cfg, None)
    burn_in = plain.train_dataloader().dataset
    with open_dict(cfg):
        cfg.dynamics.data.observed_windows = True
    _, dm = datamodule(cfg, None)
    ds = dm.train_dataloader().dataset
    # Each burn-in window once more from its own t0, except t0 = 0 (the same window).
    n_t0_zero = sum(1 for _, t0 in burn_in.items if t0 == 0)
    assert len(ds) == 2 * len(burn_in) - n_t0_zero
    assert sorted(zip(ds.items, ds.starts)) == sorted(
        [(it, 0) for it in burn_in.items] + [((e, t0), t0) for e, t0 in burn_in.items if t0 > 0])
    i = next(i for i, ((e, t0), s) in enumerate(zip(ds.items, ds.starts)) if s == t0 == 3)
    item, ep = ds[i], ds.episodes[ds.items[i][0]]
    assert item["warmup"] == 0
    np.testing.assert_array_equal(item["pos"].numpy(), ep.frames[3][0])          # the simulator's state at t0
    np.testing.assert_allclose(item["hist"][:, -1].numpy(), ep.frames[3][0] - ep.frames[2][0], atol=1e-6)
    np.testing.assert_array_equal(item["targets"][0][0].numpy(), ep.frames[4][0])
    seen = 0
    for batch in dm.train_dataloader():                 # one warm-up per batch, every window once
        warm = {int(o.split("frames ")[1].split("-")[0]) for o in batch["origins"]}
        assert batch["warmup"] == 0 or warm == {batch["warmup"]}
        seen += batch["n_samples"]
    assert seen == len(ds)
    # Validation keeps the rollouts the evaluation makes: from frame 0 only.
    val = dm.val_dataloader().dataset
    assert set(val.starts) == {0}


def test_observed_windows_need_burn_in_and_particles(toy_dataset):
    from intphys.dynamics.data import PointCloudDataModule, RolloutWindows

    with pytest.raises(ValueError, match="needs burn_in=True"):
        RolloutWindows([], 3, 2, burn_in=False, observed_windows=True)
    cfg, points = toy_dataset(["scenario=fluid_pour"], T=10)
    index = DatasetIndex.from_config(cfg)
    with pytest.raises(ValueError, match="observed_windows=true needs dynamics.data.burn_in=true and source=particles"):
        PointCloudDataModule(index, points, index.classes, index.materials, 3, 2, 2, 0.01, source="inferred",
                             burn_in=True, observed_windows=True)


def test_same_start_batches_reshuffle_each_epoch(toy_dataset):
    from intphys.dynamics.data import SameStartBatches

    cfg, points = toy_dataset(["scenario=fluid_pour", "dynamics.data.burn_in=true"], T=12)
    _, dm = datamodule(cfg, points)
    from torch.utils.data import SequentialSampler

    ds = dm.train_dataloader().dataset
    t0s = [t0 for _, t0 in ds.items]
    sampler = SameStartBatches(SequentialSampler(ds), 2, t0s=t0s, shuffle=True, seed=0)
    first, second = list(sampler), list(sampler)
    assert sorted(map(sorted, first)) != sorted(map(sorted, second)) or first != second   # a new order
    assert len(first) == len(second) == len(sampler)
    assert sorted(i for b in first for i in b) == list(range(len(ds)))
    # Under DDP each rank batches its own share (Lightning passes a DistributedSampler).
    from torch.utils.data import DistributedSampler

    shares = [SameStartBatches(DistributedSampler(ds, num_replicas=2, rank=r, shuffle=False), 2, t0s=t0s,
                               shuffle=True, seed=0) for r in (0, 1)]
    seen = [{i for b in share for i in b} for share in shares]
    assert not seen[0] & seen[1] and seen[0] | seen[1] == set(range(len(ds)))
    assert all(len({t0s[i] for i in b}) == 1 for share in shares for b in share)


def test_particle_subset_is_the_same_in_any_split_order():
    from intphys.dynamics.data import particle_subset

    cls = np.array([0, 1, 1, 2, 1, 1, 1, 3, 1])
    a = particle_subset(cls, ["background", "fluid", "container", "x"], ["fluid"], 3, 0, "env1_0000")
    b = particle_subset(cls, ["background", "fluid", "container", "x"], ["fluid"], 3, 0, "env1_0000")
    c = particle_subset(cls, ["background", "fluid", "container", "x"], ["fluid"], None, 0, "env1_0000")
    np.testing.assert_array_equal(a, b)
    assert len(a) == 3 and set(a) <= {1, 2, 4, 5, 6, 8} and (np.diff(a) > 0).all()
    np.testing.assert_array_equal(c, [1, 2, 4, 5, 6, 8])


def test_observed_history_is_zero_at_frame_0_and_the_true_velocity_later():
    from intphys.dynamics.data import observed_history

    frames = [np.full((2, 3), float(t * t)) for t in range(6)]             # x_t = t^2
    assert (observed_history(frames, 0, 3) == 0).all()                     # at rest before frame 0
    h = observed_history(frames, 4, 3)
    np.testing.assert_allclose(h[0, :, 0], [4 - 1, 9 - 4, 16 - 9])


def test_d_min_follows_the_spacing_of_the_training_clouds(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour"], T=8)
    _, dm = datamodule(cfg, points)
    spacing = stage.median_spacing(dm.episodes("train"))
    assert spacing and spacing > 0
    assert stage.spacing_threshold(cfg, dm) == pytest.approx(cfg.dynamics.loss.d_min_factor * spacing)
    with open_dict(cfg):
        cfg.dynamics.loss.d_min_factor = None
    from intphys.shared.config import d_min_m
    assert stage.spacing_threshold(cfg, dm) == pytest.approx(d_min_m(cfg.scenario))


def test_frame_stride_windows_step_over_frames(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour", "dynamics.frame_stride=3"], T=13)
    index, dm = datamodule(cfg, points)
    ep = dm.episodes("train")[0]
    assert ep.n_frames == 5 and len(ep.shapes) == 5                      # frames 0, 3, 6, 9, 12
    clouds, _ = read_point_clouds(points / f"{ep.name}.h5")
    np.testing.assert_array_equal(ep.frames[2][0], clouds[6][0][np.isin(clouds[6][1], [1])])
    sim = stage.build_simulator(cfg, index, vel_scale=1.0)
    assert sim.frame_stride == 3
    assert sim.config["acc_scale"] == pytest.approx(stage.acceleration_scale(3 * cfg.scenario.frame_dt))


def test_the_simulator_takes_the_bounds_gradient_from_the_config(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour", "dynamics.bounds_gradient=straight_through"])
    index, _ = datamodule(cfg, points)
    sim = stage.build_simulator(cfg, index, vel_scale=1.0)
    assert sim.bounds_gradient == "straight_through" and sim.config["bounds_gradient"] == "straight_through"
    with open_dict(cfg):
        del cfg.dynamics["bounds_gradient"]             # a config from before the key
    assert stage.build_simulator(cfg, index, vel_scale=1.0).bounds_gradient == "none"


def _rotation_about_z(a: np.ndarray, b: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """The 2x2 least-squares rotation taking the xy of a about pivot onto b's."""
    u, _, vt = np.linalg.svd((a[:, :2] - pivot).T @ (b[:, :2] - pivot))
    return (u @ vt).T


def test_turned_windows_turn_every_part_of_a_sample_by_one_angle(toy_dataset):
    over = ["scenario=granular_push", "baseline=gt_particles", "dynamics.data.burn_in=false"]
    cfg, _ = toy_dataset(over, T=12)
    _, plain = datamodule(cfg, None)
    with open_dict(cfg):
        cfg.dynamics.data.rotate_z = True
    index, dm = datamodule(cfg, None)
    stored, turned = plain.train_dataloader().dataset, dm.train_dataloader().dataset
    lo, hi = np.asarray(index.meta["bounds_m"])
    pivot = ((lo + hi) / 2)[:2]
    np.testing.assert_allclose(turned.pivot[:2], pivot)
    torch.manual_seed(0)
    angles = []
    for i in (3, 5):
        a, b = stored[i], turned[i]
        rot = _rotation_about_z(a["pos"].numpy(), b["pos"].numpy(), pivot)
        assert abs(np.linalg.det(rot) - 1) < 1e-5                    # a rotation, not a reflection
        angles.append(np.arctan2(rot[1, 0], rot[0, 0]))

        def turn(x, about=pivot, rot=rot):
            return np.concatenate([(x[..., :2] - about) @ rot.T + about, x[..., 2:]], axis=-1)
        np.testing.assert_allclose(b["pos"].numpy(), turn(a["pos"].numpy()), atol=1e-5)
        for (ta, _), (tb, _) in zip(a["targets"], b["targets"]):
            np.testing.assert_allclose(tb.numpy(), turn(ta.numpy()), atol=1e-5)
        np.testing.assert_allclose(b["shape_seq"].numpy(), turn(a["shape_seq"].numpy()), atol=1e-5)
        # Velocities turn without the pivot's shift; heights and materials stay.
        np.testing.assert_allclose(b["hist"].numpy(), turn(a["hist"].numpy(), about=0.0), atol=1e-6)
        np.testing.assert_array_equal(b["kind"].numpy(), a["kind"].numpy())
    assert abs(angles[0] - angles[1]) > 1e-3                          # each sample its own angle
    # Validation windows are the stored ones.
    val_a, val_b = plain.val_dataloader().dataset, dm.val_dataloader().dataset
    np.testing.assert_array_equal(val_a[0]["pos"].numpy(), val_b[0]["pos"].numpy())
    assert not val_b.rotate_z



def test_the_simulator_takes_its_cell_level_from_the_config(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_pour", "dynamics.network.coarse_steps=2",
                               "dynamics.graph.coarse_cell_scale=3.0"])
    index, _ = datamodule(cfg, points)
    sim = stage.build_simulator(cfg, index, vel_scale=1.0)
    assert sim.network.coarse_steps == 2
    assert sim.coarse_cell == pytest.approx(3.0 * stage.radius_m(cfg))
    assert sim.config["coarse_cell"] == pytest.approx(sim.coarse_cell)
    assert ParticleSimulator.from_config(sim.config).network.coarse_steps == 2    # a checkpoint rebuilds it


def test_stratified_subsets_take_settings_in_turn_and_nest():
    from intphys.dynamics.data import stratified_subset

    names = ["env2_0001", "env1_0003", "env1_0000", "env2_0000", "env3_0002", "env1_0001"]
    assert stratified_subset(names, 6) == ["env1_0000", "env2_0000", "env3_0002",
                                           "env1_0001", "env2_0001", "env1_0003"]
    assert stratified_subset(names, 2) == ["env1_0000", "env2_0000"]
    for n in range(1, 6):
        assert stratified_subset(names, n) == stratified_subset(names, n + 1)[:n]
    assert stratified_subset([], 3) == []


def test_train_episodes_caps_the_training_split_only(toy_dataset):
    cfg, points = toy_dataset(["scenario=fluid_cube_shake", "dynamics.data.train_episodes=2"], T=12)
    index, dm = datamodule(cfg, points)
    assert len(index.episode_names("train")) == 4
    assert [e.name for e in dm.episodes("train")] == ["train_0000", "train_0001"]
    assert len(dm.train_dataloader().dataset) == 2 * (12 - cfg.dynamics.data.horizon)
    assert len(dm.episodes("val")) == len(index.episode_names("val"))
    assert len(dm.episodes("test")) == len(index.episode_names("test"))
    for n in (0, 5):
        with pytest.raises(ValueError, match=rf"dynamics.data.train_episodes={n}; allowed: 1 \.\. 4"):
            datamodule(cfg, points, train_episodes=n)
