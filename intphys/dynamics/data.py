"""Rollout windows of point clouds for the dynamics stage (``PointCloudDataModule``).

Glossary: T frames of an episode, K_t free points at frame t (varies; no correspondence
between frames for inferred clouds), S actuated-shape points (all shapes concatenated,
thinned once per episode so indices keep their correspondence), n_s history length,
H rollout horizon, A action size, B samples per batch.

A sample predicts frames t0+1 .. t0+H from a start frame s (s = t0, or s = 0 with
``burn_in``: W = t0 - s warm-up steps) and holds:

    pos    (K_s, 3)       the free points at s (inferred cloud, or simulator particles)
    kind   (K_s,)         material index of each point (scene materials, in order)
    hist   (K_s, n_s, 3)  observed velocities (m/frame) — only with correspondence
    warmup                W: steps from s to t0 that the model rolls out without a loss
    targets               H pairs (pos (K, 3), kind (K,)) for frames t0+1 .. t0+H
    shape_seq (n_s+W+H, S, 3) shape points at frames s+1-n_s .. t0+H (frame 0 repeated
                          before the episode starts: shapes are at rest there)
    actions (H, A)        actions at frames t0 .. t0+H-1
    origin                "episode <name> frames <t0>-<t0+H>" (quoted in NaN reports)

Why burn-in: an evaluation rollout starts at frame 0, where the matter is at rest and
zero free-point history is the truth; inferred clouds have no correspondence, so a
window starting mid-pour from zero history would teach the model to start a falling
stream from rest. With ``burn_in`` the model reaches t0 on its own predictions from
frame 0 (no gradient), exactly as at test time, and learns from there. Batches then
hold windows with the same warm-up W (``SameStartBatches``) so it runs as one batch.

``observed_windows`` (with ``burn_in``, simulator particles only) adds, for every t0 > 0,
the window that starts at t0 from the simulator's own state and observed history (W =
0; the module's input noise applies), as the learned simulators train: the burn-in
windows teach the start from rest and the correction of the model's own drift, these the
one-step physics of true states, e.g. a pile that stops when the pusher does (docs/dynamics.md,
"The oracle one step from the truth"). Validation keeps the burn-in windows only.

``rotate_z`` (training windows only) turns every sample by its own random angle about the
vertical axis through ``pivot`` (x, y): free points, history, targets and shape points
alike. Gravity is vertical and the model sees only relative positions, so a turned window
is as true a sample of the physics as the stored one, and the network, which has no
rotation symmetry of its own, sees every push direction instead of the ten the training
episodes hold. On GranularPush's oracle it changed nothing (docs/dynamics.md, "Where the
late error comes from"), so it is off by default.

``train_episodes`` (N) trains on N of the training split's episodes only, for learning
curves against the amount of data: the first N in the order ``stratified_subset`` gives
(round-robin over the settings, lowest trajectory index first), so a smaller N's episodes
are part of every larger N's, and every setting is represented as evenly as N allows.
Validation and test splits stay whole.

Batches are *packed*: point tensors of the B samples are concatenated with a ``batch``
vector (sample index per point), no padding. ``source="particles"`` serves the
simulator's particles instead (a fixed subset per episode, with correspondence) for the
ground-truth-particle baseline. Clouds are checked for NaN/Inf on load; a bad frame
raises ``CorruptEpisodeError`` naming the file and the frame.
"""

from __future__ import annotations

import logging
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, Dataset, Sampler, SequentialSampler

from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import CorruptEpisodeError, read_episode
from intphys.shared.materials import class_materials
from intphys.shared.points_io import read_point_clouds
from intphys.shared.pointsets import voxel_subsample

log = logging.getLogger(__name__)
SOURCES = ("inferred", "particles")


@dataclass
class EpisodeClouds:
    """One episode in memory. frames: T pairs (pos (K_t, 3) float32, kind (K_t,) int64);
    shapes (T, S, 3) float32; actions (T, A); with ``correspondence`` every frame lists
    the same points in the same order."""

    name: str
    frames: list[tuple[np.ndarray, np.ndarray]]
    shapes: np.ndarray
    actions: np.ndarray
    correspondence: bool

    @property
    def n_frames(self) -> int:
        return len(self.frames)


def _check_finite(arr: np.ndarray, path: Path, what: str) -> None:
    if not np.isfinite(arr).all():
        bad = np.unique(np.nonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)))[0])
        raise CorruptEpisodeError(f"{path}: non-finite {what} at frame(s) {bad[:10].tolist()}")


def particle_subset(class_id: np.ndarray, classes: Sequence[str], materials: Sequence[str],
                    max_particles: int | None, seed: int, episode: str) -> np.ndarray:
    """Indices (sorted) of the simulator particles the ground-truth-particle baseline uses.

    class_id (P,) dataset class of each particle. Keeps the particles of the scene's free
    materials, at most ``max_particles`` of them drawn at random with a generator seeded
    by ``seed`` and the episode's name, so training and evaluation pick the same subset
    of an episode whatever split or order they read it in.
    """
    kind_of_class = np.full(256, -1, dtype=np.int64)
    kind_of_class[:len(classes)] = class_materials(classes, materials)
    idx = np.nonzero(kind_of_class[np.asarray(class_id, dtype=np.int64)] >= 0)[0]
    if max_particles is not None and len(idx) > max_particles:
        rng = np.random.default_rng([int(seed), zlib.crc32(episode.encode())])
        idx = np.sort(rng.choice(idx, size=int(max_particles), replace=False))
    return idx


def observed_history(frames: Sequence[np.ndarray], t0: int, n_history: int) -> np.ndarray:
    """Observed velocities (K, n_s, 3) (metres/frame, oldest first) of corresponding points
    at frame t0: v_k = x_k - x_{k-1} for k = t0+1-n_s .. t0. Frames before the episode
    repeat frame 0 (the matter settled before frame 0, so it starts at rest)."""
    past = np.stack([frames[t] for t in np.clip(np.arange(t0 - n_history, t0 + 1), 0, None)])
    return np.diff(past, axis=0).transpose(1, 0, 2).copy()


def load_episode_clouds(episode_path: Path, points_path: Path | None, classes: Sequence[str],
                        materials: Sequence[str], shape_names: Sequence[str], shape_spacing: float,
                        source: str = "inferred", max_particles: int | None = None, seed: int = 0,
                        frame_stride: int = 1) -> EpisodeClouds:
    """Read the free points and the thinned shape points of one episode; with
    ``frame_stride`` s every s-th frame (frames 0, s, 2s, ...: one model step each)."""
    if source not in SOURCES:
        raise ValueError(f"source={source!r}; allowed: {' | '.join(SOURCES)}")
    ep = read_episode(episode_path, images=False, frame_stride=frame_stride)
    # Lookup over every uint8 class id; ids beyond the class list are not free matter.
    kind_of_class = np.full(256, -1, dtype=np.int64)
    kind_of_class[:len(classes)] = class_materials(classes, materials)
    shapes = []
    for name in shape_names:
        pts = ep.shapes[name]["points"].astype(np.float32)
        _check_finite(pts, episode_path, f"points of shape {name!r}")
        shapes.append(pts[:, voxel_subsample(pts[0], shape_spacing)])
    T = ep.n_frames
    shape_seq = np.concatenate(shapes, axis=1) if shapes else np.zeros((T, 0, 3), np.float32)
    if source == "inferred":
        clouds, _ = read_point_clouds(points_path)
        n_frames = int(ep.attrs.get("file_n_frames", T))
        if len(clouds) != n_frames:
            raise CorruptEpisodeError(f"{points_path}: {len(clouds)} frames, episode {episode_path} has {n_frames}")
        clouds = clouds[::frame_stride]
        frames = []
        for t, (p, c) in enumerate(clouds):
            if not np.isfinite(p).all():
                raise CorruptEpisodeError(f"{points_path}: non-finite points at frame {t}")
            k = kind_of_class[c.astype(np.int64)]
            keep = k >= 0   # shape classes are dropped: their points come from the episode
            frames.append((p[keep].astype(np.float32), k[keep].astype(np.int64)))
        empty = [t for t, (p, _) in enumerate(frames) if len(p) == 0]
        if empty:
            # No free-material point was read out there: windows starting at these
            # frames are skipped; as targets they add no Chamfer term (losses.py).
            log.warning("episode %s: no free-material points in the inferred cloud at frame(s) %s (of %d) in %s",
                        Path(episode_path).stem, empty[:20] + (["..."] if len(empty) > 20 else []), T, points_path)
        correspondence = False
    else:
        pos = ep.positions.astype(np.float32)
        _check_finite(pos, episode_path, "particle positions")
        k = kind_of_class[ep.class_id.astype(np.int64)]
        idx = particle_subset(ep.class_id, classes, materials, max_particles, seed, Path(episode_path).stem)
        frames = [(pos[t, idx], k[idx].astype(np.int64)) for t in range(T)]
        correspondence = True
    return EpisodeClouds(name=Path(episode_path).stem, frames=frames, shapes=shape_seq,
                         actions=ep.actions.astype(np.float32), correspondence=correspondence)


class RolloutWindows(Dataset):
    """Samples (episode, t0) for t0 = 0, stride, ... while t0 + H < T; with ``burn_in``
    every sample starts at frame 0, and with ``observed_windows`` as well every t0 > 0
    a second time from t0 itself (module docstring). ``items[i]`` is sample i's
    (episode, t0), ``starts[i]`` its start frame s and ``warmups[i]`` = t0 - s. With
    ``rotate_z`` each sample is turned about the vertical through ``pivot`` (x, y) by an
    angle drawn from torch's generator (module docstring)."""

    def __init__(self, episodes: Sequence[EpisodeClouds], n_history: int, horizon: int, start_stride: int = 1,
                 burn_in: bool = False, observed_windows: bool = False, rotate_z: bool = False,
                 pivot: Sequence[float] = (0.0, 0.0)):
        if observed_windows and not burn_in:
            raise ValueError("observed_windows=True adds observed-history windows to burn-in windows: "
                             "it needs burn_in=True")
        self.episodes = list(episodes)
        self.n_history, self.horizon = int(n_history), int(horizon)
        self.burn_in, self.observed_windows = bool(burn_in), bool(observed_windows)
        self.rotate_z = bool(rotate_z)
        self.pivot = np.array([float(pivot[0]), float(pivot[1]), 0.0], dtype=np.float32)
        self.items: list[tuple[int, int]] = []
        self.starts: list[int] = []
        for e, ep in enumerate(self.episodes):
            for t0 in range(0, ep.n_frames - self.horizon, max(1, int(start_stride))):
                for start in self._starts(t0):
                    if len(ep.frames[start][0]):        # an empty start cloud has nothing to predict
                        self.items.append((e, t0))
                        self.starts.append(start)

    def _starts(self, t0: int) -> tuple[int, ...]:
        if not self.burn_in:
            return (t0,)
        return (0, t0) if self.observed_windows and t0 > 0 else (0,)

    @property
    def warmups(self) -> list[int]:
        return [t0 - s for (_, t0), s in zip(self.items, self.starts)]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict:
        e, t0 = self.items[i]
        ep = self.episodes[e]
        H, n_s = self.horizon, self.n_history
        start = self.starts[i]
        pos, kind = ep.frames[start]
        frames = np.clip(np.arange(start + 1 - n_s, t0 + H + 1), 0, None)
        hist = None
        if ep.correspondence:
            hist = observed_history([f[0] for f in ep.frames], start, n_s)   # (K, n_s, 3)
        targets = [ep.frames[t0 + k][0] for k in range(1, H + 1)]
        shape_seq = ep.shapes[frames]
        if self.rotate_z:
            turn = self._turn()
            pos, targets, shape_seq = (turn(pos), [turn(t) for t in targets], turn(shape_seq))
            if hist is not None:
                hist = turn(hist, about_pivot=False)
        return {
            "pos": torch.from_numpy(pos),
            "kind": torch.from_numpy(kind),
            "hist": None if hist is None else torch.from_numpy(hist),
            "warmup": t0 - start,
            "targets": [(torch.from_numpy(t), torch.from_numpy(ep.frames[t0 + k][1]))
                        for k, t in enumerate(targets, start=1)],
            "shape_seq": torch.from_numpy(shape_seq),
            "actions": torch.from_numpy(ep.actions[t0:t0 + H]),
            "correspondence": ep.correspondence,
            "origin": f"episode {ep.name} frames {t0}-{t0 + H}",
        }

    def _turn(self):
        """A random rotation about the vertical through the pivot: ``turn(x)`` maps an
        array (..., 3) of positions (or, with ``about_pivot=False``, of displacements)."""
        angle = float(torch.rand(()) * 2 * np.pi)
        c, s = np.cos(angle), np.sin(angle)
        rot_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]], dtype=np.float32)   # R^T

        def turn(x: np.ndarray, about_pivot: bool = True) -> np.ndarray:
            if not about_pivot:
                return np.ascontiguousarray(x @ rot_t, dtype=np.float32)
            return np.ascontiguousarray((x - self.pivot) @ rot_t + self.pivot, dtype=np.float32)
        return turn


def _pack(tensors: Sequence[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """Concatenate per-sample tensors (K_b, ...) -> (sum K_b, ...) and the sample index vector."""
    batch = torch.cat([torch.full((len(t),), b, dtype=torch.long) for b, t in enumerate(tensors)])
    return torch.cat(list(tensors)), batch


def collate_rollouts(items: Sequence[dict]) -> dict:
    """Pack samples into one batch (module docstring). All samples share n_s and H."""
    pos, batch = _pack([it["pos"] for it in items])
    kind, _ = _pack([it["kind"] for it in items])
    shape_seq = torch.cat([it["shape_seq"] for it in items], dim=1)
    shape_batch = torch.cat([torch.full((it["shape_seq"].shape[1],), b, dtype=torch.long)
                             for b, it in enumerate(items)])
    targets = []
    for k in range(len(items[0]["targets"])):
        tp, tb = _pack([it["targets"][k][0] for it in items])
        tk, _ = _pack([it["targets"][k][1] for it in items])
        targets.append({"pos": tp, "kind": tk, "batch": tb})
    corr = all(it["correspondence"] for it in items)
    warmups = {it["warmup"] for it in items}
    if len(warmups) != 1:
        raise ValueError(f"a batch mixes warm-up lengths {sorted(warmups)}; batch burn-in windows with "
                         f"SameStartBatches")
    return {
        "warmup": warmups.pop(),
        "pos": pos, "kind": kind, "batch": batch,
        "hist": torch.cat([it["hist"] for it in items]) if corr else None,
        "shape_seq": shape_seq, "shape_batch": shape_batch,
        "targets": targets, "n_samples": len(items), "correspondence": corr,
        "actions": [it["actions"] for it in items],
        "origins": [it["origin"] for it in items],
    }


class SameStartBatches(BatchSampler):
    """Batches of window indices that share their warm-up (so burn-in warm-ups run batched).

    The windows come from ``sampler`` (a ``SequentialSampler`` here; under DDP Lightning
    swaps in a ``DistributedSampler``, so each rank batches its own share). Each epoch
    shuffles the windows of every t0 (seeded, a new order per epoch), cuts them into
    batches of ``batch_size`` and shuffles the batches; without ``shuffle`` the order is
    fixed (validation). ``t0s[i]``: the warm-up of window ``i`` (its t0 for a burn-in
    window, which starts at frame 0).
    """

    def __init__(self, sampler: Sampler, batch_size: int, drop_last: bool = False, *, t0s: Sequence[int],
                 shuffle: bool, seed: int = 0):
        super().__init__(sampler, int(batch_size), bool(drop_last))
        self.t0s, self.shuffle, self.seed, self.epoch = list(t0s), bool(shuffle), int(seed), 0

    def _groups(self) -> dict[int, list[int]]:
        groups: dict[int, list[int]] = {}
        for i in self.sampler:
            groups.setdefault(self.t0s[i], []).append(int(i))
        return groups

    def _batches(self) -> list[list[int]]:
        rng = np.random.default_rng([self.seed, self.epoch])
        groups = self._groups()
        out = []
        for t0 in sorted(groups):
            idx = list(groups[t0])
            if self.shuffle:
                rng.shuffle(idx)
            out += [idx[k:k + self.batch_size] for k in range(0, len(idx), self.batch_size)]
            if self.drop_last and out and len(out[-1]) < self.batch_size:
                out.pop()
        if self.shuffle:
            out = [out[k] for k in rng.permutation(len(out))]
        return out

    def __iter__(self):
        batches = self._batches()
        self.epoch += 1
        return iter(batches)

    def __len__(self) -> int:
        per_group = (len(g) // self.batch_size if self.drop_last else -(-len(g) // self.batch_size)
                     for g in self._groups().values())
        return sum(per_group)


def velocity_scale(episodes: Sequence[EpisodeClouds], floor: float) -> float:
    """RMS per-frame displacement (m/frame) of the moving shape points of ``episodes``.

    The shapes are the only matter with known velocities in inferred data; static
    shapes are left out so they do not dilute the scale. ``floor`` guards scenes where
    nothing moves.
    """
    sq, n = 0.0, 0
    for ep in episodes:
        d = np.diff(ep.shapes.astype(np.float64), axis=0)            # (T-1, S, 3)
        if d.size == 0:
            continue
        moving = np.abs(d).max(axis=(0, 2)) > 0                        # (S,)
        if moving.any():
            dm = d[:, moving]
            sq += float((dm ** 2).sum())
            n += dm.shape[0] * dm.shape[1]
    return max(float(np.sqrt(sq / n)) if n else 0.0, floor)


def acceleration_rms(episodes: Sequence[EpisodeClouds], floor: float) -> float:
    """RMS per-step acceleration |x_{t+1} - 2 x_t + x_{t-1}| (m/step^2) of ``episodes``.

    With correspondence (the simulator's particles) it is the free matter's own; without
    (inferred clouds) the moving shape points', as for ``velocity_scale``. ``floor``
    guards data where nothing accelerates.
    """
    sq, n = 0.0, 0
    for ep in episodes:
        if ep.correspondence:
            x = np.stack([f[0] for f in ep.frames]).astype(np.float64)   # (T, K, 3), same particles
        else:
            x = ep.shapes.astype(np.float64)                             # (T, S, 3)
            x = x[:, np.abs(np.diff(x, axis=0)).max(axis=(0, 2)) > 0] if len(x) > 1 else x[:, :0]
        if len(x) < 3 or x.shape[1] == 0:
            continue
        a = x[2:] - 2 * x[1:-1] + x[:-2]
        sq += float((a ** 2).sum())
        n += a.shape[0] * a.shape[1]
    return max(float(np.sqrt(sq / n)) if n else 0.0, floor)


def stratified_subset(names: Sequence[str], n: int) -> list[str]:
    """The first ``n`` of ``names`` (episode names ``<setting>_<index>``) taken round-robin
    over the settings in sorted order, each setting's episodes by ascending name; the
    subsets are nested (``stratified_subset(names, n)`` starts every larger one)."""
    groups: dict[str, list[str]] = {}
    for name in sorted(names):
        groups.setdefault(name.rsplit("_", 1)[0], []).append(name)
    order = [group[i] for i in range(max(map(len, groups.values()), default=0))
             for group in groups.values() if i < len(group)]
    return order[:n]


class PointCloudDataModule(L.LightningDataModule):
    """Serves rollout windows of the train / val / test splits.

    Args:
        index: the dataset. points_dir: folder of inferred clouds (``<episode>.h5``);
        unused for ``source="particles"``. classes/materials: dataset classes and the
        scene's free materials. n_history, horizon: n_s and H of training samples;
        val_horizon: H of validation samples (default ``horizon``). start_stride:
        spacing of start frames t0 (thins an epoch). shape_spacing: voxel thinning of
        shape points, metres. max_particles: cap on particles for ``source="particles"``.
        burn_in: every window starts at frame 0 and warms up to its t0 without a loss
        (module docstring); validation windows too, so the validation loss measures the
        rollouts the evaluation makes. observed_windows: with burn_in and
        source="particles", training also gets every window from the simulator's
        state at its t0 (module docstring). frame_stride: s, the frames one model step spans
        (episodes keep frames 0, s, 2s, ...; horizons count model steps). rotate_z: turn
        every training window by a random angle about the vertical through the centre of
        the scene's bounds (module docstring); validation and test windows stay as stored.
        train_episodes: train on this many of the training episodes (``stratified_subset``;
        None: all of them).
    When the dataset has no validation episodes the training episodes validate (logged).
    """

    def __init__(self, index: DatasetIndex, points_dir: Path | None, classes: Sequence[str],
                 materials: Sequence[str], n_history: int, horizon: int, batch_size: int,
                 shape_spacing: float, source: str = "inferred", val_horizon: int | None = None,
                 start_stride: int = 1, max_particles: int | None = None, num_workers: int = 0, seed: int = 0,
                 burn_in: bool = False, frame_stride: int = 1, observed_windows: bool = False,
                 rotate_z: bool = False, train_episodes: int | None = None):
        super().__init__()
        if source not in SOURCES:
            raise ValueError(f"source={source!r}; allowed: {' | '.join(SOURCES)}")
        if observed_windows and (not burn_in or source != "particles"):
            raise ValueError(f"dynamics.data.observed_windows=true needs dynamics.data.burn_in=true and "
                             f"source=particles (an observed history needs correspondence); got "
                             f"burn_in={burn_in}, source={source!r}")
        self.index, self.points_dir = index, (Path(points_dir) if points_dir else None)
        self.classes, self.materials = list(classes), list(materials)
        self.n_history, self.horizon = int(n_history), int(horizon)
        self.val_horizon = int(val_horizon or horizon)
        self.batch_size, self.start_stride = int(batch_size), int(start_stride)
        self.shape_spacing, self.source = float(shape_spacing), source
        self.max_particles, self.num_workers, self.seed = max_particles, int(num_workers), int(seed)
        self.burn_in, self.frame_stride = bool(burn_in), int(frame_stride)
        self.observed_windows = bool(observed_windows)
        self.rotate_z = bool(rotate_z)
        self.train_episodes = None if train_episodes is None else int(train_episodes)
        self._cache: dict[str, list[EpisodeClouds]] = {}

    def episodes(self, split: str) -> list[EpisodeClouds]:
        """The split's episodes, loaded once."""
        if split not in self._cache:
            out = []
            paths = self.index.episode_paths(split)
            if split == "train" and self.train_episodes is not None:
                paths = self._train_subset(paths)
            for path in paths:
                pts = self.points_dir / f"{path.stem}.h5" if self.points_dir else None
                if pts is not None and not pts.exists():
                    raise CorruptEpisodeError(f"inferred point clouds missing for episode {path.stem}: {pts}")
                out.append(load_episode_clouds(path, pts, self.classes, self.materials, self.index.shapes,
                                               self.shape_spacing, self.source, self.max_particles,
                                               self.seed, self.frame_stride))
            self._cache[split] = out
        return self._cache[split]

    def _train_subset(self, paths: list[Path]) -> list[Path]:
        """``train_episodes`` of the training split's ``paths``; an error naming the key when
        the split holds fewer."""
        n = self.train_episodes
        if n < 1 or n > len(paths):
            raise ValueError(f"dynamics.data.train_episodes={n}; allowed: 1 .. {len(paths)} (the training "
                             f"episodes of {self.index.root}) or null (all)")
        chosen = set(stratified_subset([p.stem for p in paths], n))
        log.info("training on %d of %d training episodes: %s", n, len(paths), ", ".join(sorted(chosen)))
        return [p for p in paths if p.stem in chosen]

    def val_episodes(self) -> list[EpisodeClouds]:
        val = self.episodes("val")
        if not val:
            log.warning("dataset has no validation episodes: validating on the training episodes")
            return self.episodes("train")
        return val

    def setup(self, stage: str | None = None) -> None:
        self.episodes("train")
        if not self.episodes("train"):
            raise CorruptEpisodeError(f"dataset {self.index.root} has no training episodes")

    def _pivot(self) -> tuple[float, float]:
        """(x, y) of the bounds' centre: the vertical the training windows turn about."""
        bounds = self.index.meta.get("bounds_m") if self.index is not None else None
        if not bounds:
            return (0.0, 0.0)
        lo, hi = np.asarray(bounds[0], dtype=float), np.asarray(bounds[1], dtype=float)
        return (float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2)

    def _windows(self, episodes, horizon: int, observed_windows: bool = False,
                 rotate_z: bool = False) -> RolloutWindows:
        """The episodes' rollout windows; a clear error when there are none."""
        ds = RolloutWindows(episodes, self.n_history, horizon, self.start_stride, self.burn_in, observed_windows,
                            rotate_z=rotate_z, pivot=self._pivot() if rotate_z else (0.0, 0.0))
        if len(ds) == 0:
            frames = [e.n_frames for e in episodes]
            what = f"no {horizon}-step rollout windows with points at their start (frames: {frames}; " \
                   f"points per episode: {[sum(len(p) for p, _ in e.frames) for e in episodes]}): "
            if all(n <= horizon for n in frames):
                raise CorruptEpisodeError(what + f"the episodes are too short for dynamics.data.horizon={horizon}")
            if self.source == "inferred":
                raise CorruptEpisodeError(what + "the inferred clouds hold no free-material points — train "
                                          "perception longer or lower perception.readout.threshold, then rerun "
                                          "stage=points")
            raise CorruptEpisodeError(what + "the episodes hold no particles of the scene's materials")
        return ds

    def _loader(self, ds: RolloutWindows, shuffle: bool) -> DataLoader:
        if ds.burn_in:
            batches = SameStartBatches(SequentialSampler(ds), self.batch_size, t0s=ds.warmups,
                                       shuffle=shuffle, seed=self.seed)
            return DataLoader(ds, batch_sampler=batches, collate_fn=collate_rollouts, num_workers=self.num_workers)
        g = torch.Generator().manual_seed(self.seed)
        return DataLoader(ds, batch_size=self.batch_size, shuffle=shuffle, collate_fn=collate_rollouts,
                          num_workers=self.num_workers, generator=g if shuffle else None)

    def train_dataloader(self) -> DataLoader:
        return self._loader(self._windows(self.episodes("train"), self.horizon, self.observed_windows,
                                          self.rotate_z), shuffle=True)

    def val_dataloader(self) -> DataLoader:
        ds = RolloutWindows(self.val_episodes(), self.n_history, self.val_horizon, self.start_stride, self.burn_in)
        if not len(ds):
            log.warning("no validation windows with points: validating on the training episodes")
            ds = self._windows(self.episodes("train"), self.val_horizon)
        return self._loader(ds, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self._windows(self.episodes("test"), self.val_horizon), shuffle=False)
