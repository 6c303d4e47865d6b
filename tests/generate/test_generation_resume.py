"""An interrupted generation resumes: `run.py stage=generate` killed with SIGKILL while an
episode is being simulated, then started again, reuses every finished episode, makes the
rest, and leaves only valid files."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from intphys.shared.episode import read_attrs

ROOT = Path(__file__).resolve().parents[2]


def generate(cache: Path, run_dir: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(ROOT / "run.py"), "stage=generate", "scale=tiny",
                             "scenario=granular_push", f"paths.cache_dir={cache}", f"hydra.run.dir={run_dir}",
                             # only the run's own dataset (not the fast-action stiff case's): 10 episodes,
                             # made by the stage's worker processes (2 on a 2-core machine)
                             "logger=none", "eval.stiff_cases=[]"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.slow
def test_generation_killed_mid_episode_resumes_without_redoing_finished_work(tmp_path):
    cache = tmp_path / "cache"
    first = generate(cache, tmp_path / "run1")
    deadline = time.time() + 600
    done: list[Path] = []
    while time.time() < deadline and not done and first.poll() is None:
        done = list(cache.rglob("episodes/*.h5"))
        time.sleep(0.05)
    assert done, "no episode was finished before the deadline"
    time.sleep(0.3)                                   # the next episode is being simulated now
    first.send_signal(signal.SIGKILL)
    first.wait(30)
    finished = sorted(p.name for p in cache.rglob("episodes/*.h5"))
    assert 0 < len(finished) < 10, finished            # killed mid-dataset (tiny: 5 settings x 2)
    mtimes = {p.name: p.stat().st_mtime_ns for p in cache.rglob("episodes/*.h5")}

    again = generate(cache, tmp_path / "run2")
    out = again.communicate(timeout=900)[0]
    assert again.returncode == 0, out[-3000:]
    assert f"episodes generated {10 - len(finished)}, reused {len(finished)}" in out
    files = sorted(cache.rglob("episodes/*.h5"))
    assert len(files) == 10 and not list(cache.rglob("*.tmp"))
    for p in files:
        read_attrs(p)                                  # every file is a complete episode
        if p.name in mtimes:
            assert p.stat().st_mtime_ns == mtimes[p.name], f"{p.name} was rewritten"
