"""Camera presets (``sim/presets.py``): geometry against the pinhole formula, exact sub-pixel
ground truth at the AOT-class ``daa`` camera, tiled renders equal to whole ones, the config
and command-line ways to choose a preset, and the errors for a wrong one."""

import json

import imageio.v2 as imageio
import numpy as np
import pytest
from typer.testing import CliRunner

from skydodge.cli import app
from skydodge.config import load_toml
from skydodge.envs.avoid import AvoidVisionEnv, EnvConfig, load_env_config
from skydodge.errors import ConfigError
from skydodge.geometry import body_to_world
from skydodge.sim import render_intruders
from skydodge.sim.camera import CAMERA_PRESETS, CameraConfig, PinholeCamera, camera_preset
from skydodge.sim.render import IntruderPose, RenderConfig, Renderer, Scene
from skydodge.sim.shapes import Primitive

ALTITUDE = 300.0
CAMERA_AT = np.array([0.0, 0.0, -ALTITUDE])
runner = CliRunner()


# ------------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("name", list(CAMERA_PRESETS))
def test_preset_geometry_is_the_pinhole_formula(name):
    config = EnvConfig(camera_preset=name).camera
    preset = CAMERA_PRESETS[name]
    camera = PinholeCamera(config)
    focal = (preset.width / 2) / np.tan(np.radians(preset.hfov_deg) / 2)
    assert (camera.width, camera.height) == (preset.width, preset.height)
    assert camera.focal_px == pytest.approx(focal, rel=1e-12) == config.focal_px
    assert config.vfov_deg == pytest.approx(np.degrees(2 * np.arctan(preset.height / 2 / focal)))
    # A known point projects where u = f·y/x, v = f·z/x say; the edge of the field of view
    # lands on the image's edge.
    position, rotation = camera.pose(np.zeros((1, 3)), np.eye(3)[None])
    edge = np.tan(np.radians(preset.hfov_deg) / 2)
    points = np.array([[[500.0, 37.0, -21.5], [100.0, 100.0 * edge, 0.0]]])
    uv, depth = camera.project(points, position, rotation)
    np.testing.assert_allclose(uv[0, 0], focal * np.array([37.0, -21.5]) / 500.0, rtol=1e-12)
    np.testing.assert_allclose(uv[0, 1], [preset.width / 2, 0.0], atol=1e-9)
    np.testing.assert_allclose(depth[0], [500.0, 100.0])


def test_the_daa_presets_are_the_aot_camera_and_its_2x2_binning():
    daa, half, paper = (CAMERA_PRESETS[n] for n in ("daa", "daa-half", "paper"))
    assert (daa.width, daa.height, daa.hfov_deg, daa.colour, daa.frame_rate_hz) == (
        2448,
        2048,
        67.8,
        "grey",
        10.0,
    )
    daa_camera = CameraConfig(**daa.camera())
    assert daa_camera.focal_px == pytest.approx(1821.50, abs=0.01)
    assert daa_camera.vfov_deg == pytest.approx(58.69, abs=0.01)  # square pixels (docstring)
    # Binned 2 × 2: the same optics, half the pixels, half the focal length in pixels, the
    # lens's blur halved in pixels and the noise of four pixels averaged.
    assert (half.width, half.height, half.hfov_deg, half.colour) == (1224, 1024, 67.8, "grey")
    assert CameraConfig(**half.camera()).focal_px == pytest.approx(daa_camera.focal_px / 2)
    assert half.blur_sigma_px == daa.blur_sigma_px / 2 and half.noise_std == daa.noise_std / 2
    # paper is today's camera: the defaults, so a config without a preset is unchanged.
    assert EnvConfig() == EnvConfig(camera_preset="paper")
    assert EnvConfig().camera == CameraConfig() and EnvConfig().render == RenderConfig()
    assert (paper.width, paper.height, paper.hfov_deg, paper.colour) == (320, 240, 60.0, "rgb")


# ------------------------------------------------------------------ sub-pixel ground truth


@pytest.fixture(scope="module")
def daa_renderer():
    config = EnvConfig(camera_preset="daa")
    sharp = config.render.model_copy(update={"noise_std": 0.0, "blur_sigma_px": 0.0})
    return Renderer(PinholeCamera(config.camera), sharp, seed=3)


def sphere_at(camera: PinholeCamera, uv, distance: float, radius: float) -> Scene:
    """A sphere whose centre, ``distance`` m ahead, the pinhole projects to ``uv``."""
    offset = distance * np.array([1.0, uv[0] / camera.focal_px, uv[1] / camera.focal_px])
    ball = Primitive("ellipsoid", [0, 0, 0], [radius] * 3)
    return Scene(CAMERA_AT, np.eye(3), [IntruderPose(CAMERA_AT + offset, np.eye(3), [ball])])


def sphere_area_px(camera: PinholeCamera, uv, distance: float, radius: float) -> float:
    """The exact area of a sphere's perspective image (an ellipse): with α its angular radius
    and θ its centre's angle off the axis, π f² sin²α cos α / (cos²θ − sin²α)^{3/2}."""
    direction = np.array([camera.focal_px, *uv])
    cos_theta = camera.focal_px / np.linalg.norm(direction)
    sin_alpha = radius / (distance / cos_theta)
    cos_alpha = np.sqrt(1 - sin_alpha**2)
    return (
        np.pi * camera.focal_px**2 * sin_alpha**2 * cos_alpha / (cos_theta**2 - sin_alpha**2) ** 1.5
    )


def test_a_sub_pixel_target_at_daa_has_its_exact_area_inside_its_pixel(daa_renderer):
    camera = daa_renderer.camera
    uv = (400.5, -200.5)  # the centre of pixel (column 1624, row 823)
    scene = sphere_at(camera, uv, 900.0, 0.15)
    _, truth = daa_renderer.render(scene)
    expected = sphere_area_px(camera, uv, 900.0, 0.15)
    assert 0.2 < expected < 0.5  # well under a pixel
    assert truth.area_px == pytest.approx(expected, rel=0.03)
    assert truth.coverage[823, 1624] == pytest.approx(truth.coverage.sum(), rel=1e-6)
    assert truth.bbox == (1624, 823, 1625, 824) and truth.pixels == 1
    assert np.argwhere(truth.mask).tolist() == [[823, 1624]]
    np.testing.assert_allclose(truth.centre_uv, uv, atol=1e-9)


def test_a_sub_pixel_target_on_a_pixel_corner_at_daa_splits_its_area_four_ways(daa_renderer):
    camera = daa_renderer.camera
    uv = (0.0, 0.0)  # the image centre: the corner of four pixels
    _, truth = daa_renderer.render(sphere_at(camera, uv, 800.0, 0.15))
    expected = sphere_area_px(camera, uv, 800.0, 0.15)
    assert truth.area_px == pytest.approx(expected, rel=0.03)
    quarters = truth.coverage[1023:1025, 1223:1225]
    assert quarters.sum() == pytest.approx(truth.area_px, rel=1e-6)
    np.testing.assert_allclose(quarters, quarters.mean(), rtol=0.02)
    np.testing.assert_allclose(truth.centre_uv, uv, atol=2e-3)
    assert truth.pixels == 1 and truth.mask.sum() == 1  # the peak pixel marks the target


# ------------------------------------------------------------------ tiled == untiled


def scenes_for_tiling():
    """Targets that fill a small image (one reaching behind the camera), overlap, hide one
    another, are sub-pixel, out of view, or absent."""
    from skydodge.sim.intruders import bird_shape, fixed_wing_shape, multirotor_shape

    def pose(position, yaw, shape):
        return IntruderPose(
            CAMERA_AT + np.asarray(position, float), body_to_world(0, 0, yaw), shape
        )

    def scene(*intruders, pitch=0.0):
        return Scene(CAMERA_AT, body_to_world(0.0, pitch, 0.0), list(intruders), time=1.0)

    wing, drone, bird = fixed_wing_shape(), multirotor_shape(), bird_shape(0.3)
    return [
        scene(pose([3.0, 0.5, 0.0], 0.3, wing)),
        scene(pose([1.0, 0.1, 0.0], 0.3, drone), pitch=0.1),
        scene(pose([60.0, 0.5, 0.0], 0.0, wing), pose([30.0, 0.0, 0.0], 0.0, wing)),
        scene(pose([8.0, 0.1, 0.0], 0.3, wing), pose([900.0, 10.0, -5.0], 0.3, bird)),
        scene(pose([700.0, 3.0, -2.0], 0.0, bird)),
        scene(pose([-50.0, 0.0, 0.0], 0.0, wing)),
        scene(),
        scene(pose([25.0, -4.0, 2.0], 1.0, drone)),
    ]


def test_tiled_renders_equal_the_whole_render(monkeypatch):
    camera = PinholeCamera(CameraConfig(width=96, height=72, hfov_deg=60.0))
    scenes = scenes_for_tiling()
    config = RenderConfig(preset="low_sun")
    whole = Renderer(camera, config, seed=4).render_batch(scenes)
    bands = []
    execute = render_intruders.execute
    monkeypatch.setattr(
        render_intruders,
        "execute",
        lambda plan, select=None, rows=None: bands.append(rows) or execute(plan, select, rows),
    )
    # One row a band; a budget a near target exceeds but most frames fit, cast in groups.
    for budget in (1.0, 4e6):
        renderer = Renderer(camera, config, seed=4)
        renderer.cast_budget = budget
        bands.clear()
        images, truths = renderer.render_batch(scenes)
        assert any(rows is not None for rows in bands)  # it did cast in bands
        assert np.array_equal(images, whole[0])
        for truth, reference in zip(truths, whole[1], strict=True):
            assert np.array_equal(truth.coverage, reference.coverage)
            assert np.array_equal(truth.mask, reference.mask)
            for key in ("pixels", "area_px", "bbox", "visible", "range_m", "above_horizon"):
                np.testing.assert_equal(getattr(truth, key), getattr(reference, key), key)
            np.testing.assert_array_equal(truth.centre_uv, reference.centre_uv)
            for a, b in zip(truth.intruders, reference.intruders, strict=True):
                assert (a.pixels, a.area_px, a.bbox, a.visible) == (
                    b.pixels,
                    b.area_px,
                    b.bbox,
                    b.visible,
                )
                np.testing.assert_array_equal(a.centre_uv, b.centre_uv)
    assert whole[1][0].pixels > 0.8 * 96 * 72  # the near target fills the image


def test_a_greyscale_preset_renders_three_equal_channels():
    config = EnvConfig(camera_preset="daa-half")
    renderer = Renderer(PinholeCamera(config.camera), config.render, seed=3)
    image, _ = renderer.render(scenes_for_tiling()[4])
    assert image.shape == (1024, 1224, 3) and renderer.grey
    assert np.array_equal(image[..., 0], image[..., 1]) and np.array_equal(
        image[..., 0], image[..., 2]
    )
    assert image[..., 0].std() > 1.0  # not blank: sky, ground and noise


def test_the_vision_env_observes_the_presets_frames():
    env = AvoidVisionEnv(EnvConfig(camera_preset="daa-half", suite="smoke"))
    frame, _ = env.reset(seed=0)
    assert env.observation_space.shape == frame.shape == (1024, 1224, 3)
    assert env.metadata["render_fps"] == 10.0


# ------------------------------------------------------------------ config composition


def write(path, text: str):
    path.write_text(text)
    return path


def test_a_config_file_names_a_preset_and_its_explicit_fields_win(tmp_path):
    file = write(
        tmp_path / "env.toml",
        'camera_preset = "daa"\nframe_rate_hz = 5\n[camera]\nhfov_deg = 40\n[render]\n'
        'preset = "dusk"\nnoise_std = 3\n',
    )
    config = load_env_config(file)
    assert (config.camera.width, config.camera.height, config.camera.colour) == (2448, 2048, "grey")
    assert config.camera.hfov_deg == 40.0 and config.frame_rate_hz == 5.0
    assert config.render.noise_std == 3.0 and config.render.blur_sigma_px == 0.55
    assert config.render.preset == "dusk" and config.camera_preset == "daa"
    assert load_toml(EnvConfig, file) == config  # the same through the generic loader
    assert EnvConfig.model_validate(config.model_dump()) == config  # and round-trips


def test_the_command_line_preset_comes_first_and_the_files_fields_win(tmp_path):
    file = write(tmp_path / "env.toml", "[camera]\nhfov_deg = 40\nmount_pitch_deg = 3\n")
    config = load_env_config(file, "daa-half")
    assert (config.camera.width, config.camera.hfov_deg, config.camera.mount_pitch_deg) == (
        1224,
        40.0,
        3.0,
    )
    assert config.render.noise_std == 1.0 and config.camera_preset == "daa-half"
    assert load_env_config(None, "daa") == EnvConfig(camera_preset="daa")
    assert load_env_config(write(tmp_path / "same.toml", 'camera_preset = "daa"\n'), "daa") == (
        EnvConfig(camera_preset="daa")
    )


def test_a_file_naming_another_preset_than_the_command_line_is_refused(tmp_path):
    file = write(tmp_path / "env.toml", 'camera_preset = "daa"\n')
    with pytest.raises(
        ConfigError, match="camera_preset = 'daa' and the command line --camera paper"
    ):
        load_env_config(file, "paper")


def test_with_camera_swaps_the_camera_and_keeps_the_rest():
    base = EnvConfig(camera={"mount_pitch_deg": 4.0}, render={"preset": "hazy"}, suite="smoke")
    daa = base.with_camera("daa")
    assert (daa.camera.width, daa.camera.colour, daa.camera.mount_pitch_deg) == (2448, "grey", 4.0)
    assert (daa.render.blur_sigma_px, daa.render.preset, daa.suite) == (0.55, "hazy", "smoke")
    assert daa.with_camera("paper") == base.model_copy(update={"camera_preset": "paper"})


def test_a_bad_preset_name_is_one_clear_error_listing_the_presets(tmp_path):
    with pytest.raises(
        ConfigError, match="unknown camera preset 'aot'; choose from paper, daa, daa-half"
    ):
        camera_preset("aot")
    with pytest.raises(ConfigError, match="unknown camera preset 'aot'"):
        load_env_config(None, "aot")
    with pytest.raises(
        ConfigError, match="camera_preset: Input should be 'paper', 'daa' or 'daa-half'"
    ):
        load_env_config(write(tmp_path / "env.toml", 'camera_preset = "aot"\n'))
    with pytest.raises(ConfigError, match="unknown camera preset"):
        EnvConfig().with_camera("aot")
    result = runner.invoke(
        app, ["sim", "sight", "--suite", "smoke", "--json", "x.json", "--camera", "aot"]
    )
    text = " ".join(result.output.replace("│", " ").split())  # unwrapped from Rich's box
    assert result.exit_code == 2 and "'aot' is not one of 'paper', 'daa', 'daa-half'" in text


# ------------------------------------------------------------------ the command line


def test_sim_sight_sees_4_px_farther_away_through_the_daa_camera(tmp_path):
    figures = {}
    for camera in ("paper", "daa"):
        out = tmp_path / f"{camera}.json"
        result = runner.invoke(
            app, ["sim", "sight", "--suite", "smoke", "--json", str(out), "--camera", camera]
        )
        assert result.exit_code == 0, result.output
        figures[camera] = json.loads(out.read_text())
    assert figures["daa"]["camera"]["width"] == 2448 and figures["paper"]["camera"]["width"] == 320
    assert figures["daa"]["camera"]["colour"] == "grey"

    def ranges(node, key="px_4"):  # every intruder kind's median range to 4 px, wherever it is
        if isinstance(node, dict):
            found = [node[key]["range_median_m"]] if key in node else []
            return found + [r for value in node.values() for r in ranges(value, key)]
        return []

    # 6.6 times the focal length in pixels: 4 px far earlier (the start of the encounter caps it).
    assert ranges(figures["paper"]) and len(ranges(figures["daa"])) == len(ranges(figures["paper"]))
    for daa, paper in zip(ranges(figures["daa"]), ranges(figures["paper"]), strict=True):
        assert daa > 2.5 * paper


def test_data_generate_renders_through_the_chosen_camera(tmp_path):
    out = tmp_path / "data"
    args = ["data", "generate", "--out", str(out), "--count", "2", "--looks", "1"]
    result = runner.invoke(app, [*args, "--seed", "1", "--camera", "daa-half"])
    assert result.exit_code == 0, result.output
    images = sorted((out / "Image").iterdir())
    assert len(images) == 2
    for path in images:
        image = imageio.imread(path)
        assert image.shape == (1024, 1224, 3) and np.array_equal(image[..., 0], image[..., 2])
    meta = [json.loads(line) for line in (out / "meta.jsonl").read_text().splitlines()]
    assert {m["camera"] for m in meta} == {"daa-half"}
    assert all(0.5 * 0.5 <= m["render"]["noise_std"] <= 5.0 * 0.5 for m in meta)


def test_sim_render_writes_the_presets_frames(tmp_path):
    from skydodge.sim.encounters import CPA, OwnshipInit, spec_from_cpa
    from skydodge.sim.intruders import IntruderKind

    cpa = CPA(time_s=0.4, horizontal_miss_m=30.0, vertical_miss_m=0.0, relative_heading_deg=180)
    spec = spec_from_cpa(
        "short", OwnshipInit(), IntruderKind.FIXED_WING, 30.0, cpa, time_after_cpa_s=0.2
    )
    spec_file = write(tmp_path / "spec.json", spec.model_dump_json())
    video = tmp_path / "short.mp4"
    args = ["sim", "render", "--spec", str(spec_file), "--out", str(video), "--camera", "daa-half"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    frames = imageio.mimread(video, memtest=False)
    assert frames[0].shape == (2048, 2448, 3)  # the 2× overlay view of 1224 × 1024
