"""Physical quantities of a scene, predicted against the simulator's, at every rollout step.

A scenario names its own in ``conf/scenario/<scene>.yaml`` (``quantities: [...]``); the
evaluation looks each name up in ``QUANTITIES`` (``resolve``), so a scene computes only
its own. Glossary: T frames, H scored steps, N predicted points, P simulator particles,
C cubes. Step k (0-based) of a rollout predicts frame k + 1. Every quantity reads one
rollout and returns a ``QuantitySeries``::

    compute(ep, start (N, 3), pred (H, N, 3), pred_class (N,)) -> QuantitySeries

- ``poured_fraction`` (FluidPour): share of the liquid inside the target container.
- ``fluid_in_container`` (FluidCubeShake): share of the liquid inside the moving container.
- ``cube_position_error`` (FluidCubeShake): distance between each cube's predicted and
  simulated centre (m), averaged over the cubes.
- ``push_displacement`` (GranularPush): the grains' mean displacement along the push
  direction, ``sum_k (c_k - c_{k-1}) . u_k`` (m), with u_k the unit push direction of
  frame k from the actions (start x, start y, end x, end y).

"Inside a container" is inside its inner box: in the container's frame (its pose is the
centre of the inner volume, ``intphys.generate.scenes``; the walls and the floor lie outside
it) |x|, |y| within the inner half-size and z between the inner floor and the rim.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from intphys.evaluate.motion import per_step_mean
from intphys.generate.geometry import to_shape_frame
from intphys.shared.episode import Episode


@dataclass
class QuantitySeries:
    """One quantity over one rollout's H steps. ``pred``/``sim`` (H,) the predicted and
    simulated values (None for a quantity that is itself an error); ``error (H,)`` their
    absolute difference (or the error); ``valid (H,)`` steps with a value (NaN elsewhere);
    ``skipped``: entries without one (steps; step x cube for per-cube quantities)."""

    pred: np.ndarray | None
    sim: np.ndarray | None
    error: np.ndarray
    valid: np.ndarray
    skipped: int


@dataclass(frozen=True)
class Quantity:
    compute: Callable[..., QuantitySeries]
    unit: str


def _attr(ep: Episode, *keys):
    """``ep.attrs[k0][k1]...``, or a ValueError naming what is missing."""
    v = ep.attrs
    for i, k in enumerate(keys):
        if not isinstance(v, dict) or k not in v:
            raise ValueError(f"episode {ep.attrs.get('name', '?')} has no attribute {'.'.join(keys[:i + 1])}")
        v = v[k]
    return v


def _class_id(ep: Episode, name: str) -> int:
    if name not in ep.classes:
        raise ValueError(f"episode {ep.attrs.get('name', '?')} has no class {name!r} (classes {ep.classes})")
    return ep.classes.index(name)


def _steps(ep: Episode, pred: np.ndarray) -> int:
    """H, checking the episode has frames 0..H."""
    if ep.n_frames < len(pred) + 1:
        raise ValueError(f"{len(pred)} predicted steps need {len(pred) + 1} frames; the episode has {ep.n_frames}")
    return len(pred)


def _poses(ep: Episode, shape: str, steps: int) -> np.ndarray:
    """(H, 7) poses of ``shape`` at frames 1..H."""
    if shape not in ep.shapes:
        raise ValueError(f"episode {ep.attrs.get('name', '?')} has no shape {shape!r} (shapes {list(ep.shapes)})")
    return np.asarray(ep.shapes[shape]["pose"][1:steps + 1], dtype=np.float64)


def inside_box(points: np.ndarray, pose: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """(K,) bool: ``points (K, 3)`` inside the box of size ``inner (3,)`` centred at the
    position of ``pose (7,)``, in the pose's frame."""
    return (np.abs(to_shape_frame(points, pose)) <= np.asarray(inner) / 2).all(axis=1)


def fraction_inside(frames: np.ndarray | Sequence[np.ndarray], poses: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """(H,) share of the points of each frame ``frames (H, K, 3)`` (or H arrays (K_t, 3):
    inferred clouds) inside the box of ``inner`` at ``poses (H, 7)``; NaN for a frame with
    no points or non-finite ones."""
    out = np.full(len(frames), np.nan)
    for k, (pts, pose) in enumerate(zip(frames, poses)):
        if len(pts) and np.isfinite(pts).all():
            out[k] = inside_box(pts, pose, inner).mean()
    return out


def value_series(pred: np.ndarray, sim: np.ndarray) -> QuantitySeries:
    """Series of a value quantity from its predicted and simulated values (H,) (NaN: none)."""
    valid = np.isfinite(pred) & np.isfinite(sim)
    error = np.where(valid, np.abs(pred - sim), np.nan)
    return QuantitySeries(np.where(valid, pred, np.nan), np.where(valid, sim, np.nan), error, valid,
                          int((~valid).sum()))


def _liquid_inside(ep: Episode, pred: np.ndarray, pred_class: np.ndarray, shape: str,
                   inner: Sequence[float]) -> QuantitySeries:
    steps = _steps(ep, pred)
    fluid = _class_id(ep, "fluid")
    inner = np.asarray(inner, dtype=np.float64)
    if inner.shape != (3,) or (inner <= 0).any():
        raise ValueError(f"inner size of {shape!r} must be 3 positive lengths (m), got {inner.tolist()}")
    poses = _poses(ep, shape, steps)
    return value_series(fraction_inside(pred[:, pred_class == fluid], poses, inner),
                        fraction_inside(ep.positions[1:steps + 1][:, ep.class_id == fluid], poses, inner))


def target_inner(ep: Episode) -> np.ndarray:
    """(3,) inner size (m) of FluidPour's target container: the setting's ``target``
    (paper units) x ``unit_m``."""
    return np.asarray(_attr(ep, "params", "target"), dtype=np.float64) * float(_attr(ep, "unit_m"))


def source_inner(ep: Episode) -> np.ndarray:
    """(3,) inner size (m) of FluidPour's source container: the setting's ``source``
    (paper units) x ``unit_m``."""
    return np.asarray(_attr(ep, "params", "source"), dtype=np.float64) * float(_attr(ep, "unit_m"))


def poured_fraction(ep: Episode, start: np.ndarray, pred: np.ndarray, pred_class: np.ndarray) -> QuantitySeries:
    """FluidPour: share of the liquid inside the target container (``target_inner``; the
    container is static)."""
    return _liquid_inside(ep, pred, pred_class, "target_container", target_inner(ep))


def fluid_in_container(ep: Episode, start: np.ndarray, pred: np.ndarray, pred_class: np.ndarray) -> QuantitySeries:
    """FluidCubeShake: share of the liquid inside the (moving) container; inner size
    from the episode's ``sim.container_inner_m``."""
    return _liquid_inside(ep, pred, pred_class, "container", _attr(ep, "sim", "container_inner_m"))


def cube_bodies(n_points: int, n_cubes: int) -> np.ndarray:
    """(n_points,) cube index of each simulator cube particle. The generator stores the
    cubes' particles cube after cube, the same number each (``intphys.generate.episodes``);
    a geometric split would merge cubes that touch."""
    if n_cubes <= 0 or n_points % n_cubes:
        raise ValueError(f"{n_points} cube particles do not split into {n_cubes} equal cubes")
    return np.arange(n_points) // (n_points // n_cubes)


def cube_position_error(ep: Episode, start: np.ndarray, pred: np.ndarray, pred_class: np.ndarray) -> QuantitySeries:
    """FluidCubeShake: |predicted - simulated centre| of each cube, mean over the cubes.
    Each predicted cube point belongs to the cube of its nearest simulator particle at
    frame 0 and keeps it (a rollout keeps its point order). A cube with no predicted
    point is skipped (counted per step)."""
    steps = _steps(ep, pred)
    cube = _class_id(ep, "cube")
    sim_idx = np.nonzero(ep.class_id == cube)[0]
    n_cubes = int(_attr(ep, "params", "cubes"))
    body = cube_bodies(len(sim_idx), n_cubes)
    pred_idx = np.nonzero(pred_class == cube)[0]
    owner = body[cKDTree(ep.positions[0, sim_idx]).query(start[pred_idx])[1]] if len(pred_idx) else body[:0]
    err = np.full((steps, n_cubes), np.nan)
    for b in range(n_cubes):
        mine = pred_idx[owner == b]
        if len(mine):
            c_pred = pred[:, mine].astype(np.float64).mean(1)                    # (H, 3)
            c_sim = ep.positions[1:steps + 1, sim_idx[body == b]].astype(np.float64).mean(1)
            err[:, b] = np.linalg.norm(c_pred - c_sim, axis=1)               # NaN where pred is not finite
    has = np.isfinite(err)
    valid = has.any(axis=1)
    error = np.full(steps, np.nan)
    error[valid] = np.nanmean(err[valid], axis=1)                            # only the cubes that have a value
    return QuantitySeries(None, None, error, valid, int((~has).sum()))


def push_directions(actions: np.ndarray) -> np.ndarray:
    """(H, 2) unit push direction per frame from ``actions (H, A)`` = (start x, start y,
    end x, end y, ...); zero where start and end coincide (no push)."""
    if actions.ndim != 2 or actions.shape[1] < 4:
        raise ValueError(f"push actions must be (frames, >= 4) = start x, start y, end x, end y; got {actions.shape}")
    d = actions[:, 2:4].astype(np.float64) - actions[:, 0:2]
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return np.divide(d, n, out=np.zeros_like(d), where=n > 0)


def along_push(centroids: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(H,) ``sum_{j<=k} (c_j - c_{j-1}) . u_j`` from ``centroids (H + 1, 3)`` at frames
    0..H and ``directions (H, 2)`` of frames 1..H (horizontal components)."""
    return np.cumsum((np.diff(centroids[:, :2], axis=0) * directions).sum(axis=1))


def push_displacement(ep: Episode, start: np.ndarray, pred: np.ndarray, pred_class: np.ndarray) -> QuantitySeries:
    """GranularPush: the grains' mean displacement along the push direction (m)."""
    steps = _steps(ep, pred)
    grain = _class_id(ep, "granular")
    u = push_directions(np.asarray(ep.actions[1:steps + 1]))
    mine, theirs = pred_class == grain, ep.class_id == grain
    sim = along_push(ep.positions[:steps + 1, theirs].astype(np.float64).mean(1), u) if theirs.any() \
        else np.full(steps, np.nan)
    if not mine.any():
        return value_series(np.full(steps, np.nan), sim)
    frames = np.concatenate([start[None, mine], pred[:, mine]]).astype(np.float64)
    return value_series(along_push(frames.mean(1), u), sim)   # a non-finite step stays NaN onwards


QUANTITIES = {
    "poured_fraction": Quantity(poured_fraction, "fraction"),
    "fluid_in_container": Quantity(fluid_in_container, "fraction"),
    "cube_position_error": Quantity(cube_position_error, "m"),
    "push_displacement": Quantity(push_displacement, "m"),
}


def resolve(names: Sequence[str]) -> dict[str, Quantity]:
    """The registry entries of ``names`` (a scenario's ``quantities``), or a ValueError."""
    unknown = [n for n in names if n not in QUANTITIES]
    if unknown:
        raise ValueError(f"unknown scene quantities {unknown}; allowed: {' | '.join(QUANTITIES)}")
    return {n: QUANTITIES[n] for n in names}


def _last(series: list[QuantitySeries], field: str) -> list[float]:
    """Each rollout's value of ``field`` at its last step, where it has one."""
    return [float(getattr(s, field)[-1]) for s in series if len(s.valid) and s.valid[-1]]


def _mean(vals: list[float]) -> float | None:
    return float(np.mean(vals)) if vals else None


def summarise_quantity(series: list[QuantitySeries], unit: str) -> dict:
    """Split-level summary of one quantity over its rollouts: per-step means (over the
    rollouts with a value at that step) of the predicted, simulated values and the error,
    the same at each rollout's last step, and the last-step absolute error averaged over
    the rollouts (``episodes`` of them had a last-step value)."""
    values = bool(series) and series[0].pred is not None   # a value quantity, not an error

    def curve(field):
        return per_step_mean([(getattr(s, field), s.valid) for s in series])

    return {"unit": unit, "episodes": len(_last(series, "error")),
            "skipped": int(sum(s.skipped for s in series)),
            "pred_per_step": curve("pred") if values else None,
            "sim_per_step": curve("sim") if values else None,
            "abs_error_per_step": curve("error"),
            "pred_last": _mean(_last(series, "pred")) if values else None,
            "sim_last": _mean(_last(series, "sim")) if values else None,
            "last_abs_error": _mean(_last(series, "error"))}
