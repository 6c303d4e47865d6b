"""The spawned generation child dies with its parent (a kill -9 of run.py leaves no engine
running, which would race the re-run for the same cache files)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PARENT = r"""
import multiprocessing as mp, sys, time
from intphys.shared.runtime import die_with_parent

def child(ready, parent):
    die_with_parent(parent)
    ready.set()
    while True:
        time.sleep(0.1)

if __name__ == "__main__":
    import os
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    p = ctx.Process(target=child, args=(ready, os.getpid()))
    p.start()
    ready.wait(60)
    print(p.pid, flush=True)
    time.sleep(120)
"""


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:          # a zombie (not yet reaped) counts as dead
        return f.read().split(")")[-1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG) is Linux's")
def test_spawned_child_is_killed_with_its_parent(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    assert alive(child)
    parent.send_signal(signal.SIGKILL)
    parent.wait(10)
    deadline = time.time() + 10
    while alive(child) and time.time() < deadline:
        time.sleep(0.1)
    assert not alive(child), "the child outlived its killed parent"


def test_generation_child_asks_to_die_with_its_parent():
    import inspect

    from intphys.generate import pool

    assert "die_with_parent(parent_pid)" in inspect.getsource(pool._worker)


def spawned_children_of(pid: int) -> list[int]:
    """Live multiprocessing children (``spawn_main``) whose parent is ``pid``, from /proc
    (the resource tracker, which ends on its own when its pipe closes, is not one)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().split(")")[-1].split()
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:           # the process ended while listing
            continue
        if int(fields[1]) == pid and fields[0] != "Z" and b"spawn_main" in cmdline:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG) is Linux's")
def test_a_killed_generate_stage_takes_its_engine_child_with_it(tmp_path):
    """The real thing: ``run.py stage=generate`` (Genesis, tiny scale) is killed with SIGKILL
    once its spawned engine child has begun the dataset; the child must be gone within
    seconds, not simulating on into the cache."""
    root = Path(__file__).resolve().parents[2]
    cache = tmp_path / "cache"
    run = subprocess.Popen([sys.executable, str(root / "run.py"), "stage=generate", "scale=tiny",
                            "scenario=granular_push", f"paths.cache_dir={cache}", f"hydra.run.dir={tmp_path / 'run'}"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    deadline = time.time() + 300
    kids: list[int] = []
    while time.time() < deadline and not (kids and list(cache.rglob("episodes"))):   # inside generate_dataset
        kids = spawned_children_of(run.pid)
        assert run.poll() is None, "the generate stage ended before it could be killed"
        time.sleep(0.05)
    assert kids, "no engine child was spawned"
    run.send_signal(signal.SIGKILL)
    run.wait(10)
    deadline = time.time() + 15
    while any(alive(k) for k in kids) and time.time() < deadline:
        time.sleep(0.1)
    assert not any(alive(k) for k in kids), "the engine child outlived its killed run.py"
