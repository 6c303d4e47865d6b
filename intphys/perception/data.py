"""Multi-view frames as training data for the perception NeRF.

One item is one frame of one episode: its source views (images + cameras) and a batch
of rays with the true colour and foreground flag of their pixels. Splits are the
dataset's (``train`` for fitting, ``val`` for validation and LR scheduling).

Training items draw ``n_source`` random source views and rays from every view (a
``fg_fraction`` of them on foreground pixels, the rest anywhere), so the silhouettes
of all views shape the density. Validation items are deterministic: the held-out
view is ``index % V`` and the other views are the sources; rays come only from the
held-out view, so validation PSNR measures novel-view quality.

Glossary: T frames, V views, Vs source views, R rays per frame, H x W image size.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import h5py
import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, RandomSampler

from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import open_episode

log = logging.getLogger(__name__)


@dataclass
class FrameRef:
    episode: int       # index into FrameStore.paths
    t: int


class FrameStore:
    """Images, masks and cameras of a list of episodes, in memory or read per frame.

    ``preload=True`` keeps every frame's uint8 images and masks in memory (small data);
    otherwise each worker keeps its files open and reads one frame chunk at a time.
    """

    def __init__(self, paths: list[Path], preload: bool):
        self.paths = [Path(p) for p in paths]
        self.preload = preload
        self.K, self.E, self.n_frames = [], [], []
        self._images, self._masks = [], []
        self._files: dict[int, h5py.File] = {}
        for p in self.paths:
            with open_episode(p) as f:
                self.K.append(f["cameras/intrinsics"][()].astype(np.float32))
                self.E.append(f["cameras/extrinsics"][()].astype(np.float32))
                self.n_frames.append(int(f["images"].shape[0]))
                if preload:
                    self._images.append(f["images"][()])
                    self._masks.append(f["masks"][()])
                self.image_shape = tuple(f["images"].shape[1:4])   # (V, H, W)

    def frames(self, stride: int = 1) -> list[FrameRef]:
        return [FrameRef(e, t) for e, n in enumerate(self.n_frames) for t in range(0, n, stride)]

    def frame(self, ref: FrameRef) -> tuple[np.ndarray, np.ndarray]:
        """images (V, H, W, 3) uint8, masks (V, H, W) uint8 of one frame."""
        if self.preload:
            return self._images[ref.episode][ref.t], self._masks[ref.episode][ref.t]
        f = self._files.get(ref.episode)
        if f is None:  # opened lazily: h5py handles must not cross worker processes
            f = self._files[ref.episode] = h5py.File(self.paths[ref.episode], "r")
        return f["images"][ref.t], f["masks"][ref.t]

    def origin(self, ref: FrameRef) -> str:
        return f"{self.paths[ref.episode].stem} frame {ref.t}"

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_files"] = {}
        return state


def rays_for_pixels(K: np.ndarray, E: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rays of one camera: K (3, 3), E (4, 4), uv (R, 2) pixel coords -> origins, dirs (R, 3)."""
    d_cam = np.stack([(uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(uv))], -1)
    R, t = E[:3, :3], E[:3, 3]
    d = d_cam @ R  # R^T d for row vectors
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return np.broadcast_to(-R.T @ t, d.shape).astype(np.float32), d.astype(np.float32)


def _to_item(store: FrameStore, ref: FrameRef, src: np.ndarray, views: np.ndarray, pix: np.ndarray) -> dict:
    """Pack one frame: source views ``src`` (Vs,), rays at pixel indices ``pix`` (R,) of ``views`` (R,)."""
    images, masks = store.frame(ref)
    V, H, W = masks.shape
    K, E = store.K[ref.episode], store.E[ref.episode]
    rows, cols = pix // W, pix % W
    uv = np.stack([cols, rows], -1).astype(np.float64) + 0.5
    o = np.empty((len(pix), 3), np.float32)
    d = np.empty((len(pix), 3), np.float32)
    for v in np.unique(views):
        sel = views == v
        o[sel], d[sel] = rays_for_pixels(K[v], E[v], uv[sel])
    return {
        "src_images": torch.from_numpy(images[src]).permute(0, 3, 1, 2).float() / 255.0,   # (Vs, 3, H, W)
        "src_masks": torch.from_numpy(masks[src]),                                         # (Vs, H, W) uint8
        "src_K": torch.from_numpy(K[src]),
        "src_E": torch.from_numpy(E[src]),
        "rays_o": torch.from_numpy(o),
        "rays_d": torch.from_numpy(d),
        "rgb": torch.from_numpy(images[views, rows, cols]).float() / 255.0,               # (R, 3)
        "fg": torch.from_numpy((masks[views, rows, cols] > 0).astype(np.float32)),         # (R,)
        "cls": torch.from_numpy(masks[views, rows, cols].astype(np.int64)),                # (R,) mask class
        "ref": torch.tensor([ref.episode, ref.t]),
    }


def _draw_rays(rng: np.random.Generator, masks: np.ndarray, views: np.ndarray, n: int,
               fg_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """n rays on ``views``: about ``fg_fraction`` on foreground pixels, the rest uniform.

    Returns view (n,) and flat pixel index (n,)."""
    V, H, W = masks.shape
    flat = masks[views].reshape(len(views), -1) > 0
    fg_v, fg_p = np.nonzero(flat)
    n_fg = int(round(n * fg_fraction)) if len(fg_p) else 0
    pick = rng.integers(0, len(fg_p), n_fg) if n_fg else np.zeros(0, np.int64)
    uni_v = rng.integers(0, len(views), n - n_fg)
    uni_p = rng.integers(0, H * W, n - n_fg)
    return (np.concatenate([views[fg_v[pick]], views[uni_v]]),
            np.concatenate([fg_p[pick], uni_p]))


class TrainRays(Dataset):
    """Random source views and rays per frame (fresh draws every epoch)."""

    def __init__(self, store: FrameStore, refs: list[FrameRef], n_source: int, rays: int, fg_fraction: float):
        self.store, self.refs = store, refs
        self.n_source, self.rays, self.fg_fraction = n_source, rays, fg_fraction

    def __len__(self) -> int:
        return len(self.refs)

    def __getitem__(self, i: int) -> dict:
        # torch's RNG: seeded by seed_everything and distinct per DataLoader worker.
        rng = np.random.default_rng(int(torch.randint(0, 2**62, ())))
        ref = self.refs[i]
        _, masks = self.store.frame(ref)
        V = masks.shape[0]
        src = np.sort(rng.choice(V, self.n_source, replace=False))
        views, pix = _draw_rays(rng, masks, np.arange(V), self.rays, self.fg_fraction)
        return _to_item(self.store, ref, src, views, pix)


class HeldOutRays(Dataset):
    """Deterministic validation items: held-out view ``i % V``, the others as sources."""

    def __init__(self, store: FrameStore, refs: list[FrameRef], n_source: int, rays: int, fg_fraction: float,
                 seed: int):
        self.store, self.refs = store, refs
        self.n_source, self.rays, self.fg_fraction, self.seed = n_source, rays, fg_fraction, seed

    def __len__(self) -> int:
        return len(self.refs)

    def split_views(self, i: int, V: int) -> tuple[np.ndarray, int]:
        held = i % V
        others = np.array([v for v in range(V) if v != held])
        # Evenly spread sources among the other views when fewer than V - 1 are used.
        src = others[np.round(np.linspace(0, len(others) - 1, self.n_source)).astype(int)]
        return np.unique(src), held

    def __getitem__(self, i: int) -> dict:
        rng = np.random.default_rng((self.seed, i))
        ref = self.refs[i]
        _, masks = self.store.frame(ref)
        src, held = self.split_views(i, masks.shape[0])
        views, pix = _draw_rays(rng, masks, np.array([held]), self.rays, self.fg_fraction)
        return _to_item(self.store, ref, src, views, pix)

    def full_view(self, i: int) -> dict:
        """Item ``i`` with every pixel of its held-out view as rays (for images), plus hw."""
        ref = self.refs[i]
        _, masks = self.store.frame(ref)
        V, H, W = masks.shape
        src, held = self.split_views(i, V)
        item = _to_item(self.store, ref, src, np.full(H * W, held), np.arange(H * W))
        item["hw"] = (H, W)
        return item


class MultiViewDataModule(L.LightningDataModule):
    """Serves ``TrainRays`` (split ``train``) and ``HeldOutRays`` (split ``val``).

    Args:
        index: the dataset on disk.
        frames_per_batch, rays_per_frame: rays per step = their product (paper 32 x 1024).
        n_source: source views per item (<= V; the read-out later uses all views).
        fg_fraction: share of rays drawn on foreground pixels.
        train_frames_per_epoch: frames drawn per epoch (null: every frame once).
        val_frames: frames validated per epoch, spread evenly over the val episodes.
        val_rays: rays per validation frame (from its held-out view).
        frame_stride: use every k-th frame (neighbouring frames are near-duplicates).
        preload: keep the frames in memory.
    """

    def __init__(self, index: DatasetIndex, frames_per_batch: int = 32, rays_per_frame: int = 1024,
                 n_source: int = 5, fg_fraction: float = 0.5, train_frames_per_epoch: int | None = None,
                 val_frames: int = 16, val_rays: int = 1024, frame_stride: int = 1, preload: bool = False,
                 num_workers: int = 0, seed: int = 0):
        super().__init__()
        self.index = index
        self.frames_per_batch, self.rays_per_frame = frames_per_batch, rays_per_frame
        self.n_source, self.fg_fraction = n_source, fg_fraction
        self.train_frames_per_epoch, self.val_frames, self.val_rays = train_frames_per_epoch, val_frames, val_rays
        self.frame_stride, self.preload, self.num_workers, self.seed = frame_stride, preload, num_workers, seed
        self.train_set: TrainRays | None = None
        self.val_set: HeldOutRays | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.train_set is not None:
            return
        train_paths = self.index.episode_paths("train")
        val_paths = self.index.episode_paths("val")
        if not train_paths:
            raise ValueError(f"dataset {self.index.root} has no training episodes")
        train = FrameStore(train_paths, self.preload)
        V = train.image_shape[0]
        if not 1 <= self.n_source <= V:
            raise ValueError(f"perception.data.n_source={self.n_source}; allowed: 1..{V} (views in the dataset)")
        n_src_val = min(self.n_source, V - 1)
        if V < 2:
            raise ValueError("held-out validation needs at least 2 views")
        if val_paths:
            val = FrameStore(val_paths, self.preload)
        else:  # tiny datasets may have no val episode: validate on held-out views of train frames
            log.warning("dataset %s has no val episodes; validating on held-out views of training frames",
                        self.index.root)
            val = train
        all_val = val.frames()
        pick = np.unique(np.round(np.linspace(0, len(all_val) - 1, min(self.val_frames, len(all_val)))).astype(int))
        self.train_set = TrainRays(train, train.frames(self.frame_stride), self.n_source, self.rays_per_frame,
                                   self.fg_fraction)
        self.val_set = HeldOutRays(val, [all_val[i] for i in pick], n_src_val, self.val_rays, self.fg_fraction,
                                   self.seed)

    @property
    def n_views(self) -> int:
        self.setup()
        return self.train_set.store.image_shape[0]

    def mean_foreground_rgb(self, max_frames: int = 64) -> list[float]:
        """Mean colour of foreground pixels over up to ``max_frames`` training frames
        (the constant prediction validation PSNR is compared against)."""
        self.setup()
        refs = self.train_set.refs
        total, count = np.zeros(3), 0
        for i in np.linspace(0, len(refs) - 1, min(max_frames, len(refs))).astype(int):
            images, masks = self.train_set.store.frame(refs[i])
            fg = masks > 0
            total += images[fg].sum(0)
            count += int(fg.sum())
        return (total / max(count, 1) / 255.0).tolist()

    def origin(self, ref: torch.Tensor, train: bool = True) -> str:
        """Human-readable origin of a batch's ``ref`` rows (episode and frame)."""
        store = (self.train_set if train else self.val_set).store
        return ", ".join(store.origin(FrameRef(int(e), int(t))) for e, t in ref.tolist())

    def train_dataloader(self) -> DataLoader:
        self.setup()
        n = self.train_frames_per_epoch
        sampler = RandomSampler(self.train_set, num_samples=n) if n else RandomSampler(self.train_set)
        return DataLoader(self.train_set, batch_size=self.frames_per_batch, sampler=sampler, drop_last=False,
                          num_workers=self.num_workers, persistent_workers=self.num_workers > 0)

    def val_dataloader(self) -> DataLoader:
        self.setup()
        return DataLoader(self.val_set, batch_size=self.frames_per_batch, shuffle=False,
                          num_workers=self.num_workers, persistent_workers=self.num_workers > 0)

    def preview(self) -> dict:
        """The first validation frame with its whole held-out view, batched (B = 1)."""
        self.setup()
        item = self.val_set.full_view(0)
        hw = item.pop("hw")
        batch = {k: v.unsqueeze(0) for k, v in item.items()}
        batch["hw"] = hw
        return batch
