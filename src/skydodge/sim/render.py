"""The camera renderer: sky, sun, clouds, hazy textured ground, intruders and sensor effects,
with exact ground truth for every frame.

How a frame is made (and why it is fast)
----------------------------------------
Everything behind the intruders is a function of the ray direction and two horizontal planes
(the flat-earth ground z = 0 and a cloud layer), so no per-pixel ray casting is needed there:

1. *Smooth terms on a coarse grid.* The sky colour (zenith→horizon gradient plus sun glow, or
   the haze colour below the horizon) and the atmospheric transmittance (ground haze below the
   horizon, cloud haze above it: the two regions are disjoint, so one map holds both) vary
   slowly with direction. They are evaluated on a grid four times coarser, vectorised over the
   whole batch, and bilinearly upsampled with ``cv2.resize``. Both are continuous across the
   horizon (transmittance → 0 there, and the haze colour is the horizon colour).
2. *Planes by homography.* A plane maps to the image by a homography, so the ground texture
   and the cloud layer are each one ``cv2.warpPerspective`` (``BORDER_WRAP`` tiles them), each
   over the bounding box of its side of the horizon only. The horizon itself is a half-plane
   edge, drawn as an anti-aliased polygon, so it is sharp and exact for any roll and pitch.
3. *Compositing in uint8* with OpenCV's saturating arithmetic into preallocated buffers:
   ground ``L = S − (S − G)·T`` (airlight S, texture G, transmittance T; the ground albedo is
   darker than the haze), clouds ``L = S·(1 − αT) + c(α)·αT``.
4. *Intruders* are ray-cast exactly, only inside their projected bounding box, supersampled
   (see :mod:`skydodge.sim.render_intruders`), shaded Lambertian + hemispheric sky light, hazed
   by their range, and composited with their coverage.
5. *Sensor*: optical Gaussian blur, optional motion blur from the camera's angular rate, and
   Gaussian noise taken from a pre-generated buffer at a random offset. Exposure is folded into
   every colour and texture once, at construction.

The cloud layer is a plane at ``cloud_altitude_m`` rather than a dome at infinity: a real
stratocumulus deck foreshortens toward the horizon and drifts past with parallax, which a
plane reproduces for the price of one homography. An ownship above the layer sees no clouds.

Colours are display-referred (sRGB-like, 0..1 in the config); intruder albedos are linear and
gamma-encoded after shading; ``exposure`` is a linear gain.

Determinism: the textures and the noise buffer come from the seed; each frame then draws its
noise offset from the renderer's Generator, so frame N depends on the seed *and* on how many
frames were rendered before it (in call order; within a batch, in scene order).
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np
from pydantic import Field, model_validator

from skydodge.config import StrictModel
from skydodge.errors import RenderError
from skydodge.geometry import camera_rays
from skydodge.sim import render_intruders as rays
from skydodge.sim.camera import PinholeCamera
from skydodge.sim.render_textures import (
    CLOUD_TEXELS,
    cloud_density,
    ground_texture,
)
from skydodge.sim.shapes import Primitive

Preset = Literal["clear", "hazy", "overcast", "low_sun", "dusk"]
RGB = tuple[float, float, float]

# Ground mip levels and the distance (m) out to which each is used: footprint-matched for
# altitudes of a few hundred metres. The last level reaches to where haze hides the ground.
GROUND_LEVELS = ((0, 450.0), (2, 3_000.0), (4, 25_000.0))
CLOUD_REACH_M = 25_000.0
COARSE = 4  # the smooth terms are evaluated every COARSE pixels
GAMMA = 1.0 / 2.2
VISIBILITY_CONTRAST = 3.912  # −ln(0.02): meteorological visibility is where contrast falls to 2 %

PRESETS: dict[str, dict[str, Any]] = {
    "clear": dict(
        sun_elevation_deg=50.0,
        sun_azimuth_deg=150.0,
        sun_intensity=0.9,
        ambient_intensity=0.35,
        sky_zenith_rgb=(0.26, 0.45, 0.78),
        sky_horizon_rgb=(0.74, 0.81, 0.90),
        cloud_cover=0.3,
        visibility_m=25_000.0,
        exposure=1.0,
    ),
    "hazy": dict(
        sun_elevation_deg=35.0,
        sun_azimuth_deg=200.0,
        sun_intensity=0.7,
        ambient_intensity=0.45,
        sky_zenith_rgb=(0.46, 0.58, 0.75),
        sky_horizon_rgb=(0.80, 0.82, 0.84),
        cloud_cover=0.15,
        visibility_m=5_000.0,
        exposure=1.0,
    ),
    "overcast": dict(
        sun_elevation_deg=40.0,
        sun_azimuth_deg=180.0,
        sun_intensity=0.15,
        ambient_intensity=0.7,
        sky_zenith_rgb=(0.60, 0.63, 0.67),
        sky_horizon_rgb=(0.76, 0.77, 0.79),
        cloud_cover=0.85,
        visibility_m=10_000.0,
        exposure=1.0,
    ),
    "low_sun": dict(
        sun_elevation_deg=7.0,
        sun_azimuth_deg=250.0,
        sun_intensity=0.9,
        ambient_intensity=0.3,
        sky_zenith_rgb=(0.28, 0.42, 0.70),
        sky_horizon_rgb=(0.88, 0.80, 0.68),
        cloud_cover=0.35,
        visibility_m=15_000.0,
        exposure=1.0,
    ),
    "dusk": dict(
        sun_elevation_deg=1.0,
        sun_azimuth_deg=280.0,
        sun_intensity=0.6,
        ambient_intensity=0.18,
        sky_zenith_rgb=(0.12, 0.16, 0.32),
        sky_horizon_rgb=(0.86, 0.56, 0.36),
        cloud_cover=0.3,
        visibility_m=12_000.0,
        exposure=0.9,
    ),
}


class RenderConfig(StrictModel):
    """Lighting, weather and sensor settings. ``preset`` fills every lighting/weather field
    that is not given explicitly, so ``RenderConfig(preset="dusk", cloud_cover=0)`` is dusk
    without clouds."""

    preset: Preset = "clear"
    sun_elevation_deg: float = Field(ge=-10.0, le=90.0)
    sun_azimuth_deg: float = Field(ge=-360.0, le=360.0, description="from north, clockwise")
    sun_intensity: float = Field(ge=0.0, le=4.0, description="direct sunlight, linear")
    ambient_intensity: float = Field(ge=0.0, le=4.0, description="sky light, linear")
    sky_zenith_rgb: RGB
    sky_horizon_rgb: RGB = Field(description="also the haze colour below the horizon")
    cloud_cover: float = Field(ge=0.0, le=1.0)
    cloud_altitude_m: float = Field(1500.0, gt=0.0)
    cloud_scale_m: float = Field(2500.0, gt=0.0, description="size of the largest cloud blobs")
    cloud_wind_mps: tuple[float, float] = Field((4.0, 2.0), description="cloud drift, north/east")
    visibility_m: float = Field(gt=0.0, description="2 % contrast distance (haze)")
    ground_texel_m: float = Field(1.5, gt=0.0, description="ground texture scale, m per texel")
    exposure: float = Field(gt=0.0, le=10.0, description="linear gain on all light")
    noise_std: float = Field(2.0, ge=0.0, le=50.0, description="sensor noise, grey levels")
    blur_sigma_px: float = Field(0.5, ge=0.0, le=5.0, description="optical blur")
    motion_blur: bool = False
    exposure_time_s: float = Field(1.0 / 250.0, gt=0.0, le=1.0)

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("preset", "clear") in PRESETS:
            return {**PRESETS[data.get("preset", "clear")], **data}
        return data  # an unknown preset is then reported by the Literal check

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit NED vector toward the sun."""
        el, az = np.radians(self.sun_elevation_deg), np.radians(self.sun_azimuth_deg)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])

    @property
    def sun_rgb(self) -> np.ndarray:
        """Sunlight colour: white high up, reddened through the long air path near the horizon."""
        k = np.exp(-max(self.sun_elevation_deg, 0.0) / 8.0)
        return np.array([1.0, 1.0 - 0.3 * k, 1.0 - 0.6 * k])


@dataclass
class IntruderPose:
    """An intruder in the world: NED position (3,), body→world rotation (3, 3), shape."""

    position: np.ndarray
    body_to_world: np.ndarray
    shape: list[Primitive]


@dataclass
class Scene:
    """What one camera sees at one instant. ``angular_rate`` (rad/s, camera frame) drives the
    motion blur; ``time`` (s) drifts the clouds."""

    camera_position: np.ndarray
    camera_to_world: np.ndarray
    intruders: list[IntruderPose] = field(default_factory=list)
    time: float = 0.0
    angular_rate: np.ndarray | None = None


@dataclass
class IntruderTruth:
    """Ground truth of one intruder (the same meanings as in :class:`GroundTruth`)."""

    pixels: int
    area_px: float
    bbox: tuple[int, int, int, int] | None
    centre_uv: np.ndarray
    range_m: float
    above_horizon: bool
    visible: bool


@dataclass
class GroundTruth:
    """Exact, noise-free truth of a frame.

    ``coverage`` is the supersampled fraction of each pixel covered by intruders (0..1, before
    haze, blur and noise). ``mask`` is ``coverage ≥ 0.5``; an intruder that is in view but so
    small that no pixel reaches 0.5 marks its peak-coverage pixel instead, so a visible target
    is never absent from the mask. ``pixels = mask.sum()`` is the method's O; ``area_px`` is
    the exact projected area in pixels. ``bbox = (x0, y0, x1, y1)`` bounds every covered pixel
    as ``image[y0:y1, x0:x1]``. ``centre_uv`` is the coverage-weighted centroid in centred image
    coordinates (nan when not visible). ``range_m`` and ``above_horizon`` (line of sight above
    the flat-earth horizon, i.e. the intruder is higher than the camera) describe the nearest
    intruder; ``intruders`` has the same per intruder, in scene order.
    """

    coverage: np.ndarray
    mask: np.ndarray
    pixels: int
    area_px: float
    bbox: tuple[int, int, int, int] | None
    centre_uv: np.ndarray
    range_m: float
    above_horizon: bool
    visible: bool
    intruders: list[IntruderTruth] = field(default_factory=list)


@dataclass(frozen=True)
class _TextureLevel:
    """One tileable texture, periodically padded by ``pad`` texels on every side so that the
    ground within ``reach`` of the camera maps inside the array: OpenCV's warp is five times
    slower on texels it must wrap. Beyond that, a constant border (the mean colour) is free;
    it only shows where the haze has already hidden the ground. The level is drawn where the
    ground is nearer than ``far_m``."""

    texture: np.ndarray
    texel_m: float
    tile_texels: int
    pad: int
    border: int
    mean: tuple[float, ...]
    far_m: float = np.inf

    @classmethod
    def padded(cls, tile: np.ndarray, texel_m: float, reach_m: float):
        pad = int(np.ceil(reach_m / texel_m))
        widths = ((pad, pad), (pad, pad)) + ((0, 0),) * (tile.ndim - 2)
        texture = np.pad(tile, widths, mode="wrap")
        mean = tuple(float(c) for c in np.atleast_1d(tile.mean(axis=(0, 1))))
        return cls(texture, texel_m, tile.shape[0], pad, cv2.BORDER_CONSTANT, mean, reach_m)

    @classmethod
    def mip(cls, tile_rgb: np.ndarray, texel_m: float, level: int, reach_m: float):
        """Mip ``level`` (2^level times coarser, area-averaged: no aliasing far away)."""
        size = tile_rgb.shape[0] >> level
        small = cv2.resize(tile_rgb, (size, size), interpolation=cv2.INTER_AREA)
        rgba = cv2.cvtColor(small, cv2.COLOR_RGB2RGBA)  # 4 channels: the fast warp path
        if level == 0:  # the finest level is only used close by: wrap what little strays
            mean = tuple(float(c) for c in rgba.mean(axis=(0, 1)))
            return cls(rgba, texel_m, size, 0, cv2.BORDER_WRAP, mean, reach_m)
        return cls.padded(rgba, texel_m * 2**level, reach_m)


@functools.lru_cache(maxsize=4)
def _textures(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Unlit ground texture and cloud density, cached: they cost ~1 s and depend on the seed
    only (lighting and cover are applied per renderer)."""
    rng = np.random.default_rng(seed)
    return ground_texture(rng), cloud_density(rng)


class _Buffers:
    """Per-worker scratch images. Preallocated because fresh large allocations page-fault on
    every frame, which costs more than the arithmetic."""

    def __init__(self, height: int, width: int) -> None:
        def image(channels: int = 3) -> np.ndarray:
            shape = (height, width, channels) if channels > 1 else (height, width)
            return np.zeros(shape, np.uint8)

        self.frame, self.blurred, self.product, self.texture3 = (image() for _ in range(4))
        self.weight3, self.texture4 = image(), image(4)
        self.scratch4 = image(4)
        self.transmittance, self.alpha, self.weight, self.light = (image(1) for _ in range(4))


class Renderer:
    """Renders :class:`Scene` s seen through ``camera`` under ``config``; see the module doc."""

    def __init__(
        self,
        camera: PinholeCamera,
        config: RenderConfig | None = None,
        seed: int | np.random.Generator = 0,
    ) -> None:
        self.camera = camera
        self.config = config = config or RenderConfig()
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        w, h, f = camera.width, camera.height, camera.focal_px
        self._size = (w, h)
        gain = config.exposure**GAMMA
        self._sun = config.sun_direction
        self._beta = VISIBILITY_CONTRAST / config.visibility_m

        # Light falling on horizontal ground and on cloud tops, as display gains.
        sun_light = config.sun_intensity * max(-self._sun[2], 0.0) * config.sun_rgb
        sky_light = config.ambient_intensity * np.array([0.85, 0.92, 1.0])
        self._sky_light, self._sun_light = sky_light, config.sun_intensity * config.sun_rgb
        ground_gain = (sun_light + sky_light) ** GAMMA * gain

        ground, density = _textures(int(self._rng.integers(2**62)))
        lit = np.clip(ground * ground_gain.astype(np.float32), 0, 255).astype(np.uint8)
        self._ground_levels = [
            _TextureLevel.mip(lit, config.ground_texel_m, level, reach)
            for level, reach in GROUND_LEVELS
        ]

        # Cloud opacity α from density and cover; brightness falls with density (shaded cores).
        self._cloud_scale = config.cloud_scale_m * 4 / CLOUD_TEXELS
        alpha = np.clip((density - (1.0 - config.cloud_cover)) / 0.22, 0.0, 1.0)
        alpha = alpha * alpha * (3.0 - 2.0 * alpha) * min(1.0, 1.5 * config.cloud_cover + 0.4)
        self._cloud = _TextureLevel.padded(
            np.round(alpha * 255).astype(np.uint8), self._cloud_scale, CLOUD_REACH_M
        )
        level = np.arange(256) / 255.0
        top = min(1.0, float(np.mean(sun_light + 1.6 * sky_light)) ** GAMMA * gain)
        self._cloud_lut = np.round(255 * top * (1.0 - 0.45 * level**2) * level).astype(np.uint8)
        self._clouds = config.cloud_cover > 0.0

        # Coarse grid of unit camera rays at the pixel centres of a COARSE-times smaller image.
        coarse_w, coarse_h = -(-w // COARSE), -(-h // COARSE)
        cu = (np.arange(coarse_w) + 0.5) * (w / coarse_w) - w / 2
        cv = (np.arange(coarse_h) + 0.5) * (h / coarse_h) - h / 2
        grid = np.stack(np.meshgrid(cu, cv), axis=-1)
        self._coarse_rays = camera_rays(grid, f).reshape(-1, 3).astype(np.float32)
        self._coarse_shape = (coarse_h, coarse_w)
        # Pixel (x, y, 1) → camera ray (f, u, v).
        self._pixel_to_ray = np.array([[0, 0, f], [1, 0, 0.5 - w / 2], [0, 1, 0.5 - h / 2]])

        self._zenith = np.array(config.sky_zenith_rgb, np.float32) * gain
        self._horizon = np.array(config.sky_horizon_rgb, np.float32) * gain
        self._glow = (config.sun_rgb * gain * (0.25 + 0.5 * config.sun_intensity)).astype(
            np.float32
        )

        # Sensor noise: a buffer twice the frame, read at a random offset each frame.
        noise = np.round(self._rng.normal(0.0, config.noise_std, (2 * h, 2 * w, 3)))
        self._noise_up = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_down = np.clip(-noise, 0, 255).astype(np.uint8)
        self._blur = _gaussian_size(config.blur_sigma_px)

        self._workers = min(2, os.cpu_count() or 1)
        self._buffers = [_Buffers(h, w) for _ in range(self._workers)]
        self._pool: ThreadPoolExecutor | None = None

    # ----------------------------------------------------------------------------- interface

    def render(self, scene: Scene) -> tuple[np.ndarray, GroundTruth]:
        """One frame: RGB image (H, W, 3) uint8 and its ground truth."""
        images, truths = self.render_batch([scene])
        return images[0], truths[0]

    def render_batch(
        self, scenes: list[Scene], out: np.ndarray | None = None
    ) -> tuple[np.ndarray, list[GroundTruth]]:
        """Many frames at once: images (N, H, W, 3) uint8 (written into ``out`` if given, which
        saves the allocation) and one ground truth per scene, split over two threads."""
        w, h = self._size
        n = len(scenes)
        if out is None:
            out = np.empty((n, h, w, 3), np.uint8)
        elif out.shape != (n, h, w, 3) or out.dtype != np.uint8:
            raise RenderError(f"out must be a ({n}, {h}, {w}, 3) uint8 array, got {out.shape}")
        offsets = self._rng.integers(0, (h, w), size=(n, 2))  # drawn in order: deterministic
        truths: list[GroundTruth | None] = [None] * n
        chunks = np.array_split(np.arange(n), self._workers if n >= 8 else 1)
        jobs = [(chunk, self._buffers[k]) for k, chunk in enumerate(chunks) if len(chunk)]

        def work(job: tuple[np.ndarray, _Buffers]) -> None:
            chunk, buffers = job
            self._render_chunk(
                [scenes[i] for i in chunk],
                out[chunk[0] : chunk[-1] + 1],
                offsets[chunk],
                buffers,
                truths,
                int(chunk[0]),
            )

        if len(jobs) == 1:
            work(jobs[0])
        else:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self._workers, thread_name_prefix="render")
            list(self._pool.map(work, jobs))
        return out, truths  # type: ignore[return-value]

    # ------------------------------------------------------------------------------ internals

    def _render_chunk(self, scenes, out, offsets, buffers, truths, first) -> None:
        for scene in scenes:
            _check_scene(scene)
        positions = np.array([s.camera_position for s in scenes], dtype=np.float64)
        rotations = np.array([s.camera_to_world for s in scenes], dtype=np.float64)
        sky, transmittance = self._smooth_terms(positions, rotations)
        for k, scene in enumerate(scenes):
            truths[first + k] = self._render_one(
                scene, sky[k], transmittance[k], offsets[k], buffers, out[k]
            )

    def _smooth_terms(self, positions: np.ndarray, rotations: np.ndarray):
        """Sky/haze colour (N, h, w, 3) and transmittance (N, h, w) uint8 on the coarse grid."""
        n = len(positions)
        direction = self._coarse_rays @ rotations.astype(np.float32).transpose(0, 2, 1)
        down = direction[..., 2]  # (N, P): sine of the depression angle
        height = (-positions[:, 2]).astype(np.float32)[:, None]
        cfg = self.config

        blend = np.exp(np.maximum(-down, 0.0) * np.float32(-1.0 / 0.14))[..., None]
        sky = self._zenith + (self._horizon - self._zenith) * blend
        cos_sun = direction @ self._sun.astype(np.float32)
        glow = 0.55 * np.exp((cos_sun - 1.0) * np.float32(1 / 0.002)) + 0.22 * np.exp(
            (cos_sun - 1.0) * np.float32(1 / 0.05)
        )
        sky += self._glow * glow[..., None]

        with np.errstate(divide="ignore", over="ignore"):
            ground_path = np.where(down > 1e-6, height / down, np.inf)
            cloud_height = np.maximum(np.float32(cfg.cloud_altitude_m) - height, 0.0)
            cloud_path = np.where(down < -1e-6, cloud_height / -down, np.inf)
        path = np.where(down > 0.0, ground_path, cloud_path)
        transmittance = np.exp(path * np.float32(-self._beta))
        shape = (n, *self._coarse_shape)
        sky8 = np.clip(sky * 255.0 + 0.5, 0, 255).astype(np.uint8).reshape(*shape, 3)
        trans8 = (transmittance * 255.0 + 0.5).astype(np.uint8).reshape(shape)
        return sky8, trans8

    def _render_one(self, scene, sky, transmittance, offset, buf: _Buffers, out) -> GroundTruth:
        w, h = self._size
        frame = buf.frame
        cv2.resize(sky, (w, h), dst=frame, interpolation=cv2.INTER_LINEAR)
        cv2.resize(transmittance, (w, h), dst=buf.transmittance, interpolation=cv2.INTER_LINEAR)

        position, rotation = scene.camera_position, scene.camera_to_world
        homography = rotation @ self._pixel_to_ray  # pixel → world ray direction
        horizon = homography[2]  # world-down component of the ray: > 0 is ground
        ground_poly = _clip_rect(horizon, w, h, 1.0)
        sky_poly = _clip_rect(horizon, w, h, -1.0)

        if sky_poly is not None:
            self._draw_sun(frame, rotation)
        if ground_poly is not None:
            self._draw_ground(buf, position, homography, ground_poly, sky_poly)
        if sky_poly is not None and self._clouds and -position[2] < self.config.cloud_altitude_m:
            self._draw_clouds(buf, position, homography, sky_poly, ground_poly, scene.time)

        truth = self._draw_intruders(frame, scene)
        self._sensor(buf, scene, offset, out)
        return truth

    @staticmethod
    def _plane_homography(homography, position, depth, level: _TextureLevel, drift=(0.0, 0.0)):
        """Pixel → texel homography of the horizontal plane ``depth`` metres below the camera
        (negative: above). The camera's own texel is put ``level.pad`` texels into the padded
        tile, so texel coordinates stay within the array (OpenCV's fast path)."""
        scale = level.texel_m
        tile = level.tile_texels * scale
        north, east = position[0] - drift[0], position[1] - drift[1]
        east0 = east - east % tile - level.pad * scale
        north0 = north - north % tile - level.pad * scale
        # texel ∝ ((east − east0)·d_z + depth·d_e, (north − north0)·d_z + depth·d_n, d_z)
        d_n, d_e, d_z = homography
        return np.stack(
            [
                ((east - east0) * d_z + depth * d_e) / scale,
                ((north - north0) * d_z + depth * d_n) / scale,
                d_z,
            ]
        )

    def _draw_ground(self, buf, position, homography, ground_poly, sky_poly) -> None:
        """Warp the ground mip levels, each over its band of distance (far first; nearer bands
        are copied in through a band mask), then haze the result."""
        w, h = self._size
        x0, y0, x1, y1 = _poly_roi(ground_poly, w, h)
        roi = (slice(y0, y1), slice(x0, x1))
        altitude = -position[2]
        ground_line = homography[2]
        focal = self.camera.focal_px
        for index, level in enumerate(reversed(self._ground_levels)):
            if index == 0:  # the farthest level fills the whole ground box
                bx0, by0, bx1, by1, target = x0, y0, x1, y1, buf.texture4
            else:  # the band nearer than far_m: the ray's depression sine exceeds that of far_m
                sine = altitude / np.hypot(altitude, level.far_m)
                line = ground_line - np.array([0.0, 0.0, focal * sine])
                band = _clip_rect(line, w, h, 1.0)
                if band is None:
                    continue
                bx0, by0, bx1, by1 = _poly_roi(band, w, h)
                if bx0 >= bx1 or by0 >= by1:
                    continue
                target = buf.scratch4
            to_texel = self._plane_homography(homography, position, altitude, level)
            cv2.warpPerspective(
                level.texture,
                to_texel @ _shift(bx0, by0),
                (bx1 - bx0, by1 - by0),
                dst=target[by0:by1, bx0:bx1],
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=level.border,
                borderValue=level.mean,
            )
            if index:
                mask = buf.alpha[by0:by1, bx0:bx1]
                mask[...] = 0
                cv2.fillConvexPoly(
                    mask, np.round((band - (bx0, by0)) * 16).astype(np.int32), 255, cv2.LINE_8, 4
                )
                cv2.copyTo(target[by0:by1, bx0:bx1], mask, buf.texture4[by0:by1, bx0:bx1])
        texture4 = buf.texture4[roi]
        frame, texture, weight = buf.frame[roi], buf.texture3[roi], buf.weight3[roi]
        cv2.cvtColor(texture4, cv2.COLOR_RGBA2RGB, dst=texture)
        cv2.subtract(frame, texture, dst=texture)  # S − G ≥ 0: the haze can only lighten
        if sky_poly is not None:  # the warp's rows above the horizon are not ground
            _fill(texture, sky_poly, x0, y0)
        cv2.cvtColor(buf.transmittance[roi], cv2.COLOR_GRAY2RGB, dst=weight)
        cv2.multiply(texture, weight, dst=texture, scale=1 / 255)
        cv2.subtract(frame, texture, dst=frame)

    def _draw_clouds(self, buf, position, homography, sky_poly, ground_poly, time) -> None:
        x0, y0, x1, y1 = _poly_roi(sky_poly, *self._size)
        wind = np.asarray(self.config.cloud_wind_mps) * time
        depth = -position[2] - self.config.cloud_altitude_m
        to_texel = self._plane_homography(homography, position, depth, self._cloud, wind)
        roi = (slice(y0, y1), slice(x0, x1))
        alpha, weight, light = buf.alpha[roi], buf.weight[roi], buf.light[roi]
        cv2.warpPerspective(
            self._cloud.texture,
            to_texel @ _shift(x0, y0),
            (x1 - x0, y1 - y0),
            dst=alpha,
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
        )
        if ground_poly is not None:
            _fill(alpha, ground_poly, x0, y0)
        transmittance = buf.transmittance[roi]
        cv2.multiply(alpha, transmittance, dst=weight, scale=1 / 255)  # αT
        cv2.LUT(alpha, self._cloud_lut, dst=light)  # c(α)·α
        cv2.multiply(light, transmittance, dst=light, scale=1 / 255)
        frame, weight3, product = buf.frame[roi], buf.weight3[roi], buf.product[roi]
        cv2.cvtColor(weight, cv2.COLOR_GRAY2RGB, dst=weight3)
        cv2.multiply(frame, weight3, dst=product, scale=1 / 255)
        cv2.subtract(frame, product, dst=frame)
        cv2.cvtColor(light, cv2.COLOR_GRAY2RGB, dst=weight3)
        cv2.add(frame, weight3, dst=frame)

    def _draw_sun(self, frame: np.ndarray, rotation: np.ndarray) -> None:
        """The solar disc (0.53°, drawn at least 1.5 px across so it survives the blur)."""
        if self._sun[2] > -0.005:
            return  # at or below the horizon: hidden by the ground
        x, y, z = rotation.T @ self._sun
        if x <= 0.0:
            return
        w, h = self._size
        f = self.camera.focal_px
        centre = np.array([f * y / x + w / 2 - 0.5, f * z / x + h / 2 - 0.5])
        radius = max(f * np.tan(np.radians(0.265)), 1.5)
        if np.all(centre > -radius - 1) and centre[0] < w + radius and centre[1] < h + radius:
            cv2.circle(
                frame,
                tuple(int(c) for c in np.round(centre * 16)),
                round(radius * 16),
                (255, 255, 250),
                -1,
                cv2.LINE_AA,
                4,
            )

    def _draw_intruders(self, frame: np.ndarray, scene: Scene) -> GroundTruth:
        """Ray-cast, shade and composite every intruder; return the frame's ground truth."""
        w, h = self._size
        f = self.camera.focal_px
        position, rotation = scene.camera_position, scene.camera_to_world
        coverage = np.zeros((h, w), np.float32)
        areas, per_intruder = [], []
        for intruder in scene.intruders:
            relative = rotation.T @ (intruder.position - position)
            areas.append(rays.footprint(intruder.shape, relative, f, w, h))
        for intruder, area in zip(scene.intruders, areas, strict=True):
            own = None
            if area is not None:
                u, v = rays.sample_grid(area, w, h)
                args = (position, rotation, f, u, v, self._sun)
                hits = rays.trace(intruder.shape, intruder.position, intruder.body_to_world, *args)
                for other, other_area in zip(scene.intruders, areas, strict=True):
                    if (
                        other is not intruder
                        and other_area is not None
                        and area.overlaps(other_area)
                    ):
                        front = rays.trace(other.shape, other.position, other.body_to_world, *args)
                        hits.t = np.where(front.t < hits.t, np.inf, hits.t)
                own = self._composite(frame, intruder, area, hits, position)
                coverage[area.row0 : area.row1, area.col0 : area.col1] += own
            per_intruder.append(_truth(own, area, intruder, position, w, h))
        np.minimum(coverage, 1.0, out=coverage)
        return _frame_truth(coverage, per_intruder, areas, w, h)

    def _composite(self, frame, intruder, area, hits, camera_position) -> np.ndarray:
        """Shade the hits, haze them by range and blend them into the frame; return coverage."""
        hit = np.isfinite(hits.t)
        albedo = np.array([p.albedo for p in intruder.shape])[hits.primitive]
        sky_share = 0.5 * (1.0 - hits.cos_down)  # hemispheric sky light: lit from above
        light = (
            np.maximum(hits.cos_sun, 0.0)[..., None] * self._sun_light
            + (0.3 + 0.7 * sky_share)[..., None] * self._sky_light
        )
        radiance = np.where(hit[..., None], albedo * light, 0.0)
        coverage = rays.pixel_means(hit.astype(np.float32), area)
        mean = rays.pixel_means(radiance, area)
        with np.errstate(invalid="ignore", divide="ignore"):
            colour = (mean / coverage[..., None] * self.config.exposure) ** GAMMA * 255.0
        distance = np.linalg.norm(intruder.position - camera_position)
        weight = (coverage * np.exp(-self._beta * distance))[..., None]
        roi = frame[area.row0 : area.row1, area.col0 : area.col1]
        blended = roi * (1.0 - weight) + np.nan_to_num(np.minimum(colour, 255.0)) * weight
        roi[...] = np.round(blended).astype(np.uint8)
        return coverage

    def _sensor(self, buf: _Buffers, scene: Scene, offset: np.ndarray, out: np.ndarray) -> None:
        """Optics then sensor: blur (optical, motion) acts on light, noise on the read-out."""
        image = buf.frame
        if self._blur is not None:
            cv2.GaussianBlur(image, self._blur, self.config.blur_sigma_px, dst=buf.blurred)
            image = buf.blurred
        if self.config.motion_blur and scene.angular_rate is not None:
            kernel = self._motion_kernel(np.asarray(scene.angular_rate, dtype=float))
            if kernel is not None:
                target = buf.product if image is buf.blurred else buf.blurred
                cv2.filter2D(image, -1, kernel, dst=target)
                image = target
        if self.config.noise_std > 0.0:
            (dy, dx), (w, h) = offset, self._size
            cv2.add(image, self._noise_up[dy : dy + h, dx : dx + w], dst=out)
            cv2.subtract(out, self._noise_down[dy : dy + h, dx : dx + w], dst=out)
        else:
            np.copyto(out, image)

    def _motion_kernel(self, rate: np.ndarray) -> np.ndarray | None:
        """Line kernel of the image motion during the exposure. A camera turning at ω moves
        the image centre by (−f·ω_z, f·ω_y) px/s (roll about the optical axis is ignored)."""
        streak = np.array([-rate[2], rate[1]]) * self.camera.focal_px * self.config.exposure_time_s
        length = float(np.hypot(*streak))
        if length < 0.5:
            return None
        size = 2 * int(np.ceil(length / 2)) + 1
        kernel = np.zeros((size, size), np.float32)
        centre = np.array([size // 2, size // 2]) * 16
        ends = np.round(streak / 2 * 16).astype(int)
        cv2.line(kernel, tuple(centre - ends), tuple(centre + ends), 1.0, 1, cv2.LINE_AA, 4)
        return kernel / kernel.sum()


# ---------------------------------------------------------------------------------- helpers


def _check_scene(scene: Scene) -> None:
    if np.shape(scene.camera_position) != (3,) or np.shape(scene.camera_to_world) != (3, 3):
        raise RenderError(
            "Scene.camera_position must be (3,) and camera_to_world (3, 3), got "
            f"{np.shape(scene.camera_position)} and {np.shape(scene.camera_to_world)}"
        )
    if scene.camera_position[2] >= 0.0:
        raise RenderError(
            f"camera must be above the ground (z < 0), got z = {scene.camera_position[2]}"
        )


def _gaussian_size(sigma: float) -> tuple[int, int] | None:
    if sigma < 0.2:
        return None
    k = 2 * int(np.ceil(2.0 * sigma)) + 1
    return (k, k)


def _shift(x0: int, y0: int) -> np.ndarray:
    return np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]])


def _clip_rect(line: np.ndarray, w: int, h: int, side: float) -> np.ndarray | None:
    """The image rectangle (pixel-centre coordinates, one pixel of margin) clipped to the
    half-plane ``side · line·(x, y, 1) ≥ 0`` (Sutherland–Hodgman), or None if empty."""
    corners = np.array([[-1.5, -1.5], [w + 0.5, -1.5], [w + 0.5, h + 0.5], [-1.5, h + 0.5]])
    values = side * (corners @ line[:2] + line[2])
    points = []
    for i in range(4):
        j = (i + 1) % 4
        if values[i] >= 0.0:
            points.append(corners[i])
        if (values[i] >= 0.0) != (values[j] >= 0.0):
            t = values[i] / (values[i] - values[j])
            points.append(corners[i] + t * (corners[j] - corners[i]))
    return np.array(points) if len(points) >= 3 else None


def _poly_roi(poly: np.ndarray, w: int, h: int) -> tuple[int, int, int, int]:
    x0, y0 = np.floor(poly.min(axis=0) + 0.5).astype(int)
    x1, y1 = np.ceil(poly.max(axis=0) + 0.5).astype(int)
    return max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)


def _fill(image: np.ndarray, poly: np.ndarray, x0: int, y0: int) -> None:
    """Zero the polygon (anti-aliased edge) in an image that starts at pixel (x0, y0)."""
    points = np.round((poly - (x0, y0)) * 16).astype(np.int32)
    cv2.fillConvexPoly(image, points, (0, 0, 0), cv2.LINE_AA, 4)


def _truth(
    coverage, area, intruder: IntruderPose, camera_position, w: int, h: int
) -> IntruderTruth:
    relative = intruder.position - camera_position
    stats = _coverage_stats(coverage, area, w, h)
    return IntruderTruth(
        **stats, range_m=float(np.linalg.norm(relative)), above_horizon=bool(relative[2] < 0.0)
    )


def _coverage_stats(coverage, area, w: int, h: int) -> dict[str, Any]:
    """pixels, area, bbox, centroid and visibility of a coverage crop at ``area``."""
    if coverage is None or not coverage.any():
        return dict(pixels=0, area_px=0.0, bbox=None, centre_uv=np.full(2, np.nan), visible=False)
    rows, cols = np.nonzero(coverage)
    total = float(coverage.sum(dtype=np.float64))
    u = (cols + area.col0 + 0.5 - w / 2) @ coverage[rows, cols] / total
    v = (rows + area.row0 + 0.5 - h / 2) @ coverage[rows, cols] / total
    pixels = max(int(np.count_nonzero(coverage >= 0.5)), 1)
    bbox = (
        area.col0 + int(cols.min()),
        area.row0 + int(rows.min()),
        area.col0 + int(cols.max()) + 1,
        area.row0 + int(rows.max()) + 1,
    )
    return dict(pixels=pixels, area_px=total, bbox=bbox, centre_uv=np.array([u, v]), visible=True)


def _frame_truth(coverage, per_intruder, areas, w: int, h: int) -> GroundTruth:
    """Union truth: the coverage of all intruders, and range/horizon of the nearest one."""
    mask = coverage >= 0.5
    for truth, area in zip(per_intruder, areas, strict=True):
        if truth.visible and area is not None:  # the peak pixel of a sub-threshold target
            crop = coverage[area.row0 : area.row1, area.col0 : area.col1]
            if not (crop >= 0.5).any():
                r, c = np.unravel_index(np.argmax(crop), crop.shape)
                mask[area.row0 + r, area.col0 + c] = True
    shown = [a for a in areas if a is not None]
    union = rays.Footprint(
        min((a.row0 for a in shown), default=0),
        max((a.row1 for a in shown), default=0),
        min((a.col0 for a in shown), default=0),
        max((a.col1 for a in shown), default=0),
        1,
    )
    crop = coverage[union.row0 : union.row1, union.col0 : union.col1]
    stats = _coverage_stats(crop, union, w, h)
    stats["pixels"] = int(np.count_nonzero(mask))
    visible = [t for t in per_intruder if t.visible] or per_intruder
    nearest = min(visible, key=lambda t: t.range_m, default=None)
    return GroundTruth(
        coverage=coverage,
        mask=mask,
        **stats,
        range_m=nearest.range_m if nearest else float("nan"),
        above_horizon=nearest.above_horizon if nearest else False,
        intruders=per_intruder,
    )
