"""Point read-out on fields of known occupancy: spheres seen by a real camera rig."""

import math

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from torch import nn

from intphys.perception.views import SourceViews
from intphys.points.extract import (Grid, PointExtractor, farthest_point_subsample, fps_count, isolated,
                                    occupancy_from_density)
from intphys.shared.cameras import camera_centres, camera_rig, pixel_grid, pixel_rays

CAMS = OmegaConf.create({"target_m": [0.0, 0.0, 0.1], "radius_m": 1.0, "elevations_deg": [20, 45, 20, 45, 20, 75],
                         "azimuths_deg": [0, 60, 120, 180, 240, 300], "fov_deg": 40})
RES = 64
# (centre, radius, class id): class 2 sits beside class 1, 3 cm (2.4 voxels) apart.
SPHERES = [((0.0, 0.0, 0.1), 0.08, 1), ((0.16, 0.0, 0.1), 0.05, 2)]


class SphereField(nn.Module):
    """Density ``sigma`` inside the spheres, 0 outside; ignores the views."""

    def __init__(self, sigma=1e4, spheres=SPHERES):
        super().__init__()
        self.sigma, self.spheres = sigma, spheres

    def density(self, x, views):
        inside = torch.zeros(x.shape[:-1], dtype=torch.bool)
        for c, r, _ in self.spheres:
            inside |= (x - torch.tensor(c)).norm(dim=-1) < r
        return inside.float() * self.sigma


def rig():
    K, E = camera_rig(CAMS, 6, RES)
    return torch.tensor(K, dtype=torch.float32), torch.tensor(E, dtype=torch.float32)


def sphere_masks(K, E, spheres=SPHERES):
    """Masks (V, H, W): class of the nearest sphere each pixel's ray hits (ray casting)."""
    o, d = pixel_rays(K, E, pixel_grid(RES, RES).expand(len(K), -1, -1))   # (V, HW, 3)
    best = torch.full(o.shape[:-1], float("inf"))
    cls = torch.zeros(o.shape[:-1], dtype=torch.long)
    for c, r, k in spheres:
        oc = o - torch.tensor(c)
        b = (oc * d).sum(-1)
        disc = b ** 2 - (oc ** 2).sum(-1) + r ** 2
        t = -b - disc.clamp(min=0).sqrt()
        hit = (disc > 0) & (t > 0) & (t < best)
        best = torch.where(hit, t, best)
        cls = torch.where(hit, torch.full_like(cls, k), cls)
    return cls.view(len(K), RES, RES)


def extractor(**kw):
    args = dict(grid=Grid((0.05, 0.0, 0.1), 0.4, 32), classes=(1, 2), n_classes=3, fps_ratio=1.0)
    return PointExtractor(**{**args, **kw})


def run(ex, field):
    from intphys.points.extract import Projection

    K, E = rig()
    masks = sphere_masks(K, E)
    views = SourceViews(torch.zeros(1, 6, 1, 1, 1), K[None], E[None], (RES, RES))
    proj = Projection.of(ex.points, K, E, (RES, RES))
    return ex.frame(field, views, masks, proj, camera_centres(E))


def inside_counts(grid):
    pts = grid.points()
    return [int(((pts - torch.tensor(c)).norm(dim=-1) < r).sum()) for c, r, _ in SPHERES]


def test_sphere_points_inside_labelled_and_complete():
    ex = extractor()
    out = run(ex, SphereField())
    assert out.points.shape[1] == 3 and out.points.dtype == np.float32 and out.class_id.dtype == np.uint8
    expected = inside_counts(ex.grid)
    assert len(out.points) <= sum(expected)
    for (c, r, k), n in zip(SPHERES, expected):
        sel = out.class_id == k
        dist = np.linalg.norm(out.points[sel] - np.array(c), axis=-1)
        assert (dist < r).all()                           # every point lies inside its sphere
        # ... and (almost) none of it is missing: interior voxels seen by no view are
        # voted on by every view, and a few next to the other sphere vote its way.
        assert sel.sum() >= 0.99 * n
    # Carving skipped most of the grid without changing anything.
    assert out.stats["carved"] < 0.2 * out.stats["grid"]


def test_carving_changes_nothing_but_the_work():
    a, b = run(extractor(carve=True), SphereField()), run(extractor(carve=False), SphereField())
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.class_id, b.class_id)


def test_fps_keeps_the_requested_fraction_per_class():
    ex = extractor(fps_ratio=0.1)
    out = run(ex, SphereField())
    dense = run(extractor(), SphereField())
    for _, _, k in SPHERES:
        assert (out.class_id == k).sum() == round(0.1 * (dense.class_id == k).sum())
        assert (dense.dense[1] == k).sum() == (dense.class_id == k).sum()   # before FPS: all of them
    pts = np.random.default_rng(0).random((5000, 3))
    idx = farthest_point_subsample(pts, 0.05)
    assert len(idx) == 250 == fps_count(5000, 0.05) and len(np.unique(idx)) == 250
    # FPS spreads out: its minimum pairwise gap beats a random subset's.
    gap = lambda p: np.sort(np.linalg.norm(p[:, None] - p[None], axis=-1), axis=1)[:, 1].min()  # noqa: E731
    assert gap(pts[idx]) > gap(pts[np.random.default_rng(1).choice(5000, 250, replace=False)])
    assert fps_count(0, 0.1) == 0 and fps_count(3, 0.1) == 1 and len(farthest_point_subsample(pts[:3], 0.1)) == 1


def test_threshold_on_occupancy_of_one_voxel():
    ex = extractor()
    v = ex.grid.voxel
    sigma_99 = -math.log(0.01) / v                        # occupancy exactly 0.99
    assert occupancy_from_density(torch.tensor(sigma_99), v).item() == pytest.approx(0.99, abs=1e-6)
    assert len(run(ex, SphereField(sigma=0.98 * sigma_99)).points) == 0
    assert len(run(ex, SphereField(sigma=1.02 * sigma_99)).points) > 0


def test_empty_field_gives_an_empty_cloud():
    out = run(extractor(), SphereField(sigma=0.0))
    assert out.points.shape == (0, 3) and out.class_id.shape == (0,) and out.stats["kept"] == 0


@pytest.mark.parametrize("grid", [Grid((0.0, 0.0, 0.15), 0.4, 32), Grid((0.0, 0.0, 0.09), 0.18, 16)])
def test_occluded_points_take_the_class_they_belong_to(grid):
    # A small sphere (class 2) above a big one (class 1): in the top views it covers part
    # of the big one, but points of the big sphere keep class 1 — also when the small
    # sphere lies outside the read-out grid (second case), where only the hull sees it.
    spheres = [((0.0, 0.0, 0.1), 0.08, 1), ((0.0, 0.0, 0.25), 0.05, 2)]
    ex = extractor(grid=grid)
    K, E = rig()
    from intphys.points.extract import Projection

    masks = sphere_masks(K, E, spheres)
    views = SourceViews(torch.zeros(1, 6, 1, 1, 1), K[None], E[None], (RES, RES))
    out = ex.frame(SphereField(spheres=spheres), views, masks, Projection.of(ex.points, K, E, (RES, RES)),
                   camera_centres(E))
    for c, r, k in spheres:
        near = np.linalg.norm(out.points - np.array(c), axis=-1) < r
        if near.any():
            assert (out.class_id[near] == k).mean() > 0.97
    assert (out.class_id == 1).sum() > 100


def test_points_inside_one_image_only_are_carved_with_min_views_2():
    from intphys.points.extract import Projection, carve

    # Three grid points, two views, all-foreground masks: point 0 is inside both images,
    # point 1 inside view 0 only (a one-silhouette cone), point 2 in none.
    proj = Projection(pix=torch.zeros(2, 3, dtype=torch.long),
                      inside=torch.tensor([[True, True, False], [True, False, False]]))
    masks = torch.ones(2, 4, 4, dtype=torch.long)
    assert carve(proj, masks, 0, min_views=1).tolist() == [True, True, False]
    assert carve(proj, masks, 0, min_views=2).tolist() == [True, False, False]
    masks[1] = 0                                     # view 1 sees background at pixel 0
    assert carve(proj, masks, 0, min_views=1).tolist() == [False, True, False]


def test_pixels_of_a_see_through_class_carve_like_background():
    from intphys.points.extract import Projection, carve

    # Two grid points, one view: point 0 lands on a glass pixel (class 3: the renderer
    # found nothing behind the glass), point 1 on liquid (class 1) seen through it.
    proj = Projection(pix=torch.tensor([[0, 1]]), inside=torch.tensor([[True, True]]))
    masks = torch.tensor([[[3, 1]]])
    assert carve(proj, masks, 0).tolist() == [True, True]
    assert carve(proj, masks, 0, see_through=(3,)).tolist() == [False, True]
    assert carve(proj, masks, 0, see_through=(2,)).tolist() == [True, True]     # another class: no effect


def test_see_through_carving_removes_matter_seen_only_as_glass_and_keeps_the_rest():
    """A dense blob the views see as glass (class 2, nothing behind it) beside a liquid
    sphere (class 1): read as a glass-labelled cloud by default, carved away entirely
    when class 2 is see-through; the liquid's points do not change."""
    from intphys.points.extract import Projection

    liquid_sphere, blob = SPHERES
    K, E = rig()
    # As the renderer labels glass: the liquid wherever a ray reaches it (through the glass
    # or not), the glass class only where the ray meets nothing else.
    liquid_masks, blob_masks = sphere_masks(K, E, [liquid_sphere]), sphere_masks(K, E, [blob])
    masks = torch.where(liquid_masks > 0, liquid_masks, blob_masks)
    views = SourceViews(torch.zeros(1, 6, 1, 1, 1), K[None], E[None], (RES, RES))

    def read(ex):
        return ex.frame(SphereField(), views, masks, Projection.of(ex.points, K, E, (RES, RES)), camera_centres(E))

    plain, glass = read(extractor()), read(extractor(see_through=(2,)))
    def in_sphere(points, sphere):
        return np.linalg.norm(points - np.array(sphere[0]), axis=-1) < sphere[1]

    assert in_sphere(plain.points, blob).sum() > 20 and in_sphere(glass.points, blob).sum() == 0
    plain_liquid, glass_liquid = plain.points[plain.class_id == 1], glass.points[glass.class_id == 1]
    # By default some of the blob's voxels take the liquid's label (every view that sees
    # them shows the liquid "through the glass"): the false liquid this option removes.
    assert in_sphere(plain_liquid, blob).any()
    assert in_sphere(glass_liquid, liquid_sphere).all()
    # The liquid's own voxels stay, but for a few on its rim whose pixel (64 x 64) shows
    # only the blob.
    true_liquid = {tuple(p) for p in plain_liquid[in_sphere(plain_liquid, liquid_sphere)]}
    assert {tuple(p) for p in glass_liquid} <= true_liquid and len(glass_liquid) >= 0.99 * len(true_liquid)


def test_see_through_glass_picks_the_scenarios_translucent_classes():
    from intphys.points.stage import see_through_classes

    classes = ["background", "fluid", "source_container", "target_container"]
    cfg = OmegaConf.create({"perception": {"readout": {"see_through_glass": True}},
                            "scenario": {"render": {"opacity": {"source_container": 0.4, "target_container": 1.0}}}})
    assert see_through_classes(cfg, classes) == (2,)          # an opacity of 1 is opaque
    cfg.perception.readout.see_through_glass = False
    assert see_through_classes(cfg, classes) == ()
    cfg.perception.readout.see_through_glass = True
    cfg.scenario.render = None                                 # no translucent class (GranularPush)
    assert see_through_classes(cfg, classes) == ()


def test_isolated_voxels_are_the_ones_without_enough_same_class_neighbours():
    """A 3x3x3 block of class 1 (corner voxels: 7 neighbours, centre: 26), one stray
    voxel of class 1 two cells away, and a class-2 voxel touching the block (no class-2
    neighbour: isolated, whatever class-1 voxels surround it)."""
    n = 10
    block = [(i, j, k) for i in range(2, 5) for j in range(2, 5) for k in range(2, 5)]
    cells = block + [(7, 7, 7), (5, 3, 3)]
    labels = np.array([1] * 27 + [1, 2])
    flat = np.ravel_multi_index(np.array(cells).T, (n, n, n))
    assert not isolated(flat, labels, n, 0).any()
    one = isolated(flat, labels, n, 1)
    assert one.tolist() == [False] * 27 + [True, True]
    seven, eight = isolated(flat, labels, n, 7), isolated(flat, labels, n, 8)
    assert not seven[:27].any()
    corners = [c in {(a, b, d) for a in (2, 4) for b in (2, 4) for d in (2, 4)} for c in block]
    assert eight[:27].tolist() == corners and eight[27:].all()
    edge = np.ravel_multi_index(np.array([(0, 0, 0), (0, 0, 1)]).T, (n, n, n))   # at the grid's border
    assert not isolated(edge, np.array([1, 1]), n, 1).any()


def test_min_neighbours_drops_a_stray_voxel_and_keeps_the_bodies():
    """A speck of class 1 (one voxel, seen by the masks) 8 cm above its sphere
    survives the read-out, and FPS would keep it at any share; with ``min_neighbours=3``
    it is gone and the spheres keep (nearly) all their points."""
    speck = ((0.00625, 0.00625, 0.25625), 0.011, 1)     # on a voxel centre; the next centres are 1.25 cm away
    spheres = [*SPHERES, speck]
    from intphys.points.extract import Projection

    def read(ex):
        K, E = rig()
        masks = sphere_masks(K, E, spheres)
        views = SourceViews(torch.zeros(1, 6, 1, 1, 1), K[None], E[None], (RES, RES))
        return ex.frame(SphereField(spheres=spheres), views, masks, Projection.of(ex.points, K, E, (RES, RES)),
                        camera_centres(E))

    def near_speck(out):
        return int((np.linalg.norm(out.points - np.array(speck[0]), axis=-1) < 0.03).sum())

    plain, cleaned = read(extractor()), read(extractor(min_neighbours=3))
    assert near_speck(plain) >= 1 and plain.stats["isolated"] == 0
    assert near_speck(cleaned) == 0 and cleaned.stats["isolated"] >= 1
    for k in (1, 2):
        assert (cleaned.class_id == k).sum() >= 0.98 * ((plain.class_id == k).sum() - (k == 1) * near_speck(plain))
    assert near_speck(read(extractor(fps_ratio=0.05))) >= 1        # FPS alone keeps the stray point
