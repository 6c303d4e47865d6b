"""Boundedness of a rollout: finite and no predicted point faster than the simulator's limit."""

from __future__ import annotations

import numpy as np
import torch
from conftest import compose_cfg

from intphys.evaluate.rollouts import run_rollout
from intphys.evaluate.summary import bounded, max_speed


def _moving(step_m: float):
    def predict(model, init_points, init_class, shape_points, horizon):
        steps = torch.arange(1, horizon + 1, dtype=torch.float32)[:, None, None] * torch.tensor([step_m, 0.0, 0.0])
        return torch.as_tensor(init_points)[None] + steps
    return predict


def _roll(step_m: float, dt: float = 0.1):
    pts = np.zeros((5, 3), np.float32)
    truth = np.zeros((4, 5, 3), np.float32)
    bounds = np.array([[-10.0, -10.0, -10.0], [10.0, 10.0, 10.0]])
    return run_rollout(_moving(step_m), None, pts, np.ones(5, int), {}, truth, np.ones(5, int), 3,
                       {1: "fluid"}, 0, bounds, dt)


def test_max_speed_is_the_fastest_step_over_the_frame_time():
    r = _roll(0.05)
    assert abs(r.max_speed_m_s - 0.5) < 1e-5
    assert max_speed([r, _roll(0.2)]) == max_speed([_roll(0.2)])


def test_bounded_means_finite_and_under_the_simulators_speed_limit():
    cfg = compose_cfg()
    limit = float(cfg.generate.checks.max_speed_m_s)
    slow, fast = _roll(0.5 * limit * 0.1), _roll(2.0 * limit * 0.1)
    assert bounded(True, max_speed([slow]), cfg)
    assert not bounded(True, max_speed([fast]), cfg)
    assert not bounded(False, max_speed([slow]), cfg)
    assert not bounded(True, None, cfg)          # no speed measured: not claimed bounded
