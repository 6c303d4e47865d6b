"""An interrupted training resumes: a dynamics run killed with SIGKILL mid-training, then
started again, continues from its last checkpoint and ends with as many optimizer steps as
an uninterrupted run."""

from __future__ import annotations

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
                      "dynamics.epochs=%d", "logger=none"], sys.argv[1])
with open_dict(cfg):
    cfg.trainer.enable_progress_bar = False
write_synthetic_dataset(cfg)
print(json.dumps(stage.run(cfg)), flush=True)
""" % EPOCHS


def start(script: Path, root: Path) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, str(script), str(root)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, env=env)


def steps_of(summary_line: str) -> int:
    summary = json.loads(summary_line.strip().splitlines()[-1])
    return int(torch.load(Path(summary["checkpoint"]).parent / "last.ckpt", weights_only=False)["global_step"])


@pytest.mark.slow
def test_killed_training_resumes_to_the_same_step_count(tmp_path):
    script = tmp_path / "train.py"
    script.write_text(SCRIPT)
    whole = start(script, tmp_path / "whole")
    expected = steps_of(whole.communicate(timeout=600)[0])

    cut = start(script, tmp_path / "cut")
    deadline = time.time() + 600
    first = 0
    while time.time() < deadline and first < 3:     # a few epochs in: training is under way
        for ckpt in (tmp_path / "cut").rglob("dynamics/*/last.ckpt"):
            try:
                first = torch.load(ckpt, weights_only=False)["global_step"]
            except (RuntimeError, EOFError, OSError):   # caught mid-write
                pass
        time.sleep(0.01)
    cut.send_signal(signal.SIGKILL)
    cut.wait(30)
    assert 0 < first < expected, "killed after the end: nothing left to resume"
    assert not list((tmp_path / "cut").rglob("dynamics/*/summary.json"))

    again = start(script, tmp_path / "cut")
    assert steps_of(again.communicate(timeout=600)[0]) == expected
