"""The rollout methods the evaluation compares, one signature for all:
``fn(model, init_points, init_class, shape_points, horizon) -> (H, N, 3)`` (with the step
info for learned models). ``learned`` (float32), ``learned_bf16`` (bfloat16 matrix products:
a point on the error-against-run-time plot) and ``copy_last`` (nothing moves)."""

from __future__ import annotations

from functools import partial

from omegaconf import DictConfig

from intphys.dynamics import copy_last, inference


def learned_rollout(model, init_points, init_class, shape_points, horizon, bf16: bool = False):
    return inference.rollout(model, init_points, init_class, shape_points, horizon, n_past=0, return_info=True,
                             bf16=bf16)


def copy_last_rollout(model, init_points, init_class, shape_points, horizon):
    return copy_last.rollout(None, init_points, init_class, shape_points, horizon)


METHODS = {"learned": learned_rollout, "learned_bf16": partial(learned_rollout, bf16=True), "copy_last": copy_last_rollout}


def active_methods(ev: DictConfig) -> dict:
    """The rollout methods this evaluation runs: learned (float32), copy-last, and the
    learned model with bfloat16 matrix products unless ``eval.bf16_rollouts`` is off."""
    return {m: fn for m, fn in METHODS.items() if m != "learned_bf16" or ev.bf16_rollouts}
