"""Multi-view RGB, class masks and depth by ray casting (Open3D, CPU).

Particles are drawn as small icospheres, objects as box meshes. Every class gets a
distinct colour with Lambert shading, so the images carry the "colour segmentation"
the paper assumes; the mask gives each pixel's class id (0 = background/table).

Translucent classes (the scenario's ``render.opacity``, e.g. glass-like containers):
opaque containers hide the liquid inside them from every view in most frames, so the
perception could never see it. A pixel whose first hit is translucent shows
``opacity * its shaded colour + (1 - opacity) * what the opaque scene shows behind it``
(one translucent layer: behind the first glass surface only opaque meshes are drawn, not
the far wall nor another container), and its mask is the class seen *through* it when
that is an object (liquid, cube), else the translucent class itself. Depth is that of
the first hit.

Glossary: V views, H x W pixels, N particles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

# RGB per class name; unknown names fall back to grey.
CLASS_COLOURS = {
    "fluid": (40, 110, 230),
    "cube": (220, 60, 50),
    "granular": (215, 175, 90),
    "source_container": (170, 170, 185),
    "target_container": (100, 165, 105),
    "container": (170, 170, 185),
    "pusher": (70, 170, 70),
}
TABLE_COLOUR = np.array([125, 115, 105], dtype=np.float32)
SKY_COLOUR = np.array([255, 255, 255], dtype=np.float32)
LIGHT_DIR = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])

_ICO = o3d.geometry.TriangleMesh.create_icosahedron(radius=1.0)
ICO_V = np.asarray(_ICO.vertices, dtype=np.float32)
ICO_F = np.asarray(_ICO.triangles, dtype=np.int32)
_BOX_V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float32)
_BOX_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int32)


@dataclass
class Mesh:
    """Triangles of one class: vertices (Nv, 3) float32, faces (Nf, 3) int32."""

    class_id: int
    vertices: np.ndarray
    faces: np.ndarray


def spheres_mesh(centres: np.ndarray, radius: float, class_id: int) -> Mesh:
    """One mesh of icospheres of ``radius`` at ``centres`` (N, 3)."""
    n = len(centres)
    v = (centres[:, None, :] + radius * ICO_V[None]).reshape(-1, 3)
    f = (ICO_F[None] + (np.arange(n) * len(ICO_V))[:, None, None]).reshape(-1, 3)
    return Mesh(class_id, v.astype(np.float32), f.astype(np.int32))


def boxes_mesh(centres: np.ndarray, half_sizes: np.ndarray, rotation: np.ndarray, class_id: int) -> Mesh:
    """Boxes given in world coordinates: centres (B, 3), half sizes (B, 3), one rotation (3, 3)."""
    local = _BOX_V[None] * half_sizes[:, None, :]
    v = (local @ rotation.T.astype(np.float32) + centres[:, None, :]).reshape(-1, 3)
    f = (_BOX_F[None] + (np.arange(len(centres)) * 8)[:, None, None]).reshape(-1, 3)
    return Mesh(class_id, v.astype(np.float32), f.astype(np.int32))


def table_mesh(half_extent: float = 2.0) -> Mesh:
    """The table top z = 0 as two triangles (class 0: not an object)."""
    h = half_extent
    v = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], dtype=np.float32)
    return Mesh(0, v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32))


class MultiViewRenderer:
    """Renders RGB (V, H, W, 3) uint8, mask (V, H, W) uint8 and depth (V, H, W) float32.

    Rays of the fixed cameras are computed once; each frame builds one BVH (two when a
    translucent class is in view: the whole scene and its opaque part).
    """

    def __init__(self, K: np.ndarray, E: np.ndarray, width: int, height: int, class_names: list[str],
                 opacity: dict[str, float] | None = None):
        self.K, self.E, self.W, self.H = K, E, width, height
        opacity = dict(opacity or {})
        unknown = sorted(set(opacity) - set(class_names[1:]))
        if unknown:
            raise ValueError(f"render.opacity names {unknown}; allowed: the scene's classes {class_names[1:]}")
        bad = {k: v for k, v in opacity.items() if not 0.0 < float(v) <= 1.0}
        if bad:
            raise ValueError(f"render.opacity values {bad}; allowed: numbers in (0, 1]")
        # Per class id: opacity in (0, 1]; 1 = opaque (the default for every class).
        self.opacity = np.ones(len(class_names), dtype=np.float32)
        for name, a in opacity.items():
            self.opacity[class_names.index(name)] = float(a)
        rays = []
        for k, e in zip(K, E):
            rays.append(o3d.t.geometry.RaycastingScene.create_rays_pinhole(
                intrinsic_matrix=o3d.core.Tensor(k), extrinsic_matrix=o3d.core.Tensor(e),
                width_px=width, height_px=height).numpy())
        self.rays = np.stack(rays).astype(np.float32)  # (V, H, W, 6)
        self.colours = np.array([TABLE_COLOUR] + [CLASS_COLOURS.get(c, (150, 150, 150)) for c in class_names[1:]],
                                dtype=np.float32)
        self.table = table_mesh()

    def _cast(self, meshes: list[Mesh]) -> dict[str, np.ndarray]:
        """First hits of all rays against ``meshes`` (+ the table): class (V, H, W) uint8
        (0 for a miss), points (V, H, W, 3) (the ray origin for a miss), normals
        (V, H, W, 3), table and miss (V, H, W) bool."""
        scene = o3d.t.geometry.RaycastingScene()
        geom_class = []
        for m in [self.table, *meshes]:
            if len(m.faces) == 0:
                continue
            scene.add_triangles(o3d.core.Tensor(m.vertices), o3d.core.Tensor(m.faces.astype(np.uint32)))
            geom_class.append(m.class_id)
        geom_class = np.array(geom_class + [0], dtype=np.uint8)  # last entry: miss
        hit = scene.cast_rays(o3d.core.Tensor(self.rays), nthreads=0)
        t = hit["t_hit"].numpy()
        gid = hit["geometry_ids"].numpy().astype(np.int64)
        miss = ~np.isfinite(t)
        gid = np.where(miss, len(geom_class) - 1, gid)
        points = self.rays[..., :3] + np.where(miss, 0, t)[..., None] * self.rays[..., 3:]
        return {"class": geom_class[gid], "points": points, "table": (gid == 0) & ~miss,
                "normals": hit["primitive_normals"].numpy(), "miss": miss}

    def _shade(self, hit: dict[str, np.ndarray]) -> np.ndarray:
        """Colour (V, H, W, 3) float of first hits: class colour, Lambert shading, table checker."""
        d = self.rays[..., 3:]
        # Lambert shading with a two-sided normal (faces of icospheres/boxes point outwards).
        n = hit["normals"] * np.where((hit["normals"] * d).sum(-1, keepdims=True) > 0, -1.0, 1.0)
        shade = 0.45 + 0.55 * np.clip(n @ LIGHT_DIR, 0.0, 1.0)
        base = self.colours[hit["class"]]
        # A faint checker on the table gives the NeRF texture to triangulate against.
        pts = hit["points"]
        checker = ((np.floor(pts[..., 0] / 0.05) + np.floor(pts[..., 1] / 0.05)) % 2) * 18.0
        base = np.where(hit["table"][..., None], base + checker[..., None], base)
        return np.where(hit["miss"][..., None], SKY_COLOUR, base * shade[..., None])

    def render(self, meshes: list[Mesh]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One frame: rgb (V, H, W, 3) uint8, mask (V, H, W) uint8, depth (V, H, W) float32."""
        first = self._cast(meshes)
        rgb, mask = self._shade(first), first["class"]
        alpha = self.opacity[mask]                                        # (V, H, W)
        see_through = alpha < 1.0
        if see_through.any():
            behind = self._cast([m for m in meshes if self.opacity[m.class_id] >= 1.0])
            rgb = np.where(see_through[..., None],
                           alpha[..., None] * rgb + (1.0 - alpha[..., None]) * self._shade(behind), rgb)
            # Objects seen through the glass keep their class; the table behind it does not.
            mask = np.where(see_through & (behind["class"] > 0), behind["class"], mask)
        cam_z = np.einsum("vj,vhwj->vhw", self.E[:, 2, :3], first["points"]) + self.E[:, None, None, 2, 3]
        depth = np.where(first["miss"], 0.0, cam_z).astype(np.float32)
        return np.clip(rgb, 0, 255).astype(np.uint8), mask, depth
