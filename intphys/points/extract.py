"""From a trained field to labelled point clouds: grid query, threshold, labels, FPS.

Per frame:

1. Grid: ``resolution``^3 cell centres of a cube of edge ``extent`` (metres) at ``centre``;
   voxel size ``s = extent / resolution``.
2. Carving (space carving with the masks): a grid point that projects onto a background
   pixel of any view it falls inside is empty (masks dilated by ``dilate_px`` pixels so
   sub-pixel misalignment never removes a true surface point); points inside fewer than
   ``min_views`` images are empty too (one silhouette alone leaves an unbounded cone).
   With ``see_through`` (the glass-like containers' class ids), a pixel of such a class
   counts as background too: the renderer gives a glass pixel the class of the object
   seen through it when there is one (``intphys.generate.raycast``), so a pixel that
   still shows the glass has no free matter on its ray. This carves the inside of a
   container wherever some view looks through it at nothing, which the field alone
   does not: every view's ray stops at the glass, nothing tells the field the inside is
   empty, and its voxels take the label of the liquid seen through the walls.
   Only the survivors are sent to the field (``carve=True``), in blocks of ``block``
   points under ``torch.inference_mode()``. With ``carve=False`` the field is
   evaluated on the whole grid and the same mask test is applied afterwards: the two
   give identical clouds, carving only skips work.
3. Occupancy from density: ``occ = 1 - exp(-sigma * s)`` — the opacity of one voxel of
   the field's density sigma (per metre), i.e. the alpha the volume renderer would give a
   sample interval of one voxel. Points with ``occ > threshold`` (paper 0.99, i.e.
   ``sigma > -ln(0.01) / s``) are kept.
4. Labels (colour segmentation via the masks): a kept point is *visible* in a view when
   it lies inside that image and no voxel of occupancy > ``occluder_threshold`` (0.99,
   i.e. at least as opaque as the paper's kept voxels, whatever ``threshold`` is) lies
   between it and the camera (marched through the grid). Its class is the majority of
   the mask classes at its pixel over the views where it is visible, or over all views
   it falls inside when none sees it (interiors); ties go to the lower class id.
   Background (0) votes are ignored; points without any vote are dropped. (Measured on
   FluidPour at small scale, opaque containers: visible-first voting gave the fluid a
   precision of 0.91 where plain all-view voting gave 0.33 — in the side views the
   containers cover the fluid.)
4b. Known solids (``free_classes`` and a per-frame ``solid`` mask, ``points.solids``): a
   point labelled as free matter inside a known shape's walls is dropped (unlabelled).
   The known shapes' boxes and states are given (the dynamics model gets the same
   states), and free matter cannot be inside a solid; yet a glass floor seen with the
   liquid above it takes the liquid's label in every view.
5. Isolated voxels (``min_neighbours`` > 0): a labelled point with fewer than
   ``min_neighbours`` points of its own class among its 26 grid neighbours is dropped.
   Farthest point sampling picks the points farthest from the rest first, so a stray
   voxel of a blurred field (a liquid point floating above the container's rim) is kept
   at any FPS share and weighs as much as a point of the bulk.
6. Subsampling: farthest point sampling per class with ``fpsample.bucket_fps_kdline_sampling``
   keeping ``max(1, round(ratio * n))`` of the n points of each class (start index 0, so
   reruns give the same cloud).

Glossary: G grid points, P carved points, K kept points, V views, H x W image size,
M march steps.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from intphys.perception.hull import dilate, hull_test
from intphys.perception.views import SourceViews, encode_views
from intphys.shared.cameras import camera_centres, inside_image, project
from intphys.shared.pointsets import fps_indices

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Grid:
    """Cubic read-out grid: ``resolution`` cells per edge over ``extent`` metres at ``centre``."""

    centre: tuple[float, float, float]
    extent: float
    resolution: int

    @property
    def voxel(self) -> float:
        return self.extent / self.resolution

    @property
    def origin(self) -> np.ndarray:
        """Corner of the cube (the first cell's lower corner)."""
        return np.asarray(self.centre, dtype=np.float64) - self.extent / 2

    def points(self) -> Tensor:
        """Cell centres (G, 3), G = resolution^3, index = (i * n + j) * n + k for (x_i, y_j, z_k)."""
        n = self.resolution
        axis = torch.arange(n, dtype=torch.float64) + 0.5
        ii, jj, kk = torch.meshgrid(axis, axis, axis, indexing="ij")
        ijk = torch.stack([ii, jj, kk], -1).reshape(-1, 3)
        return (torch.from_numpy(self.origin) + ijk * self.voxel).float()

    def contains(self, x: np.ndarray) -> np.ndarray:
        """Bool (N,) for points (N, 3) inside the cube."""
        lo = self.origin
        return np.all((x >= lo) & (x < lo + self.extent), axis=-1)


def occupancy_from_density(sigma: Tensor, voxel: float) -> Tensor:
    """occ = 1 - exp(-sigma * voxel) for density sigma (per metre), computed as -expm1."""
    return -torch.expm1(-sigma.clamp(min=0.0) * voxel)


@dataclass
class Projection:
    """Grid points projected into the (fixed) cameras of one episode.

    pix (V, G) flat pixel index (0 where outside), inside (V, G) bool.
    """

    pix: Tensor
    inside: Tensor

    @classmethod
    def of(cls, points: Tensor, K: Tensor, E: Tensor, hw: tuple[int, int]) -> Projection:
        """points (G, 3), K (V, 3, 3), E (V, 4, 4)."""
        H, W = hw
        uv, z = project(points[None], K[None], E[None])
        uv, z = uv[0], z[0]                                            # (V, G, 2), (V, G)
        inside = inside_image(uv, z, H, W)
        u = uv[..., 0].floor().long().clamp(0, W - 1)
        v = uv[..., 1].floor().long().clamp(0, H - 1)
        return cls(torch.where(inside, v * W + u, torch.zeros_like(u)), inside)


def carve(proj: Projection, masks: Tensor, dilate_px: int, min_views: int = 1,
          see_through: tuple[int, ...] = ()) -> Tensor:
    """Visual-hull test: masks (V, H, W) class ids -> (G,) bool, True where no view sees
    background and at least ``min_views`` views see the point at all (a point inside one
    image only is carved by one silhouette: an unbounded cone). Pixels of the classes
    ``see_through`` (glass-like shapes) count as background: their mask shows the object
    seen through the glass when there is one, so a glass pixel says the ray holds none."""
    fg = masks > 0
    for c in see_through:
        fg &= masks != c
    fg = dilate(fg, dilate_px).flatten(1)                              # (V, H*W)
    seen_fg = torch.gather(fg, 1, proj.pix)                            # (V, G)
    return hull_test(seen_fg, proj.inside, view_dim=0, min_views=min_views)


@torch.inference_mode()
def query_density(field: nn.Module, views: SourceViews, points: Tensor, block: int) -> Tensor:
    """Density (P,) of the field at points (P, 3) for one frame (views with B = 1), in blocks."""
    dev = views.feats.device
    out = [field.density(chunk[None].to(dev), views)[0].float().cpu() for chunk in points.split(block)]
    return torch.cat(out) if out else points.new_zeros(0)


def visibility(kept: Tensor, occ_grid: Tensor, grid: Grid, cams: Tensor, inside: Tensor,
               step: float = 0.75, chunk: int = 4096) -> Tensor:
    """Which views see each kept point unoccluded by occupied voxels of the grid.

    kept (K,) flat grid indices; occ_grid (G,) bool occluders; cams (V, 3) camera
    centres; inside (V, K) bool. Returns visible (V, K) bool.
    """
    n = grid.resolution
    pts = grid.points()[kept]                                          # (K, 3)
    M = int(math.ceil(math.sqrt(3) * n / step))
    s = (torch.arange(1, M + 1, dtype=torch.float32) * step * grid.voxel)   # (M,)
    origin = torch.from_numpy(grid.origin).float()
    occ3 = occ_grid.view(n, n, n)
    out = torch.zeros(len(cams), len(kept), dtype=torch.bool)
    for a in range(0, len(kept), chunk):
        p, own = pts[a:a + chunk], kept[a:a + chunk]
        u = cams[:, None, :] - p[None]                                  # (V, k, 3)
        u = u / u.norm(dim=-1, keepdim=True)
        q = p[None, :, None, :] + u[:, :, None, :] * s[:, None]         # (V, k, M, 3)
        ijk = ((q - origin) / grid.voxel).floor().long()
        in_grid = ((ijk >= 0) & (ijk < n)).all(-1)
        ijk = ijk.clamp(0, n - 1)
        flat = (ijk[..., 0] * n + ijk[..., 1]) * n + ijk[..., 2]
        hit = occ3.view(-1)[flat] & in_grid & (flat != own[None, :, None])
        out[:, a:a + chunk] = ~hit.any(-1)
    return out & inside


def vote_labels(classes_at: Tensor, visible: Tensor, inside: Tensor, n_classes: int) -> Tensor:
    """Majority mask class over the views that see a point; over all views it falls
    inside for points no view sees (interiors).

    classes_at (V, K) mask class at each point's pixel; visible, inside (V, K) bool.
    Returns labels (K,) long, ties to the lower class id, 0 = no vote (dropped).
    """
    seen = visible.any(0, keepdim=True)
    voters = torch.where(seen, visible, inside)                             # (V, K)
    counts = (F.one_hot(classes_at.long(), n_classes) * voters.unsqueeze(-1)).sum(0)   # (K, C)
    counts[:, 0] = 0                                                        # background never wins
    return torch.where(counts.max(-1).values > 0, counts.argmax(-1), torch.zeros_like(counts[:, 0]))


def isolated(flat_index: np.ndarray, labels: np.ndarray, resolution: int, min_neighbours: int) -> np.ndarray:
    """Bool (K,): the points with fewer than ``min_neighbours`` points of the same label
    among their 26 grid neighbours. flat_index (K,) grid indices (``Grid.points``' order),
    labels (K,) class ids. ``min_neighbours`` 0 marks none."""
    out = np.zeros(len(flat_index), bool)
    if min_neighbours <= 0 or len(flat_index) == 0:
        return out
    n = resolution
    ijk = np.stack(np.unravel_index(flat_index, (n, n, n)), axis=1)
    kernel = torch.ones(1, 1, 3, 3, 3)
    kernel[0, 0, 1, 1, 1] = 0.0
    for c in np.unique(labels):
        sel = np.nonzero(labels == c)[0]
        volume = torch.zeros(1, 1, n, n, n)
        i, j, k = (torch.from_numpy(ijk[sel, a]) for a in range(3))
        volume[0, 0, i, j, k] = 1.0
        count = F.conv3d(volume, kernel, padding=1)[0, 0, i, j, k]
        out[sel] = (count < min_neighbours).numpy()
    return out


def fps_count(n: int, ratio: float) -> int:
    """Points FPS keeps of n: max(1, round(ratio * n)), at most n (0 for 0)."""
    return 0 if n == 0 else min(n, max(1, int(round(ratio * n))))


def farthest_point_subsample(points: np.ndarray, ratio: float) -> np.ndarray:
    """Indices of ``fps_count(len(points), ratio)`` farthest points of points (n, 3)."""
    return np.sort(fps_indices(points, fps_count(len(points), ratio)))


@dataclass
class FrameCloud:
    """One frame's read-out: points (K, 3), class_id (K,) uint8, and counters; ``dense``
    holds the labelled points before FPS (points, class_id) for evaluation."""

    points: np.ndarray
    class_id: np.ndarray
    stats: dict = field(default_factory=dict)
    dense: tuple[np.ndarray, np.ndarray] | None = None


@dataclass
class PointExtractor:
    """Grid -> labelled, subsampled cloud for frames of one camera rig.

    Args:
        grid: the read-out grid.
        classes: class ids to produce (non-background classes of the scene).
        n_classes: number of mask classes (background included).
        fps_ratio: FPS keep ratio per class.
        threshold: occupancy threshold (paper 0.99).
        carve: query the field only on the mask-carved grid.
        dilate_px: mask dilation for carving.
        block: points per field call.
        frames_per_encode: frames whose views are encoded in one encoder call.
        occluder_threshold: occupancy from which a voxel hides what lies behind it.
        min_views: views a grid point must fall inside to be kept (carving).
        min_neighbours: same-class grid neighbours (of 26) a labelled point needs to be
            kept (0: keep every point).
        see_through: class ids whose mask pixels carve like background (glass-like
            shapes, step 2).
        free_classes: class ids of the free materials; with a ``solid`` mask, their points
            inside a known solid are dropped (step 4b).
    """

    grid: Grid
    classes: tuple[int, ...]
    n_classes: int
    fps_ratio: float
    threshold: float = 0.99
    carve: bool = True
    dilate_px: int = 1
    block: int = 65536
    frames_per_encode: int = 8
    occluder_threshold: float = 0.99
    min_views: int = 2
    min_neighbours: int = 0
    see_through: tuple[int, ...] = ()
    free_classes: tuple[int, ...] = ()

    def __post_init__(self):
        self.points = self.grid.points()

    def frame(self, field_: nn.Module, views: SourceViews, masks: Tensor, proj: Projection, cams: Tensor,
              solid: np.ndarray | None = None) -> FrameCloud:
        """One frame: views (B = 1, V source views = all views), masks (V, H, W) class ids;
        ``solid (G,)`` bool: grid points inside a known solid (None: no such test)."""
        with torch.inference_mode():
            hull = carve(proj, masks, self.dilate_px, self.min_views, self.see_through)   # (G,)
            if self.carve:
                idx = hull.nonzero()[:, 0]
                occ = occupancy_from_density(query_density(field_, views, self.points[idx], self.block),
                                             self.grid.voxel)
            else:
                occ_all = occupancy_from_density(query_density(field_, views, self.points, self.block),
                                                 self.grid.voxel)
                idx = hull.nonzero()[:, 0]
                occ = occ_all[idx]
            kept = idx[occ > self.threshold]
            stats = {"grid": int(len(self.points)), "carved": int(len(idx)), "occupied": int(len(kept))}
            if len(kept) == 0:
                empty = (np.zeros((0, 3), np.float32), np.zeros(0, np.uint8))
                return FrameCloud(*empty, {**stats, "kept": 0}, dense=empty)
            # Occluders: the carved voxels above occluder_threshold (by default 0.99): with a
            # lower read-out threshold, the faint voxels kept do not hide what lies behind.
            occ_grid = torch.zeros(len(self.points), dtype=torch.bool)
            occ_grid[idx[occ > self.occluder_threshold]] = True
            inside = proj.inside[:, kept]
            vis = visibility(kept, occ_grid, self.grid, cams, inside)
            classes_at = torch.gather(masks.flatten(1), 1, proj.pix[:, kept])   # (V, K)
            pts = self.points[kept].numpy()
            labels = vote_labels(classes_at, vis, inside, self.n_classes).numpy()
        if solid is not None:
            in_solid = np.isin(labels, self.free_classes) & solid[kept.numpy()]
            stats["in_solid"] = int(in_solid.sum())
            labels = np.where(in_solid, 0, labels)  # unlabelled: neither sampled nor in ``dense``
        stray = np.zeros(len(labels), bool)
        voted = np.isin(labels, self.classes)
        stray[voted] = isolated(kept.numpy()[voted], labels[voted], self.grid.resolution, self.min_neighbours)
        stats["isolated"] = int(stray.sum())
        if stray.any():
            labels = np.where(stray, 0, labels)     # as if unlabelled: neither sampled nor in ``dense``
        out_p, out_c = [], []
        for c in self.classes:
            sel = np.nonzero(labels == c)[0]
            keep = sel[farthest_point_subsample(pts[sel], self.fps_ratio)]
            out_p.append(pts[keep])
            out_c.append(np.full(len(keep), c, np.uint8))
        points = np.concatenate(out_p).astype(np.float32)
        labelled = np.isin(labels, self.classes)
        dense = (pts[labelled].astype(np.float32), labels[labelled].astype(np.uint8))
        return FrameCloud(points, np.concatenate(out_c), {**stats, "kept": int(len(points))}, dense=dense)

    def episode(self, encoder: nn.Module, field_: nn.Module, images: np.ndarray, masks: np.ndarray,
                K: np.ndarray, E: np.ndarray, device="cpu", solids: np.ndarray | None = None) -> list[FrameCloud]:
        """All frames of one episode: images (T, V, H, W, 3) uint8, masks (T, V, H, W), K (V, 3, 3),
        E (V, 4, 4); ``solids (T, G)`` bool: grid points inside a known solid per frame (step 4b)."""
        T, V, H, W = masks.shape
        Kt, Et = torch.as_tensor(K, dtype=torch.float32), torch.as_tensor(E, dtype=torch.float32)
        proj = Projection.of(self.points, Kt, Et, (H, W))
        cams = camera_centres(Et)
        out = []
        with torch.inference_mode():
            for a in range(0, T, self.frames_per_encode):
                imgs = torch.from_numpy(images[a:a + self.frames_per_encode]).to(device)
                b = imgs.shape[0]
                imgs = imgs.permute(0, 1, 4, 2, 3).float() / 255.0                    # (b, V, 3, H, W)
                allv = encode_views(encoder, imgs, Kt.to(device).expand(b, -1, -1, -1),
                                    Et.to(device).expand(b, -1, -1, -1))
                for i in range(b):
                    views = SourceViews(allv.feats[i:i + 1], allv.K[i:i + 1], allv.E[i:i + 1], allv.image_hw)
                    out.append(self.frame(field_, views, torch.from_numpy(masks[a + i]).long(), proj, cams,
                                          None if solids is None else solids[a + i]))
        return out
