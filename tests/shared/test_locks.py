"""One writer per cache key (intphys.shared.locks): a second holder waits for the first,
a killed holder leaves no stale lock, ranks of one job do not wait on each other, and
the dynamics stage waits for a job training its key and then reuses that job's model."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from intphys.shared.locks import key_lock, key_locks, launcher_rank


def hold_in_thread(folder, release: threading.Event, entered: list):
    """A thread that takes ``folder``'s lock, records the time, and holds it until ``release``."""
    def body():
        with key_lock(folder, "test"):
            entered.append(time.perf_counter())
            release.wait(10)
    t = threading.Thread(target=body)
    t.start()
    return t


def test_a_second_holder_waits_until_the_first_lets_go(tmp_path):
    release, first, second = threading.Event(), [], []
    a = hold_in_thread(tmp_path / "key", release, first)
    while not first:
        time.sleep(0.01)
    b = hold_in_thread(tmp_path / "key", threading.Event(), second)
    time.sleep(0.5)
    assert not second, "the second holder got in while the first held the lock"
    released_at = time.perf_counter()
    release.set()
    a.join(5)
    b.join(5)
    assert second and second[0] >= released_at


def test_taking_a_lock_creates_no_result_folder(tmp_path):
    with key_lock(tmp_path / "models" / "abc123", "test"):
        pass
    assert not (tmp_path / "models" / "abc123").exists()
    assert (tmp_path / "models" / ".abc123.lock").exists()


def test_different_keys_do_not_wait_on_each_other(tmp_path):
    release, first = threading.Event(), []
    a = hold_in_thread(tmp_path / "one", release, first)
    while not first:
        time.sleep(0.01)
    with key_lock(tmp_path / "two", "test"):
        pass                                # would hang here if keys shared a lock
    release.set()
    a.join(5)


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    script = ("import sys, time; from intphys.shared.locks import key_lock\n"
              "with key_lock(sys.argv[1], 'test'):\n    print('held', flush=True)\n    time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", script, str(tmp_path / "key")], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        got = []
        t = hold_in_thread(tmp_path / "key", threading.Event(), got)
        time.sleep(0.5)
        assert not got, "the lock was free while another process held it"
        p.kill()
        t.join(10)
        assert got, "the lock stayed taken after its holder was killed"
    finally:
        p.kill()
        p.wait()


def test_several_keys_are_taken_in_one_order(tmp_path):
    # Two jobs asking for the same two keys in opposite orders: both finish.
    done = []

    def job(order):
        with key_locks(order, "test"):
            time.sleep(0.05)
            done.append(order)
    keys = [tmp_path / "a", tmp_path / "b"]
    threads = [threading.Thread(target=job, args=(o,)) for o in (keys, keys[::-1]) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert len(done) == 6


@pytest.mark.parametrize("env, rank", [({}, 0), ({"SLURM_PROCID": "3"}, 3), ({"LOCAL_RANK": "1"}, 1),
                                       ({"RANK": "0", "LOCAL_RANK": "1"}, 0)])
def test_launcher_rank_reads_the_launchers_variables(monkeypatch, env, rank):
    for name in ("RANK", "SLURM_PROCID", "LOCAL_RANK"):
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    assert launcher_rank() == rank


@pytest.mark.parametrize("env", [{"INTPHYS_NO_LOCKS": "1"}, {"LOCAL_RANK": "1"}], ids=["switched_off", "rank_1"])
def test_no_wait_when_locks_are_off_or_for_a_non_zero_rank(tmp_path, monkeypatch, env):
    release, first = threading.Event(), []
    a = hold_in_thread(tmp_path / "key", release, first)
    while not first:
        time.sleep(0.01)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    t0 = time.perf_counter()
    with key_lock(tmp_path / "key", "test"):
        waited = time.perf_counter() - t0
    release.set()
    a.join(5)
    assert waited < 0.5


def test_the_dynamics_stage_waits_for_the_job_training_its_key_and_reuses_its_model(make_cfg):
    from intphys.dynamics import stage
    from intphys.generate.synthetic import write_synthetic_dataset

    cfg = make_cfg(["scenario=granular_push", "baseline=gt_particles", "stage=dynamics", "dynamics.epochs=1",
                    "logger=none"])
    write_synthetic_dataset(cfg)
    first = stage.run(cfg)
    out_dir = Path(first["checkpoint"]).parent
    (out_dir / "summary.json").rename(out_dir / "summary.json.held")   # as if its trainer were still running
    result = []
    with key_lock(out_dir, "the other job"):
        t = threading.Thread(target=lambda: result.append(stage.run(cfg)))
        t.start()
        time.sleep(1.0)
        assert t.is_alive() and not result, "the stage did not wait for the job holding its key"
        (out_dir / "summary.json.held").rename(out_dir / "summary.json")   # the other job finishes
    t.join(60)
    assert result == [first]        # reused, not trained again
