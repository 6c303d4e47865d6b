"""The perception stage on a CUDA device (skipped without one)."""

import numpy as np
import pytest
import torch
from omegaconf import open_dict

from intphys.cli import run
from intphys.generate.synthetic import write_synthetic_dataset
from intphys.points.stage import points_dir
from intphys.shared.dataset import DatasetIndex
from intphys.shared.points_io import read_point_clouds

pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]


def test_train_and_read_out_on_gpu_match_cpu_read_out(make_cfg):
    cfg = make_cfg(["scenario=fluid_cube_shake", "device=cuda"])
    write_synthetic_dataset(cfg)
    with open_dict(cfg):
        cfg.stage = "perception"
    summary = run(cfg)["perception"]
    assert np.isfinite(summary["val_psnr"])
    with open_dict(cfg):
        cfg.stage = "points"
    gpu = run(cfg)["points"]
    index = DatasetIndex.from_config(cfg)
    name = index.episode_paths("train")[0].name
    gpu_clouds, _ = read_point_clouds(points_dir(cfg) / name)
    for f in points_dir(cfg).glob("*.h5"):
        f.unlink()                                             # read out again on the CPU
    with open_dict(cfg):
        cfg.device = "cpu"
    cpu = run(cfg)["points"]
    cpu_clouds, _ = read_point_clouds(points_dir(cfg) / name)
    assert gpu["n_frames"] == cpu["n_frames"]
    n_gpu = sum(len(p) for p, _ in gpu_clouds)
    n_cpu = sum(len(p) for p, _ in cpu_clouds)
    assert abs(n_gpu - n_cpu) <= 0.02 * max(n_cpu, 1) + 2    # float differences flip a few thresholds
