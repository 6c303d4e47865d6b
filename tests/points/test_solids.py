"""Known solids in the read-out: which grid points lie inside a known shape's walls, and
the free-matter points the extractor drops there (``perception.readout.carve_known_solids``)."""

import numpy as np
import pytest
import torch

from intphys.generate.geometry import open_container_boxes, quat_to_matrix, quat_y
from intphys.generate.scenes import particle_size
from intphys.perception.views import SourceViews
from intphys.points.extract import Projection
from intphys.generate.geometry import inside_boxes
from intphys.points.solids import shape_boxes, solid_masks
from intphys.shared.cameras import camera_centres

from .test_extract import RES, SphereField, extractor, rig, sphere_masks

# A container 0.2 x 0.2 x 0.1 m inside, walls 0.02 m, its inner volume centred at the origin.
BOXES = open_container_boxes((0.2, 0.2, 0.1), 0.02)
UPRIGHT = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def test_points_in_the_walls_and_floor_are_inside_and_the_hollow_is_not():
    pts = np.array([[0.0, 0.0, -0.06],     # in the floor (inner floor at -0.05, bottom at -0.07)
                    [0.0, 0.0, -0.04],     # just above the inner floor: the hollow
                    [0.11, 0.0, 0.0],      # in the +x wall (inner face at 0.10, outer at 0.12)
                    [0.0, 0.0, 0.0],       # the centre of the hollow
                    [0.13, 0.0, 0.0],      # outside the +x wall
                    [0.0, 0.0, -0.08]])    # under the floor
    assert inside_boxes(pts, BOXES, UPRIGHT).tolist() == [True, False, True, False, False, False]


def test_the_pose_moves_and_turns_the_solids():
    """Tilted 90 degrees about y and lifted 1 m: a point of the floor follows the pose
    (world = t + R local); the floor's old place and the hollow's centre are not solid."""
    pose = np.concatenate([[0.0, 0.0, 1.0], quat_y(np.array(np.pi / 2))])
    local_floor = np.array([0.0, 0.0, -0.06])
    world = pose[:3] + quat_to_matrix(pose[3:]) @ local_floor
    assert abs(world[0]) > 0.05 and abs(world[2] - 1.0) < 1e-9              # the floor now stands sideways
    assert inside_boxes(world[None], BOXES, pose).tolist() == [True]
    assert inside_boxes(np.array([[0.0, 0.0, 1.0]]), BOXES, pose).tolist() == [False]   # the hollow's centre
    assert inside_boxes(local_floor[None], BOXES, pose).tolist() == [False]             # the old place


def test_solid_masks_follow_each_frame_and_name_a_shape_without_poses():
    pts = np.array([[0.0, 0.0, -0.06], [0.0, 0.0, 0.94]])
    poses = np.stack([UPRIGHT, UPRIGHT.copy()])
    poses[1, 2] = 1.0                                           # frame 1: the container lifted 1 m
    masks = solid_masks(pts, {"cup": BOXES}, {"cup": poses})
    assert masks.tolist() == [[True, False], [False, True]]
    with pytest.raises(ValueError, match=r"known shapes \['pusher'\] have boxes in the scene but no poses"):
        solid_masks(pts, {"cup": BOXES, "pusher": BOXES[:1]}, {"cup": poses})


def test_shape_boxes_are_the_scenes_own(make_cfg):
    """FluidPour at small scale: two open containers whose walls are max(wall_m, 3 particle
    sizes) thick (4.2 cm: particles of 1.4 cm), as the simulator built them."""
    cfg = make_cfg(["scenario=fluid_pour"])
    boxes = shape_boxes(cfg, "env1")
    assert sorted(boxes) == ["source_container", "target_container"]
    floor = boxes["target_container"][0]
    inner = np.array(cfg.scenario.settings.env1.target) * cfg.scenario.unit_m
    wall = max(cfg.scenario.wall_m, 3 * particle_size(cfg.scale, cfg.scenario.fluid))
    assert wall > cfg.scenario.wall_m                                            # the particles set it here
    np.testing.assert_allclose(2 * floor[1, 2], wall)
    np.testing.assert_allclose(floor[0, 2] + floor[1, 2], -inner[2] / 2)        # its top is the inner floor


def test_the_extractor_drops_free_points_inside_a_solid_and_keeps_the_rest():
    """A solid slab through the lower half of sphere 1 (a free class) and of sphere 2
    (not free): sphere 1 loses exactly its points in the slab, sphere 2 none."""
    K, E = rig()
    masks = sphere_masks(K, E)
    views = SourceViews(torch.zeros(1, 6, 1, 1, 1), K[None], E[None], (RES, RES))
    ex = extractor(free_classes=(1,))
    grid_pts = ex.points.numpy().astype(np.float64)
    solid = grid_pts[:, 2] < 0.1                                 # below the spheres' centres (z = 0.1)
    proj = Projection.of(ex.points, K, E, (RES, RES))
    plain = ex.frame(SphereField(), views, masks, proj, camera_centres(E))
    carved = ex.frame(SphereField(), views, masks, proj, camera_centres(E), solid=solid)
    for cloud in (plain, carved):
        assert len(cloud.points)
    p1, c1 = plain.points[plain.class_id == 1], carved.points[carved.class_id == 1]
    assert (p1[:, 2] < 0.1).sum() > 20 and not (c1[:, 2] < 0.1).any()
    assert {tuple(p) for p in c1} == {tuple(p) for p in p1 if p[2] >= 0.1}
    np.testing.assert_array_equal(carved.points[carved.class_id == 2], plain.points[plain.class_id == 2])
    assert carved.stats["in_solid"] == (p1[:, 2] < 0.1).sum() and "in_solid" not in plain.stats


@pytest.mark.parametrize("scene, free", [("fluid_pour", ["fluid"]), ("fluid_cube_shake", ["fluid", "cube"]),
                                         ("granular_push", ["granular"])])
def test_the_extractor_knows_each_scenes_free_classes(make_cfg, scene, free):
    """The classes of the free materials (a cube's class is ``cube``, its material
    ``rigid``), not the known shapes', are the ones carved out of the solids."""
    from intphys.points.stage import make_extractor

    cfg = make_cfg([f"scenario={scene}"])
    classes = list(cfg.scenario.classes)

    class Index:                    # what make_extractor reads of a dataset's index
        materials = list(cfg.scenario.materials)

    Index.classes = classes
    ex = make_extractor(cfg, Index())
    assert sorted(classes[i] for i in ex.free_classes) == sorted(free)
