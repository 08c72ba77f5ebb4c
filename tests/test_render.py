"""Renderer: ground truth against analytic projections, horizon geometry, determinism."""

import numpy as np
import pytest

from skydodge.config import validate
from skydodge.errors import ConfigError
from skydodge.geometry import body_to_world
from skydodge.sim.camera import CameraConfig, PinholeCamera
from skydodge.sim.render import IntruderPose, RenderConfig, Renderer, Scene
from skydodge.sim.shapes import Primitive, projected_area

CAMERA = PinholeCamera(CameraConfig())
ALTITUDE = 300.0


@pytest.fixture(scope="module")
def renderer():
    return Renderer(CAMERA, RenderConfig(noise_std=0.0, blur_sigma_px=0.0), seed=3)


def scene(intruders=(), roll=0.0, pitch=0.0):
    return Scene(
        camera_position=np.array([0.0, 0.0, -ALTITUDE]),
        camera_to_world=body_to_world(roll, pitch, 0.0),
        intruders=list(intruders),
    )


def intruder(primitive, position, yaw=0.0):
    return IntruderPose(np.asarray(position, float), body_to_world(0.0, 0.0, yaw), [primitive])


def expected_area_px(primitive, position, yaw=0.0):
    """Analytic projected area (px²) for a target near the optical axis."""
    relative = np.asarray(position, float) - np.array([0.0, 0.0, -ALTITUDE])
    distance = np.linalg.norm(relative)
    direction_body = body_to_world(0.0, 0.0, yaw).T @ (relative / distance)
    return projected_area(primitive, direction_body) * (CAMERA.focal_px / distance) ** 2


@pytest.mark.parametrize(
    "primitive",
    [
        Primitive("ellipsoid", [0, 0, 0], [4.0, 2.0, 1.5]),
        Primitive("box", [0, 0, 0], [1.0, 2.0, 1.5]),
    ],
)
def test_large_target_pixels_match_analytic_area(renderer, primitive):
    position = [25.0, 0.0, -ALTITUDE]
    _, truth = renderer.render(scene([intruder(primitive, position, yaw=0.4)]))
    expected = expected_area_px(primitive, position, yaw=0.4)
    assert expected > 1000
    assert truth.pixels == pytest.approx(expected, rel=0.10)
    # The analytic area is orthographic; at 25 m true perspective adds a few percent.
    assert truth.area_px == pytest.approx(expected, rel=0.05)
    x0, y0, x1, y1 = truth.bbox
    assert truth.mask[y0:y1, x0:x1].sum() == truth.pixels
    assert truth.visible and truth.range_m == pytest.approx(25.0)


def test_sub_pixel_target_has_exact_area_and_one_mask_pixel(renderer):
    bird = Primitive("ellipsoid", [0, 0, 0], [0.3, 0.45, 0.25])
    position = [400.0, 3.0, -ALTITUDE - 2.0]
    _, truth = renderer.render(scene([intruder(bird, position)]))
    expected = expected_area_px(bird, position)
    assert 0.1 < expected < 0.5
    assert truth.area_px == pytest.approx(expected, rel=0.10)
    assert truth.pixels == 1
    uv = CAMERA.focal_px * np.array([3.0, -2.0]) / 400.0
    np.testing.assert_allclose(truth.centre_uv, uv, atol=0.5)


def test_centre_uv_matches_projected_centre(renderer):
    ball = Primitive("ellipsoid", [0, 0, 0], [2.0, 2.0, 2.0])
    position = np.array([200.0, 10.0, -ALTITUDE - 5.0])
    _, truth = renderer.render(scene([intruder(ball, position)]))
    uv, _ = CAMERA.project(position[None], np.array([[0.0, 0.0, -ALTITUDE]]), np.eye(3)[None])
    np.testing.assert_allclose(truth.centre_uv, uv[0], atol=0.05)


def test_above_horizon_flag(renderer):
    ball = Primitive("ellipsoid", [0, 0, 0], [2.0, 2.0, 2.0])
    _, high = renderer.render(scene([intruder(ball, [300.0, 0.0, -ALTITUDE - 20])]))
    _, low = renderer.render(scene([intruder(ball, [300.0, 0.0, -ALTITUDE + 20])]))
    assert high.above_horizon and not low.above_horizon
    assert high.centre_uv[1] < 0 < low.centre_uv[1]


def test_occlusion_between_intruders(renderer):
    ball = Primitive("ellipsoid", [0, 0, 0], [2.0, 2.0, 2.0])
    near = intruder(ball, [100.0, 0.0, -ALTITUDE])
    far = intruder(ball, [200.0, 0.0, -ALTITUDE])
    _, truth = renderer.render(scene([far, near]))
    assert truth.intruders[0].area_px == pytest.approx(0.0, abs=1e-6)
    assert truth.intruders[1].area_px == pytest.approx(truth.area_px)


def test_empty_scene_has_no_target(renderer):
    _, truth = renderer.render(scene())
    assert not truth.visible and truth.pixels == 0 and truth.bbox is None
    assert np.isnan(truth.centre_uv).all() and not truth.mask.any()


def test_same_seed_same_frames_different_seed_different():
    config = RenderConfig()
    frames = [Renderer(CAMERA, config, seed=s).render_batch([scene()] * 2)[0] for s in (5, 5, 6)]
    assert np.array_equal(frames[0], frames[1])
    assert not np.array_equal(frames[0], frames[2])


def horizon_row(image, column):
    """Sky/ground boundary: the first row, from the top, as dark as ground (sub-pixel)."""
    profile = image[:, column].astype(float).mean(axis=1)
    threshold = 0.5 * (profile[0] + np.median(profile[-40:]))
    row = int(np.argmax(profile < threshold))
    return row - 1 + (profile[row - 1] - threshold) / (profile[row - 1] - profile[row]) + 0.5


@pytest.fixture(scope="module")
def clear_renderer():
    config = RenderConfig(cloud_cover=0.0, visibility_m=1e6, noise_std=0, blur_sigma_px=0)
    return Renderer(CAMERA, config, seed=1)


def test_level_camera_sees_horizon_at_centre_and_pitch_up_moves_it_down(clear_renderer):
    level, _ = clear_renderer.render(scene())
    assert horizon_row(level, 160) == pytest.approx(120, abs=1.5)
    up, _ = clear_renderer.render(scene(pitch=np.radians(5)))
    expected = 120 + CAMERA.focal_px * np.tan(np.radians(5))
    assert horizon_row(up, 160) == pytest.approx(expected, abs=1.5)


def test_roll_tilts_the_horizon_by_the_roll_angle(clear_renderer):
    roll = np.radians(15)
    image, _ = clear_renderer.render(scene(roll=roll))
    left, right = horizon_row(image, 60), horizon_row(image, 260)
    assert np.degrees(np.arctan2(left - right, 200)) == pytest.approx(15, abs=1.0)


@pytest.mark.parametrize(
    "data", [{"preset": "foggy"}, {"cloud_cover": 2}, {"sun_colour": 1}, {"visibility_m": 0}]
)
def test_invalid_render_config_is_a_config_error(data):
    with pytest.raises(ConfigError, match=next(iter(data))):
        validate(RenderConfig, data, "test")


def test_presets_fill_fields_and_overrides_win():
    dusk = RenderConfig(preset="dusk", cloud_cover=0.0)
    assert dusk.cloud_cover == 0.0 and dusk.sun_elevation_deg < 5


def varied_scenes(count, seed=0):
    """Level-ish cameras with fixed-wing, multirotor and bird intruders at many ranges."""
    from skydodge.sim.intruders import bird_shape, fixed_wing_shape, multirotor_shape

    rng = np.random.default_rng(seed)
    shapes = [fixed_wing_shape(), multirotor_shape(), bird_shape(0.5)]
    scenes = []
    for i in range(count):
        attitude = body_to_world(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-np.pi, np.pi))
        ahead = attitude @ np.array([rng.uniform(5.0, 1500.0), *rng.uniform(-40.0, 40.0, 2)])
        position = np.array([0.0, 0.0, -ALTITUDE]) + ahead
        pose = IntruderPose(position, body_to_world(0.0, 0.0, rng.uniform(0, 6)), shapes[i % 3])
        scenes.append(Scene(np.array([0.0, 0.0, -ALTITUDE]), attitude, [pose], time=float(i)))
    return scenes


def test_batch_over_threads_equals_single_renders():
    config = RenderConfig(preset="low_sun", noise_std=0.0)  # no noise: offsets do not matter
    scenes = varied_scenes(12)
    images, truths = Renderer(CAMERA, config, seed=2).render_batch(scenes)
    single = Renderer(CAMERA, config, seed=2)
    assert sum(t.visible for t in truths) >= 6
    for scene, image, truth in zip(scenes, images, truths, strict=True):
        alone, alone_truth = single.render(scene)
        assert np.array_equal(image, alone)
        assert np.array_equal(truth.mask, alone_truth.mask)
        assert np.array_equal(truth.coverage, alone_truth.coverage)
        assert truth.bbox == alone_truth.bbox and truth.pixels == alone_truth.pixels


def test_same_seed_batches_are_identical_with_noise():
    scenes = varied_scenes(10, seed=4)
    first = Renderer(CAMERA, RenderConfig(), seed=9).render_batch(scenes)[0]
    second = Renderer(CAMERA, RenderConfig(), seed=9).render_batch(scenes)[0]
    assert np.array_equal(first, second)


def test_renderers_with_the_same_seed_share_their_textures():
    first, second = (Renderer(CAMERA, RenderConfig(), seed=11) for _ in range(2))
    assert first._ground[0].texture is second._ground[0].texture
    assert first._cloud.texture is second._cloud.texture
    assert first._noise_up is second._noise_up


def test_casting_each_primitive_in_its_own_box_matches_casting_the_whole_window(
    renderer, monkeypatch
):
    from skydodge.sim import render_intruders
    from skydodge.sim.intruders import multirotor_shape

    pose = IntruderPose(
        np.array([1.5, 0.1, -ALTITUDE]), body_to_world(0, 0, 0.3), multirotor_shape()
    )
    _, boxed = renderer.render(scene([pose]))
    monkeypatch.setattr(render_intruders, "sample_boxes", lambda bounds, s, window, w, h: window)
    _, whole = renderer.render(scene([pose]))
    assert boxed.pixels > 1000, boxed.pixels
    assert np.array_equal(boxed.mask, whole.mask)
    np.testing.assert_allclose(boxed.coverage, whole.coverage, atol=1e-6)


def test_batched_casts_match_casting_each_frame_alone():
    """Intruders of a batch are cast together; a frame's truth must not depend on its batch
    (nor on several intruders, one occluding another, sharing a frame)."""
    from skydodge.sim.intruders import fixed_wing_shape

    scenes = varied_scenes(9, seed=7)
    pair = scene(
        [
            IntruderPose(np.array([60.0, 0.5, -ALTITUDE]), np.eye(3), fixed_wing_shape()),
            IntruderPose(np.array([30.0, 0.0, -ALTITUDE]), np.eye(3), fixed_wing_shape()),
        ]
    )
    scenes.insert(4, pair)
    config = RenderConfig(noise_std=0.0)
    images, truths = Renderer(CAMERA, config, seed=2).render_batch(scenes)
    single = Renderer(CAMERA, config, seed=2)
    assert truths[4].intruders[0].visible and truths[4].intruders[1].visible
    assert truths[4].intruders[0].area_px < 0.8 * truths[4].intruders[1].area_px  # occluded
    for scene_, image, truth in zip(scenes, images, truths, strict=True):
        alone, alone_truth = single.render(scene_)
        assert np.array_equal(image, alone)
        assert np.array_equal(truth.coverage, alone_truth.coverage)
        for a, b in zip(truth.intruders, alone_truth.intruders, strict=True):
            assert (a.pixels, a.bbox, a.visible) == (b.pixels, b.bbox, b.visible)
            assert a.area_px == pytest.approx(b.area_px, rel=1e-12)
