"""The spawned generation child dies with its parent (a kill -9 of run.py leaves no engine
running, which would race the re-run for the same cache files)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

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

    from intphys.generate import stage

    assert "die_with_parent(parent_pid)" in inspect.getsource(stage._child)
