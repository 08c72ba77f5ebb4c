"""Stabilisation from attitude: the homography against projected points and rendered frames,
the ground's parallax against its closed form."""

import numpy as np
import pytest

from skydodge.geometry import uv_to_pixel
from skydodge.perception.stabilise import (
    Stabiliser,
    camera_to_world,
    ground_homography,
    ground_parallax_px,
    rotation_homography,
    sees_ground,
)
from skydodge.sim.camera import CameraConfig, PinholeCamera
from skydodge.sim.render import RenderConfig, Renderer, Scene

CAMERA = CameraConfig(width=320, height=240, hfov_deg=60.0, mount_pitch_deg=5.0)
BEFORE = (0.02, 0.01, 0.3)  # roll, pitch, heading (rad)
AFTER = (0.15, -0.03, 0.34)  # a banking turn's frame-to-frame change, exaggerated


def pixels_of(camera: PinholeCamera, directions: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    far = 1e7 * directions  # points at "infinity": no parallax from the camera's position
    uv, _ = camera.project(far[None], np.zeros((1, 3)), rotation[None])
    return uv_to_pixel(uv[0], camera.width, camera.height)


def test_the_homography_moves_far_points_as_the_camera_sees_them_move():
    camera = PinholeCamera(CAMERA)
    before, after = camera_to_world(CAMERA, *BEFORE), camera_to_world(CAMERA, *AFTER)
    rng = np.random.default_rng(0)
    rays = np.column_stack([np.ones(50), rng.uniform(-0.4, 0.4, (50, 2))])  # camera frame
    directions = rays @ before.T
    seen_before, seen_after = (
        pixels_of(camera, directions, before),
        pixels_of(camera, directions, after),
    )
    h = rotation_homography(CAMERA, before, after)
    mapped = np.column_stack([seen_before, np.ones(50)]) @ h.T
    np.testing.assert_allclose(mapped[:, :2] / mapped[:, 2:], seen_after, atol=1e-6)


def test_rendered_frames_from_one_place_at_two_attitudes_align_to_the_sensor_noise():
    """Without translation every point, near ground included, moves by the homography alone:
    the renderer (independent code) must agree to interpolation and noise."""
    renderer = Renderer(PinholeCamera(CAMERA), RenderConfig(noise_std=0.0, blur_sigma_px=0.0), 3)
    position = np.array([0.0, 0.0, -300.0])
    frames = []
    for attitude in (BEFORE, AFTER):
        rotation = camera_to_world(CAMERA, *attitude)
        frames.append((renderer.render(Scene(position, rotation))[0], rotation))
    stabiliser = Stabiliser(CAMERA)
    stabiliser.push(*frames[0])
    aligned = stabiliser.push(*frames[1])
    current = frames[1][0].astype(float)
    valid = aligned.valid[0]
    assert valid.mean() > 0.7
    stabilised = np.abs(aligned.previous[0].astype(float) - current)[valid].mean()
    raw = np.abs(frames[0][0].astype(float) - current)[valid].mean()
    assert stabilised < 0.25 * raw
    assert stabilised < 4.0  # grey levels: the textures' interpolation, nothing structural


def test_ground_parallax_matches_its_closed_form_below_the_optical_axis():
    camera = CameraConfig(width=321, height=241, hfov_deg=60.0)  # a pixel column on the axis
    altitude, speed, interval = 100.0, 25.0, 0.1
    residual = ground_parallax_px(camera, altitude, speed, interval)
    assert np.isnan(residual[: 241 // 2]).all()  # above the horizon: sky
    row = 200
    v = row + 0.5 - 0.5 * 241
    ahead = altitude * camera.focal_px / v  # horizontal distance to the ground point
    expected = camera.focal_px * (altitude / ahead - altitude / (ahead + speed * interval))
    assert residual[row, 160] == pytest.approx(expected, rel=1e-9)
    assert np.nanmax(residual) < 2.5  # at 100 m and 2.5 m a frame: a few pixels at most
    assert np.nanmax(ground_parallax_px(camera, 30.0, speed, interval)) > 3 * np.nanmax(residual)


def test_the_ground_homography_moves_ground_points_as_the_moving_camera_sees_them():
    camera = PinholeCamera(CAMERA)
    before, after = camera_to_world(CAMERA, *BEFORE), camera_to_world(CAMERA, *AFTER)
    start, moved = np.array([0.0, 0.0, -40.0]), np.array([2.3, 0.9, -39.5])
    rng = np.random.default_rng(1)
    ground = np.column_stack([rng.uniform(150, 400, 30), rng.uniform(-60, 60, 30), np.zeros(30)])
    seen = []
    for position, rotation in ((start, before), (moved, after)):
        uv, _ = camera.project(ground[None], position[None], rotation[None])
        seen.append(uv_to_pixel(uv[0], camera.width, camera.height))
    h = ground_homography(CAMERA, before, after, moved - start, 40.0)
    mapped = np.column_stack([seen[0], np.ones(30)]) @ h.T
    np.testing.assert_allclose(mapped[:, :2] / mapped[:, 2:], seen[1], atol=1e-6)
    mask = sees_ground(CAMERA, after)
    rows = np.clip(np.round(seen[1][:, 1]).astype(int), 0, CAMERA.height - 1)
    columns = np.clip(np.round(seen[1][:, 0]).astype(int), 0, CAMERA.width - 1)
    assert mask[rows, columns].all() and not mask[0].all()


def test_a_moving_camera_low_over_the_ground_is_stabilised_only_with_its_translation():
    low = CAMERA.model_copy(update={"mount_pitch_deg": -12.0})
    renderer = Renderer(PinholeCamera(low), RenderConfig(noise_std=0.0, blur_sigma_px=0.0), 3)
    path = [(np.array([0.0, 0.0, -30.0]), BEFORE), (np.array([2.5, 0.2, -30.1]), AFTER)]
    frames = []
    for position, attitude in path:
        rotation = camera_to_world(low, *attitude)
        frames.append((renderer.render(Scene(position, rotation))[0], rotation, position))
    ground = sees_ground(low, frames[1][1])
    current = frames[1][0].astype(float)
    errors = {}
    for name, with_position in (("rotation", False), ("translation", True)):
        stabiliser = Stabiliser(low)
        stabiliser.push(frames[0][0], frames[0][1], frames[0][2] if with_position else None)
        aligned = stabiliser.push(*frames[1][:2], frames[1][2] if with_position else None)
        usable = aligned.valid[0] & ground
        errors[name] = np.abs(aligned.previous[0].astype(float) - current)[usable].mean()
    assert errors["translation"] < 0.5 * errors["rotation"]
