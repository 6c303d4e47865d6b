"""The rollout methods the evaluation compares, one signature for all:
``fn(model, init_points, init_class, shape_points, horizon) -> (H, N, 3)`` (with the step
info for learned models). ``learned`` (float32), ``learned_bf16`` (bfloat16 matrix products:
a point on the error-against-run-time plot) and ``copy_last`` (nothing moves)."""

from __future__ import annotations

from functools import partial

from omegaconf import DictConfig

from intphys.dynamics import copy_last, inference
from intphys.dynamics.kernels import NATIVE_BF16


def learned_rollout(model, init_points, init_class, shape_points, horizon, bf16: bool = False):
    return inference.rollout(model, init_points, init_class, shape_points, horizon, n_past=0, return_info=True,
                             bf16=bf16)


def copy_last_rollout(model, init_points, init_class, shape_points, horizon):
    return copy_last.rollout(None, init_points, init_class, shape_points, horizon)


METHODS = {"learned": learned_rollout, "learned_bf16": partial(learned_rollout, bf16=True), "copy_last": copy_last_rollout}


def bf16_rollouts_on(ev: DictConfig, native: bool = NATIVE_BF16) -> bool:
    """``eval.bf16_rollouts``: true | false | auto (on where the CPU multiplies bfloat16
    natively; elsewhere the products are emulated, slower than float32, and the row would
    only say so)."""
    return native if ev.bf16_rollouts == "auto" else bool(ev.bf16_rollouts)


def runs_bf16(model) -> bool:
    """Whether ``model``'s rollouts can multiply in bfloat16: the inference kernels can, the
    reference forward (LayerNorm, global context) runs float32 whatever is asked. A
    stand-in without a graph network (tests) counts as able."""
    return bool(getattr(getattr(model, "network", None), "runs_inference_kernels", True))


def active_methods(ev: DictConfig, native_bf16: bool = NATIVE_BF16, model=None) -> dict:
    """The rollout methods this evaluation runs: learned (float32), copy-last, and the
    learned model with bfloat16 matrix products where ``bf16_rollouts_on`` and the model
    runs them (``runs_bf16``; otherwise the row would repeat learned's)."""
    bf16 = bf16_rollouts_on(ev, native_bf16) and runs_bf16(model)
    return {m: fn for m, fn in METHODS.items() if m != "learned_bf16" or bf16}
