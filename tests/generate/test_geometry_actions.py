"""Pure geometry and the seeded action generators."""

import numpy as np
import pytest
from conftest import compose_cfg

from intphys.generate.actions import pour_actions, push_actions, shake_actions
from intphys.generate.geometry import (
    inside_boxes,
    open_container_boxes,
    quat_to_matrix,
    quat_y,
    sample_box_surfaces,
    to_shape_frame,
    transform,
)


def test_box_surface_samples_lie_on_a_face():
    boxes = open_container_boxes((0.2, 0.1, 0.15), 0.02)
    pts = sample_box_surfaces(boxes, 500, np.random.default_rng(0))
    on_face = np.zeros(len(pts), bool)
    for c, h in boxes:
        d = np.abs(pts - c)
        inside = (d <= h + 1e-9).all(1)
        on_face |= inside & (np.isclose(d, h, atol=1e-9).any(1))
    assert on_face.all()


def test_quaternion_tilt_rotates_up_towards_plus_x():
    R = quat_to_matrix(quat_y(np.pi / 2))
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    pose = np.concatenate([[1.0, 2.0, 3.0], quat_y(np.pi / 2)])
    np.testing.assert_allclose(transform(np.array([[0, 0, 1.0]]), pose), [[2.0, 2.0, 3.0]], atol=1e-12)


def test_shape_frame_inverts_the_pose():
    rng = np.random.default_rng(0)
    local = rng.normal(size=(20, 3))
    pose = np.concatenate([[0.3, -0.2, 0.5], quat_y(0.7)])
    assert np.allclose(to_shape_frame(transform(local, pose), pose), local)


def test_inside_boxes_depth_keeps_a_skin_of_the_walls_outside():
    # Sizes exact in binary, so that the face test is exact: +x wall x in [0.25, 0.5].
    boxes = open_container_boxes((0.5, 0.5, 0.5), 0.25)
    pose = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    pts = np.array([[0.375, 0.0, 0.0],                           # mid-wall
                    [0.26, 0.0, 0.0],                            # 1 cm into the wall
                    [0.25, 0.0, 0.0],                            # on its inner face
                    [0.0, 0.0, 0.0]])                            # the hollow
    assert inside_boxes(pts, boxes, pose).tolist() == [True, True, True, False]
    assert inside_boxes(pts, boxes, pose, depth=0.05).tolist() == [True, False, False, False]
    tilted = np.concatenate([[1.0, 2.0, 0.5], quat_y(np.pi / 2)])
    assert inside_boxes(transform(pts[[0, 1, 3]], tilted), boxes, tilted).tolist() == [True, True, False]


def test_pour_stays_in_the_arm_range_and_is_reproducible():
    arm = compose_cfg(["scenario=fluid_pour"]).scenario.arm
    a = pour_actions(np.random.default_rng(3), arm, 120, 1 / 30)
    b = pour_actions(np.random.default_rng(3), arm, 120, 1 / 30)
    np.testing.assert_array_equal(a[3], b[3])
    pos, q, qdot, actions = a
    lo = np.array([arm.x_cm[0], arm.z_cm[0], arm.y_cm[0]]) * 0.01 + arm.offset_m
    hi = np.array([arm.x_cm[1], arm.z_cm[1], arm.y_cm[1]]) * 0.01 + arm.offset_m
    assert (pos >= lo - 1e-9).all() and (pos <= hi + 1e-9).all()
    tilt = np.rad2deg(q[:, 3])
    assert tilt.min() >= 0.0 - 1e-6 and tilt.max() <= arm.pour_deg[1] + 1e-6
    assert tilt[0] == 0.0 and tilt.max() >= arm.pour_deg[0] - 1e-6  # starts upright, pours
    after = tilt[int(np.argmax(tilt >= arm.pour_deg[0] - 1e-6)):]
    assert after.min() >= arm.rock_deg[0] - 1e-6  # once poured, it never stands up again
    speed = np.abs(np.rad2deg(qdot[:, 3]))
    assert speed.max() <= 1.6 * arm.tilt_speed_deg_s[1]  # eased legs peak at pi/2 x mean speed


@pytest.mark.parametrize("factor", [1.0, 2.0])
def test_shake_path_is_smooth_and_speed_scales(factor):
    arm = compose_cfg(["scenario=fluid_cube_shake"]).scenario.arm
    start, q, qdot, xy = shake_actions(np.random.default_rng(1), arm, 90, 1 / 30, speed_factor=factor)
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    assert step.max() * 30 <= factor * arm.speed_m_s[1] * np.pi / 2 + 1e-6
    lo = np.array([arm.x_cm[0], arm.z_cm[0]]) * 0.01 + arm.offset_m[:2]
    hi = np.array([arm.x_cm[1], arm.z_cm[1]]) * 0.01 + arm.offset_m[:2]
    assert (xy >= lo - 1e-9).all() and (xy <= hi + 1e-9).all()


def test_push_moves_perpendicular_plate_in_straight_lines():
    q, qdot, actions = push_actions(np.random.default_rng(2), np.zeros(3), 0.05, (0.08, 0.16), 0.15, 60, 1 / 30, 0.1)
    on_table = q[:, 2] == 0
    seg = q[on_table]
    for t in range(1, len(seg)):
        d = seg[t, :2] - seg[t - 1, :2]
        if np.linalg.norm(d) > 1e-6 and seg[t, 3] == seg[t - 1, 3]:
            # motion along the plate's normal (yaw direction), i.e. perpendicular to the plate
            n = np.array([np.cos(seg[t, 3]), np.sin(seg[t, 3])])
            assert abs(abs(d @ n) - np.linalg.norm(d)) < 1e-9
    assert actions.shape == (60, 4)
