"""Pinhole camera: projection, mount rotation and config validation."""

import numpy as np
import pytest

from skydodge.config import validate
from skydodge.errors import ConfigError
from skydodge.geometry import body_to_world
from skydodge.sim.camera import CameraConfig, PinholeCamera


def test_point_ahead_and_right_projects_to_expected_u():
    camera = PinholeCamera(CameraConfig(width=320, height=240, hfov_deg=60))
    position, rotation = camera.pose(np.zeros((1, 3)), np.eye(3)[None])
    uv, depth = camera.project(np.array([[[100.0, 10.0, 0.0]]]), position, rotation)
    assert camera.focal_px == pytest.approx(160 / np.tan(np.radians(30)))
    np.testing.assert_allclose(uv[0, 0], [10 * camera.focal_px / 100, 0.0])
    assert depth[0, 0] == pytest.approx(100.0)


def test_mount_pitch_up_moves_a_level_point_down_in_the_image():
    camera = PinholeCamera(CameraConfig(mount_pitch_deg=10))
    position, rotation = camera.pose(np.zeros((1, 3)), body_to_world(0.0, 0.0, 0.0)[None])
    uv, _ = camera.project(np.array([[100.0, 0.0, 0.0]]), position, rotation)
    assert uv[0, 1] == pytest.approx(camera.focal_px * np.tan(np.radians(10)))


def test_pose_is_batched_and_behind_points_are_nan():
    camera = PinholeCamera()
    attitude = body_to_world(np.zeros(2), np.zeros(2), np.array([0.0, np.pi]))
    position, rotation = camera.pose(np.zeros((2, 3)), attitude)
    uv, _ = camera.project(np.array([[50.0, 0, 0], [50.0, 0, 0]]), position, rotation)
    np.testing.assert_allclose(uv[0], [0, 0], atol=1e-9)
    assert np.isnan(uv[1]).all()


@pytest.mark.parametrize("data", [{"width": 0}, {"hfov_deg": 200}, {"focal": 3}])
def test_invalid_camera_config_is_a_config_error(data):
    with pytest.raises(ConfigError, match=next(iter(data))):
        validate(CameraConfig, data, "test")
