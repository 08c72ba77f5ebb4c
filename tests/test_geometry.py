import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skydodge.geometry import (
    body_to_world,
    camera_rays,
    euler_from_matrix,
    focal_length_px,
    pixel_centres,
    project,
    uv_to_pixel,
    world_to_camera,
    wrap_angle,
)


def test_yaw_rotates_body_forward_to_east():
    forward = body_to_world(0.0, 0.0, np.pi / 2) @ np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(forward, [0.0, 1.0, 0.0], atol=1e-12)


def test_positive_pitch_raises_the_nose():
    forward = body_to_world(0.0, 0.2, 0.0) @ np.array([1.0, 0.0, 0.0])
    assert forward[2] == pytest.approx(-np.sin(0.2))  # z is down: nose up means negative z


def test_positive_roll_lowers_the_right_wing():
    right = body_to_world(0.3, 0.0, 0.0) @ np.array([0.0, 1.0, 0.0])
    assert right[2] == pytest.approx(np.sin(0.3))


def test_body_to_world_is_scipy_zyx():
    rng = np.random.default_rng(1)
    roll, pitch, yaw = rng.uniform(-3, 3, (3, 20))
    expected = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).as_matrix()
    np.testing.assert_allclose(body_to_world(roll, pitch, yaw), expected, atol=1e-12)
    assert body_to_world(0.1, 0.2, 0.3).shape == (3, 3)


def test_euler_round_trip_batched():
    rng = np.random.default_rng(0)
    roll, pitch, yaw = rng.uniform(-1, 1, (3, 50))
    back = euler_from_matrix(body_to_world(roll, pitch, yaw))
    np.testing.assert_allclose(back, (roll, pitch, yaw), atol=1e-12)


def test_known_point_projects_to_expected_pixel():
    focal = focal_length_px(320, np.radians(60))
    assert focal == pytest.approx(160 / np.tan(np.radians(30)))
    # 100 m ahead, 10 m right, 5 m below a level camera at the origin.
    in_camera = world_to_camera(np.array([100.0, 10.0, 5.0]), np.zeros(3), np.eye(3))
    uv, depth = project(in_camera, focal)
    np.testing.assert_allclose(uv, [10 * focal / 100, 5 * focal / 100])
    assert depth == pytest.approx(100.0)
    # Seen by a camera yawed 90° to the east, the point is far to the left, 10 m deep.
    east = body_to_world(0.0, 0.0, np.pi / 2)
    uv, depth = project(world_to_camera(np.array([100.0, 10.0, 5.0]), np.zeros(3), east), focal)
    np.testing.assert_allclose(uv, [-100 * focal / 10, 5 * focal / 10])
    # A camera facing south has it behind.
    south = body_to_world(0.0, 0.0, np.pi)
    assert np.all(
        np.isnan(project(world_to_camera(np.array([100.0, 10, 5]), np.zeros(3), south), focal)[0])
    )


def test_points_behind_the_camera_have_no_image():
    uv, depth = project(np.array([[-5.0, 1.0, 1.0], [0.0, 1.0, 1.0]]), 300.0)
    assert np.all(np.isnan(uv)) and np.all(depth <= 0)


def test_rays_and_projection_are_inverse():
    u, v = pixel_centres(320, 240)
    uv = np.stack([u, v], -1)
    rays = camera_rays(uv, 277.0)
    back, _ = project(rays * 50.0, 277.0)
    np.testing.assert_allclose(back, uv, atol=1e-9)
    assert u[0, 0] == -159.5 and v[-1, -1] == 119.5


def test_uv_to_pixel_puts_the_image_centre_between_the_middle_pixels():
    np.testing.assert_allclose(uv_to_pixel(np.array([0.0, 0.0]), 320, 240), [159.5, 119.5])
    np.testing.assert_allclose(uv_to_pixel(np.array([-159.5, -119.5]), 320, 240), [0.0, 0.0])


def test_wrap_angle_takes_the_short_way():
    np.testing.assert_allclose(
        wrap_angle(np.array([3 * np.pi / 2, -3 * np.pi / 2, 0.1])), [-np.pi / 2, np.pi / 2, 0.1]
    )


def test_focal_length_rejects_impossible_fov():
    with pytest.raises(ValueError, match="field of view"):
        focal_length_px(320, np.radians(190))
