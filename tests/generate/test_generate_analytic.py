"""The generation pipeline end to end with the physics-free engine: layout, splits,
resume, determinism, reuse."""

import json

import numpy as np
import pytest

from intphys.generate.episodes import generate_dataset
from intphys.shared.dataset import DatasetIndex, MissingStageOutput, dataset_root
from intphys.shared.episode import CorruptEpisodeError, read_episode


@pytest.fixture
def pour_cfg(make_cfg):
    return make_cfg(["scenario=fluid_pour", "generate.engine=analytic"])


def test_dataset_layout_and_splits(pour_cfg):
    summary = generate_dataset(pour_cfg)
    ds = DatasetIndex.from_config(pour_cfg)
    assert summary["generated"] == 10 and not summary["failed"]
    names = {n for s in ("train", "val", "test", "extrapolate") for n in ds.episode_names(s)}
    assert len(names) == 10  # every episode in exactly one split
    assert all(n.startswith("extrapolate") for n in ds.episode_names("extrapolate"))
    for split in ("train", "val", "test"):
        assert not any(n.startswith("extrapolate") for n in ds.episode_names(split))
    assert ds.meta["stats"]["displacement_std"] and len(ds.meta["bounds_m"]) == 2
    ep = read_episode(ds.episode_paths("train")[0])
    T, V, R = pour_cfg.scale.frames, pour_cfg.scale.views, pour_cfg.scale.resolution
    assert ep.images.shape == (T, V, R, R, 3) and ep.masks.shape == (T, V, R, R)
    assert ep.depth.shape == (T, V, R, R) and ep.intrinsics.shape == (V, 3, 3) and ep.extrinsics.shape == (V, 4, 4)
    assert set(ep.shapes) == {"source_container", "target_container"}
    assert ep.shapes["source_container"]["points"].shape == (T, pour_cfg.scale.shape_points, 3)
    assert ep.actions.shape == (T, 4)
    # Leave out what the scene does not need: no cube class anywhere in FluidPour.
    assert "cube" not in ep.attrs["classes"] and set(np.unique(ep.class_id)) == {1}
    assert set(np.unique(ep.masks)) <= {0, 1, 2, 3}
    for k in ("scenario", "setting", "seed", "dt", "generator_version", "params", "sim"):
        assert k in ep.attrs


def test_splits_are_reproducible_and_seeded(make_cfg):
    a = make_cfg(["scenario=granular_push", "generate.engine=analytic", "scale.trajectories_per_setting=5"])
    generate_dataset(a)
    first = DatasetIndex.from_config(a).meta["splits"]
    (dataset_root(a) / "dataset.json").unlink()
    generate_dataset(a)  # all episodes reused; the splits are recomputed identically
    assert DatasetIndex.from_config(a).meta["splits"] == first
    assert len(first["train"]) + len(first["val"]) == 16 and len(first["test"]) == 4


def test_resume_keeps_finished_episodes_and_redoes_a_half_written_one(pour_cfg):
    generate_dataset(pour_cfg)
    root = dataset_root(pour_cfg)
    keep = root / "episodes" / "env1_0000.h5"
    redo = root / "episodes" / "env2_0001.h5"
    mtime = keep.stat().st_mtime_ns
    before = read_episode(redo).positions
    # An interruption mid-write leaves only a temporary file and no dataset.json.
    redo.rename(redo.with_suffix(".h5.tmp"))
    redo.with_suffix(".h5.tmp").write_bytes(b"half written")
    (root / "dataset.json").unlink()
    with pytest.raises(MissingStageOutput, match="stage=generate"):
        DatasetIndex.from_config(pour_cfg)
    summary = generate_dataset(pour_cfg)
    assert summary["generated"] == 1 and summary["skipped"] == 9
    assert keep.stat().st_mtime_ns == mtime
    np.testing.assert_array_equal(read_episode(redo).positions, before)  # same seed, same arrays


def test_corrupt_finished_episode_stops_generation_naming_the_file(pour_cfg):
    generate_dataset(pour_cfg)
    bad = dataset_root(pour_cfg) / "episodes" / "env3_0000.h5"
    bad.write_bytes(bad.read_bytes()[:1000])
    with pytest.raises(CorruptEpisodeError, match="env3_0000.h5"):
        generate_dataset(pour_cfg)


def test_cache_key_ignores_model_settings_but_not_data_settings(make_cfg):
    base = make_cfg(["generate.engine=analytic"])
    other_model = make_cfg(["generate.engine=analytic", "seed=0", "trainer.log_every_n_steps=1"])
    other_data = make_cfg(["generate.engine=analytic", "scale.frames=13"])
    readout = make_cfg(["generate.engine=analytic", "scenario.fps_ratio=0.2", "scenario.delta=0.3",
                        "scale.grid_resolution_factor=0.9"])
    assert dataset_root(base) == dataset_root(other_model) == dataset_root(readout)
    assert dataset_root(base) != dataset_root(other_data)


def test_dataset_json_is_valid_json_with_summary(pour_cfg):
    generate_dataset(pour_cfg)
    meta = json.loads((dataset_root(pour_cfg) / "dataset.json").read_text())
    assert meta["materials"] == ["fluid"] and meta["settings"]["extrapolate"]["split"] == "extrapolate"
