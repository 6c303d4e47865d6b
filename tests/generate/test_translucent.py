"""Translucent classes: what lies behind the glass shows in the colour and the mask."""

import numpy as np
import pytest

from intphys.generate.raycast import MultiViewRenderer, boxes_mesh, spheres_mesh
from intphys.shared.cameras import intrinsics, look_at

CLASSES = ["background", "fluid", "container"]


def scene():
    """A camera looking down at a fluid sphere inside a glass box standing on the table."""
    K = intrinsics(40, 48, 48)[None]
    E = look_at(np.array([0.0, -0.6, 0.9]), np.array([0.0, 0.0, 0.1]))[None]
    sphere = spheres_mesh(np.array([[0.0, 0.0, 0.1]]), 0.05, class_id=1)
    box = boxes_mesh(np.array([[0.0, 0.0, 0.1]]), np.array([[0.12, 0.12, 0.1]]), np.eye(3), class_id=2)
    return K, E, [sphere, box]


def test_opaque_box_hides_the_sphere():
    K, E, meshes = scene()
    _, mask, _ = MultiViewRenderer(K, E, 48, 48, CLASSES).render(meshes)
    assert (mask == 2).sum() > 200 and (mask == 1).sum() == 0


def test_translucent_box_shows_the_sphere_in_mask_and_colour():
    K, E, meshes = scene()
    opaque_rgb, _, _ = MultiViewRenderer(K, E, 48, 48, CLASSES).render(meshes)
    glass = MultiViewRenderer(K, E, 48, 48, CLASSES, opacity={"container": 0.4})
    rgb, mask, depth = glass.render(meshes)
    sphere_only, sphere_mask, _ = MultiViewRenderer(K, E, 48, 48, CLASSES).render(meshes[:1])
    seen = sphere_mask == 1
    assert seen.sum() > 20
    np.testing.assert_array_equal(mask[seen], 1)                  # the sphere, through the glass
    box_px = (mask == 2)
    assert box_px.sum() > 100                                     # the glass over the table stays glass
    # Colour through the glass: 0.4 x glass + 0.6 x sphere (up to uint8 rounding).
    expect = 0.4 * opaque_rgb[seen].astype(float) + 0.6 * sphere_only[seen].astype(float)
    assert np.abs(rgb[seen].astype(float) - expect).max() <= 1.0
    # Depth is the first surface, the glass, in front of the sphere.
    _, _, sphere_depth = MultiViewRenderer(K, E, 48, 48, CLASSES).render(meshes[:1])
    assert (depth[seen] < sphere_depth[seen]).all()


@pytest.mark.parametrize("opacity,match", [({"lid": 0.5}, "lid"), ({"container": 0.0}, r"\(0, 1\]")])
def test_bad_opacity_is_a_clear_error(opacity, match):
    K, E, _ = scene()
    with pytest.raises(ValueError, match=match):
        MultiViewRenderer(K, E, 48, 48, CLASSES, opacity=opacity)


def test_generated_episodes_show_the_liquid_through_the_containers(make_cfg):
    from intphys.generate.episodes import generate_dataset
    from intphys.shared.dataset import DatasetIndex, dataset_root
    from intphys.shared.episode import read_episode

    fluid_pixels, roots = {}, set()
    for opacity in (0.4, 1.0):
        cfg = make_cfg(["scenario=fluid_pour", "generate.engine=analytic", "scale.trajectories_per_setting=1",
                        f"scenario.render.opacity.source_container={opacity}",
                        f"scenario.render.opacity.target_container={opacity}"])
        generate_dataset(cfg)
        ep = read_episode(DatasetIndex.from_config(cfg).episode_paths("train")[0])
        fluid_pixels[opacity] = int((ep.masks == 1).sum())
        roots.add(dataset_root(cfg))
    assert len(roots) == 2                                   # the opacity is part of the dataset key
    assert fluid_pixels[0.4] > 1.5 * fluid_pixels[1.0]
