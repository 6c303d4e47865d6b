"""Generation in worker processes: how settings are dealt out, and that the datasets are
the ones a single process makes (analytic engine here; Genesis: tests/generate/test_genesis.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import compose_cfg

from intphys.generate.episodes import generate_dataset
from intphys.generate.pool import SettingJob, deal, generate_in_workers, resolve_workers, setting_jobs
from intphys.generate.stage import datasets_of_run
from intphys.shared.dataset import DatasetIndex, dataset_root, generation_key
from intphys.shared.episode import read_episode


def test_auto_is_one_worker_per_core_but_never_more_than_the_settings():
    assert resolve_workers("auto", n_jobs=6, cores=2) == 2
    assert resolve_workers("auto", n_jobs=1, cores=8) == 1
    assert resolve_workers(4, n_jobs=3, cores=1) == 3
    assert resolve_workers(1, n_jobs=9, cores=16) == 1


def test_longest_setting_first_to_the_least_loaded_worker():
    jobs = [SettingJob(0, name, cost) for name, cost in (("a", 5), ("b", 4), ("c", 3), ("d", 3), ("e", 1))]
    shares = deal(jobs, 2)
    assert [[j.setting for j in s] for s in shares] == [["a", "d"], ["b", "c", "e"]]   # loads 8 and 8
    assert deal(jobs, 2) == shares                          # the same deal every time
    assert [[j.setting for j in s] for s in deal(jobs, 9)] == [["a"], ["b"], ["c"], ["d"], ["e"]]
    assert [[j.setting for j in s] for s in deal(jobs, 1)] == [["a", "b", "c", "d", "e"]]


def test_costs_grow_with_particles_and_the_run_adds_the_fast_action_dataset():
    cfg = compose_cfg(["scenario=fluid_pour"])
    cfgs = datasets_of_run(cfg)
    assert len(cfgs) == 2 and cfgs[1].generate.speed_factor == 2 * cfg.generate.speed_factor
    assert generation_key(cfgs[1]) != generation_key(cfg)
    jobs = setting_jobs(cfgs)
    assert [(j.dataset, j.setting) for j in jobs] == [(0, s) for s in cfg.scenario.settings] + [(1, "env4")]
    cost = {j.setting: j.cost for j in jobs if j.dataset == 0}
    assert cost["extrapolate"] > cost["env1"] > 0            # more water, more work
    no_fast = compose_cfg(["scenario=fluid_pour", "eval.stiff_cases=[long_horizon]"])
    assert len(datasets_of_run(no_fast)) == 1


def test_the_worker_count_is_not_part_of_the_dataset_key():
    assert generation_key(compose_cfg(["generate.workers=3"])) == generation_key(compose_cfg([]))


def _arrays(root):
    ds = DatasetIndex.load(root)
    out = {}
    for split in ("train", "val", "test", "extrapolate"):
        for path in ds.episode_paths(split):
            ep = read_episode(path)
            out[path.name] = (ep.positions, ep.images, ep.masks, ep.shapes["pusher"]["points"])
    return ds.meta, out


def test_two_workers_make_the_datasets_one_process_makes(tmp_path):
    """Two analytic datasets (the run's and the fast-action one) through 2 spawned workers:
    the same episodes, splits and statistics as generate_dataset in this process, each
    dataset.json in the scene's setting order."""
    serial = compose_cfg(["scenario=granular_push", "generate.engine=analytic"], tmp_path / "serial")
    parallel = compose_cfg(["scenario=granular_push", "generate.engine=analytic"], tmp_path / "parallel")
    for c in datasets_of_run(serial):
        generate_dataset(c)
    summaries = generate_in_workers(datasets_of_run(parallel), workers=2)
    assert [s["workers"] for s in summaries] == [2, 2]
    assert summaries[0]["generated"] == 10 and summaries[1]["generated"] == 1
    for a, b in zip(datasets_of_run(serial), datasets_of_run(parallel)):
        meta_a, eps_a = _arrays(dataset_root(a))
        meta_b, eps_b = _arrays(dataset_root(b))
        assert meta_a["splits"] == meta_b["splits"] and meta_a["stats"] == meta_b["stats"]
        assert list(meta_b["settings"]) == [s for s in a.scenario.settings]
        assert set(eps_a) == set(eps_b) and eps_a
        for name in eps_a:
            for x, y in zip(eps_a[name], eps_b[name]):
                np.testing.assert_array_equal(x, y, err_msg=name)
    # A second run reuses every episode, and checks them without starting a worker.
    again = generate_in_workers(datasets_of_run(parallel), workers=2)
    assert again[0]["skipped"] == 10 and again[0]["generated"] == 0 and again[0]["workers"] == 0
    assert meta_b == DatasetIndex.load(dataset_root(b)).meta     # dataset.json rewritten the same


def test_a_failing_worker_stops_the_generation_and_names_the_file(tmp_path):
    cfg = compose_cfg(["scenario=granular_push", "generate.engine=analytic"], tmp_path)
    episodes = dataset_root(cfg) / "episodes"
    episodes.mkdir(parents=True)
    (episodes / "env2_0001.h5").write_bytes(b"not an hdf5 file")
    with pytest.raises(RuntimeError, match="env2_0001.h5"):
        generate_in_workers([cfg], workers=2)
    assert not (dataset_root(cfg) / "dataset.json").exists()   # an unfinished dataset stays unfinished


def test_a_corrupt_file_in_a_stored_setting_is_named(tmp_path):
    """A setting whose files are all there is checked in this process: a corrupt one is
    named there (CorruptEpisodeError, with the command to fix it)."""
    from intphys.shared.episode import CorruptEpisodeError

    cfg = compose_cfg(["scenario=granular_push", "generate.engine=analytic"], tmp_path)
    generate_in_workers([cfg], workers=2)
    (dataset_root(cfg) / "episodes" / "env3_0000.h5").write_bytes(b"truncated")
    with pytest.raises(CorruptEpisodeError, match="env3_0000.h5"):
        generate_in_workers([cfg], workers=2)


def test_a_worker_killed_without_a_word_is_reported_with_its_exit_code(tmp_path):
    """A worker that dies silently (here SIGKILL, as the kernel's OOM killer does) stops the
    generation with its exit code instead of waiting for it forever."""
    import multiprocessing
    import os
    import signal
    import threading
    import time

    cfg = compose_cfg(["scenario=granular_push", "generate.engine=analytic"], tmp_path)
    errors = []

    def generate():
        try:
            generate_in_workers([cfg], workers=2)
        except RuntimeError as e:
            errors.append(str(e))

    thread = threading.Thread(target=generate)
    thread.start()
    deadline = time.monotonic() + 60
    while not multiprocessing.active_children() and time.monotonic() < deadline:
        time.sleep(0.01)
    victim = multiprocessing.active_children()[0]   # killed while it still imports: long before it finishes
    os.kill(victim.pid, signal.SIGKILL)
    thread.join(120)
    assert not thread.is_alive()
    assert len(errors) == 1 and re.search(r"worker \d exited with code -9 before it finished", errors[0])
    assert not (dataset_root(cfg) / "dataset.json").exists()
