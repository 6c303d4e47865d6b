"""intphys.shared.runtime: the allocator setting is applied once and reports whether it took."""

from __future__ import annotations

import platform

import pytest

from intphys.shared import runtime


def test_keep_freed_memory_is_idempotent():
    first = runtime.keep_freed_memory()
    assert runtime.keep_freed_memory() is first


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_keep_freed_memory_takes_on_glibc():
    assert runtime.keep_freed_memory() is True


LOKY_LIKE_PARENT = r"""
import multiprocessing as mp
import multiprocessing.context as mpc

# What a joblib/loky worker does: its own start method, registered only in its process.
class LokyLike(mpc.SpawnContext):
    _name = "loky_like"
mpc._concrete_contexts["loky_like"] = LokyLike()
mp.set_start_method("loky_like", force=True)

def child(q):
    q.put("started")

if __name__ == "__main__":
    import sys
    if sys.argv[1] == "fixed":
        from intphys.shared.runtime import spawn_context
        ctx = spawn_context()
    else:
        ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=child, args=(q,))
    p.start()
    p.join(60)
    print("exit", p.exitcode, q.get(timeout=1) if p.exitcode == 0 else "-")
"""


def test_spawned_children_start_inside_a_loky_like_worker(tmp_path):
    """Inside a process whose default start method is one only it knows (a joblib worker
    of hydra/launcher=local), a plain "spawn" child dies at start-up; spawn_context's does not."""
    import subprocess
    import sys

    script = tmp_path / "parent.py"
    script.write_text(LOKY_LIKE_PARENT)
    plain = subprocess.run([sys.executable, str(script), "plain"], check=False, capture_output=True, text=True,
                           timeout=120)
    assert "exit 1" in plain.stdout and "cannot find context for 'loky_like'" in plain.stderr
    fixed = subprocess.run([sys.executable, str(script), "fixed"], check=False, capture_output=True, text=True,
                           timeout=120)
    assert fixed.stdout.strip() == "exit 0 started", fixed.stderr[-2000:]
