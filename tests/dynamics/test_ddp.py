"""trainer=ddp: dynamics trained by 2 CPU processes (gloo) from the command line. Each rank
trains on its own windows, the checkpoint and the summary are written once, and the run
keeps one output folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run_cli(args, cwd, env):
    return subprocess.run([sys.executable, str(ROOT / "run.py"), *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=900)


@pytest.mark.slow
def test_two_ranks_train_on_different_windows_and_write_once(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests" / "helpers"),
                                                        os.environ.get("PYTHONPATH", "")])}
    common = ["scale=tiny", "generate.engine=analytic", f"paths.cache_dir={tmp_path / 'cache'}", "logger=none"]
    r = run_cli(["stage=generate", *common, f"hydra.run.dir={tmp_path / 'gen'}"], tmp_path, env)
    assert r.returncode == 0, r.stderr[-3000:]
    seen = tmp_path / "seen"
    r = run_cli(["stage=dynamics", *common, "baseline=gt_particles", "dynamics.data.burn_in=true", "trainer=ddp",
                 "dynamics.epochs=2", "+callbacks.record._target_=ddp_recorder.RecordSamples",
                 f"+callbacks.record.out_dir={seen}", f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    by_rank = [(seen / f"rank{k}.txt").read_text().split("\n") for k in (0, 1)]
    for epoch in ("0", "1"):
        shares = [{line for line in lines if line.split(" ", 1)[0] == epoch} for lines in by_rank]
        assert shares[0] and shares[1] and not shares[0] & shares[1], shares
    dyn = next((tmp_path / "cache").rglob("dynamics"))
    runs = [p for p in dyn.iterdir() if p.is_dir()]
    assert len(runs) == 1
    assert len(list(runs[0].glob("best*.ckpt"))) == 1 and (runs[0] / "last.ckpt").exists()
    assert (runs[0] / "summary.json").exists()
    assert len((runs[0] / "curve.csv").read_text().strip().splitlines()) == 1 + 2     # header + one row per epoch
    assert not (tmp_path / "outputs").exists()            # no second run folder for rank 1
