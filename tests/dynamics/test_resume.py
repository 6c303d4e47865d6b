"""An interrupted training resumes: a dynamics run killed with SIGKILL in the middle of an
epoch, then started again, continues from the step its last checkpoint saved (the epochs
it validates after the restart are exactly the uninterrupted run's later ones) and ends
with as many optimizer steps as an uninterrupted run."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

EPOCHS = 10
SCRIPT = r"""
import json, sys
from omegaconf import open_dict
from intphys.dynamics import stage
from intphys.generate.synthetic import write_synthetic_dataset
from intphys.shared.compose import compose_config

cfg = compose_config(["scale=tiny", "scenario=granular_push", "baseline=gt_particles", "stage=dynamics",
                      "dynamics.epochs=EPOCHS", "logger=none"], sys.argv[1])
with open_dict(cfg):
    cfg.trainer.enable_progress_bar = False
write_synthetic_dataset(cfg)
print(json.dumps(stage.run(cfg)), flush=True)
""".replace("EPOCHS", str(EPOCHS))


def start(script: Path, root: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, str(script), str(root)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, env=env)


def steps_of(summary_line: str) -> int:
    summary = json.loads(summary_line.strip().splitlines()[-1])
    return int(torch.load(Path(summary["checkpoint"]).parent / "last.ckpt", weights_only=False)["global_step"])


def curve_steps(root: Path) -> list[int]:
    """The ``step`` column of the run's ``curve.csv`` (one row per validation epoch)."""
    paths = list(root.rglob("dynamics/*/curve.csv"))
    if not paths:
        return []
    with open(paths[0], newline="") as fh:
        return [int(row["step"]) for row in csv.DictReader(fh)]


def saved_step(root: Path) -> int:
    """``global_step`` of the run's ``last.ckpt`` (0 while none is readable yet)."""
    for ckpt in root.rglob("dynamics/*/last.ckpt"):
        try:
            return int(torch.load(ckpt, weights_only=False)["global_step"])
        except (RuntimeError, EOFError, OSError):   # caught mid-write
            pass
    return 0


@pytest.mark.slow
def test_killed_training_resumes_from_its_saved_step(tmp_path):
    script = tmp_path / "train.py"
    script.write_text(SCRIPT)
    t0 = time.perf_counter()
    whole = start(script, tmp_path / "whole")
    expected = steps_of(whole.communicate(timeout=600)[0])
    seconds_per_epoch = (time.perf_counter() - t0) / EPOCHS      # an upper bound: start-up included
    whole_steps = curve_steps(tmp_path / "whole")
    assert len(whole_steps) == EPOCHS and whole_steps[-1] == expected

    cut_root = tmp_path / "cut"
    cut = start(script, cut_root)
    deadline = time.time() + 600
    while time.time() < deadline and saved_step(cut_root) < whole_steps[2]:   # 3 epochs in
        time.sleep(0.01)
    time.sleep(0.3 * seconds_per_epoch)       # into the next epoch: killed between two checkpoints
    cut.send_signal(signal.SIGKILL)
    cut.wait(30)
    at_kill = saved_step(cut_root)
    rows_at_kill = len(curve_steps(cut_root))
    assert 0 < at_kill < expected, "killed after the end: nothing left to resume"
    assert not list(cut_root.rglob("dynamics/*/summary.json"))

    again = start(script, cut_root)
    assert steps_of(again.communicate(timeout=600)[0]) == expected
    # Restarted from step 0 it would validate the early epochs again: the rows it adds are
    # the uninterrupted run's epochs after the saved step, and only those.
    assert curve_steps(cut_root)[rows_at_kill:] == [s for s in whole_steps if s > at_kill]
