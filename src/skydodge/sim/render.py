"""The camera renderer: sky, sun, clouds, hazy textured ground, intruders and sensor effects,
with exact ground truth for every frame.

How a frame is made (and why it is fast)
----------------------------------------
Everything behind the intruders is a function of the ray direction and two horizontal planes
(the flat-earth ground z = 0 and a cloud layer), so no per-pixel ray casting is needed there:

1. *Smooth terms on a coarse grid.* The sky colour (zenith→horizon gradient plus sun glow, or
   the haze colour below the horizon) and the atmospheric transmittance (ground haze below the
   horizon, cloud haze above it: the two regions are disjoint, so one map holds both) vary
   slowly with direction. They are evaluated on a grid eight times coarser, vectorised over
   the batch, and bilinearly upsampled with ``cv2.resize`` (a grid four times coarser differs
   by a few grey levels in a band along the horizon only, for four times the cost). Both are
   continuous across the horizon (transmittance → 0 there, the haze colour is the horizon's).
2. *Planes by homography.* A plane maps to the image by a homography, so the ground texture
   and the cloud layer are each warped with ``cv2.warpPerspective``, each over the bounding
   box of its side of the horizon only. The ground uses area-averaged mip levels, each warped
   over its own band of distance only (the band edges are straight lines in the image).
   Texture size matters more than pixel count: a warp that minifies a large texture misses
   the cache on every pixel, so the far bands use small, coarse levels. What is soft anyway,
   the clouds and the far, hazed ground band, is warped at half resolution and upsampled
   bilinearly (a quarter of the pixels, and of the cache misses). The horizon itself is a
   half-plane edge, drawn as an anti-aliased polygon at full resolution, so it is sharp and
   exact for any roll and pitch.
3. *Compositing in uint8* with OpenCV's saturating arithmetic into preallocated buffers:
   ground ``L = S − (S − G)·T`` (airlight S, texture G, transmittance T; the ground albedo is
   darker than the haze), clouds ``L = S·(1 − αT) + c(α)·αT``.
4. *Intruders* are ray-cast exactly, only inside the projected bounding boxes of their
   primitives, supersampled (see :mod:`skydodge.sim.render_intruders`), shaded Lambertian +
   hemispheric sky light, hazed by their range, and composited with their coverage. Most are
   a few pixels, where the cost is the number of NumPy calls, so all the intruders of a batch
   are cast, shaded and measured (ground truth) together, with one set of calls.
5. *Sensor*: optical Gaussian blur, optional motion blur from the camera's angular rate, and
   Gaussian noise taken from a pre-generated buffer at a random offset. Exposure is folded into
   every colour and texture once, at construction. A monochrome camera (``CameraConfig.colour
   = "grey"``, the ``daa`` presets) takes the luminance before the blur, reads out one noisy
   value a pixel, and writes it to all three channels of the (H, W, 3) frame.

Bounded memory
--------------
Every camera, 320 × 240 to 2448 × 2048 (``sim/presets.py``), is drawn with the same exact
truth. The frame's own buffers scale with its pixels (about 180 MB for a renderer at
2448 × 2048, and 40 MB a frame for the image and its truth); the one part that would not stay
bounded is the intruder cast, whose rays and per-pixel sums grow with the target's image: a
target filling a 5-megapixel frame casts 80 M rays, 13 GB at once. So the intruders are first
*planned* (windows and pair boxes, no rays), which prices each frame's cast
(:data:`SAMPLE_BYTES` a ray …); frames are then cast together up to ``cast_budget``
(:data:`CAST_BUDGET_BYTES`), and a frame over it on its own is cast, composited and measured in
bands of image rows, each within the budget. A band is a clip of the plan's windows: every
ray is cast and resolved exactly as in one cast, every pixel's rays lie in one band, and the
truth's sums carry over from band to band in the same order (``_add_up``), so the frame and its
truth are the same to the last bit (the test suite checks it, one row a band). At the usual
sizes a batch is one cast, as it always was. The noise buffer is drawn a few rows at a time
(the same numbers), not as one float64 array of four frames.

The lit textures and the noise buffer (~35 MB together at 320 × 240) are cached by seed and
lighting, so a second renderer with the same seed (an environment's seeded reset) is made in a
millisecond.
``render_batch`` deals frames to two threads; each casts its frames' intruders together, and
the rest of the per-frame work is almost all OpenCV calls, which release the GIL (how much
that gains depends on the machine's cores). Per-frame Python is kept to plain floats: NumPy
scalars in the polygon and homography arithmetic cost more than some of the OpenCV calls.

The cloud layer is a plane at ``cloud_altitude_m`` rather than a dome at infinity: a real
stratocumulus deck foreshortens toward the horizon and drifts past with parallax, which a
plane reproduces for the price of one homography. An ownship above the layer sees no clouds.

Colours are display-referred (sRGB-like, 0..1 in the config); intruder albedos are linear and
gamma-encoded after shading; ``exposure`` is a linear gain.

Determinism: the textures and the noise buffer come from the seed; each frame then draws its
noise offset from the renderer's Generator, so frame N depends on the seed *and* on how many
frames were rendered before it (in call order; within a batch, in scene order), not on how a
batch is split over threads.
"""

from __future__ import annotations

import functools
import math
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
# altitudes of a few hundred metres. The last level reaches to where haze hides the ground;
# it is coarse (48 m texels, 5 MB padded), which is what keeps its warp in the cache.
GROUND_LEVELS = ((0, 450.0), (2, 3_000.0), (5, 25_000.0))
CLOUD_REACH_M = 25_000.0
CLOUD_LEVEL = 2  # cloud mip: 40 m texels (one per cell of the finest noise octave), soft
COARSE = 8  # the smooth terms are evaluated every COARSE pixels
GAMMA = 1.0 / 2.2
VISIBILITY_CONTRAST = 3.912  # −ln(0.02): meteorological visibility is where contrast falls to 2 %
# Bounded memory (module doc): what one intruder cast may hold, and what it holds per sample
# cast (a pair box's), per sample of a window (its nearest hit) and per footprint pixel.
CAST_BUDGET_BYTES = 256 << 20
SAMPLE_BYTES, WINDOW_BYTES, PIXEL_BYTES = 224, 32, 256
COMPOSITE_PIXELS = 1 << 18  # pixels composited at once (float products)
NOISE_CHUNK = 1 << 21  # noise values drawn at once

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
        preset = data.get("preset", "clear") if isinstance(data, dict) else None
        if isinstance(preset, str) and preset in PRESETS:
            return {**PRESETS[preset], **data}
        return data  # an unknown preset (or a list …) is then reported by the Literal check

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
class _Cast:
    """One intruder's footprint ``[row0:row1, col0:col1]``, its coverage there (float32) and
    mask (as in :class:`GroundTruth`, of this intruder alone), and its composite: the frame
    becomes ``frame·keep + add`` (coverage-weighted, hazed colour)."""

    row0: int
    row1: int
    col0: int
    col1: int
    coverage: np.ndarray
    mask: np.ndarray
    keep: np.ndarray
    add: np.ndarray


@dataclass(frozen=True)
class _Footprint:
    """The pixel rectangle ``[row0:row1, col0:col1]`` of an intruder's whole footprint."""

    row0: int
    row1: int
    col0: int
    col1: int


class _Tally:
    """The truth sums of G intruders, added up over the casts (bands) of their footprints."""

    def __init__(self, count: int) -> None:
        big = np.iinfo(np.int64).max
        self.area, self.u_sum, self.v_sum = (np.zeros(count) for _ in range(3))
        self.full = np.zeros(count, np.int64)
        self.bbox = np.array([[big], [big], [-1], [-1]], np.int64).repeat(count, axis=1)
        self.peak = np.full(count, -1.0, np.float32)
        self.peak_row, self.peak_col = np.zeros(count, np.int64), np.zeros(count, np.int64)
        self.shown = np.zeros(count, bool)
        self.faint = np.zeros(count, bool)


class _Casting:
    """The intruders of a batch of frames (``items``: frame, camera position, camera→world,
    position, body→world, shape), their plan, and their casts: per frame a list of (cast,
    truth), except the ``banded`` frames, cast band by band as they are drawn."""

    def __init__(self, items: list, frames: int) -> None:
        self.items = items
        self.frame = np.array([item[0] for item in items], np.int64)
        self.plan: rays.Plan | None = None
        self.relative = self.distance = self.fade = np.zeros(0)
        self.banded: set[int] = set()
        self.casts: list[list[tuple[_Cast | None, IntruderTruth]]] = [[] for _ in range(frames)]


def _add_up(total: np.ndarray, owner: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``total + bincount(owner, weights)``, added in the same order as a bincount of the
    earlier bands' weights followed by these (``bincount`` adds in input order), so that a
    footprint cast in bands sums to the very same floats as cast whole."""
    count = len(total)
    index = np.concatenate([np.arange(count), owner])
    return np.bincount(index, np.concatenate([total, weights]), minlength=count)


def _intruder_costs(plan: rays.Plan) -> np.ndarray:
    """Bytes a cast of each intruder (G,) holds at its peak, about (:data:`SAMPLE_BYTES` …)."""
    count = len(plan.samples)
    pairs = np.bincount(plan.window_of, plan.pair_samples(), minlength=count)
    window = plan.window
    windows = (window[1] - window[0]) * (window[3] - window[2])
    row0, row1, col0, col1 = plan.footprint()
    pixels = (row1 - row0) * (col1 - col0)
    return pairs * SAMPLE_BYTES + windows * WINDOW_BYTES + pixels * PIXEL_BYTES


def _row_costs(plan: rays.Plan, select: np.ndarray, height: int) -> np.ndarray:
    """Bytes a cast of the ``select`` ed intruders holds for each image row (height,)."""
    s = plan.samples
    pairs = select[plan.window_of]
    owner, box = plan.window_of[pairs], plan.box[:, pairs]
    start, end = box[0] // s[owner], -(-box[1] // s[owner])
    per_row = [(box[3] - box[2]) * s[owner] * SAMPLE_BYTES]
    row0, row1, col0, col1 = (part[select] for part in plan.footprint())
    window = plan.window[:, select]
    per_row.append((window[3] - window[2]) * s[select] * WINDOW_BYTES + (col1 - col0) * PIXEL_BYTES)
    starts, ends = np.concatenate([start, row0]), np.concatenate([end, row1])
    costs = np.concatenate(per_row).astype(float)
    steps = np.zeros(height + 1)
    np.add.at(steps, starts, costs)
    np.add.at(steps, ends, -costs)
    return np.maximum(np.cumsum(steps[:-1]), 0.0)


def _bands(row_costs: np.ndarray, budget: float) -> list[tuple[int, int]]:
    """Consecutive row bands ``(first, end)`` of the image whose costs stay within ``budget``
    (a row over it on its own is a band), leaving out bands that cost nothing."""
    total = np.cumsum(row_costs)
    bands, start, height = [], 0, len(row_costs)
    while start < height:
        before = float(total[start - 1]) if start else 0.0
        end = int(np.searchsorted(total, before + budget, side="right"))
        end = min(max(end, start + 1), height)
        if total[end - 1] > before:
            bands.append((start, end))
        start = end
    return bands


def _single_truth(coverage, mask, truth: IntruderTruth) -> GroundTruth:
    """The truth of a frame with one intruder: the intruder's own."""
    stats = {k: getattr(truth, k) for k in ("pixels", "area_px", "bbox", "visible")}
    return GroundTruth(
        coverage=coverage,
        mask=mask,
        **stats,
        centre_uv=truth.centre_uv,
        range_m=truth.range_m,
        above_horizon=truth.above_horizon,
        intruders=[truth],
    )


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


@functools.lru_cache(maxsize=2)
def _ground_levels(seed: int, gain: RGB, texel_m: float) -> tuple[_TextureLevel, ...]:
    """The lit, padded ground mip levels (~30 MB), cached so that renderers with the same seed
    and lighting (an environment resets with a fresh renderer) share them."""
    lit = np.clip(_textures(seed)[0] * np.float32(gain), 0, 255).astype(np.uint8)
    levels = tuple(_TextureLevel.mip(lit, texel_m, level, reach) for level, reach in GROUND_LEVELS)
    for level in levels:
        level.texture.setflags(write=False)
    return levels


@functools.lru_cache(maxsize=2)
def _cloud_level(seed: int, cover: float, texel_m: float) -> _TextureLevel:
    """Cloud opacity α (uint8, padded, ~2 MB) from density and cover, cached like the ground."""
    density = _textures(seed)[1]
    size = CLOUD_TEXELS >> CLOUD_LEVEL
    density = cv2.resize(density, (size, size), interpolation=cv2.INTER_AREA)
    alpha = np.clip((density - (1.0 - cover)) / 0.22, 0.0, 1.0)
    alpha = alpha * alpha * (3.0 - 2.0 * alpha) * min(1.0, 1.5 * cover + 0.4)
    level = _TextureLevel.padded(np.round(alpha * 255).astype(np.uint8), texel_m, CLOUD_REACH_M)
    level.texture.setflags(write=False)
    return level


@functools.lru_cache(maxsize=4)
def _noise(
    seed: int, std: float, height: int, width: int, channels: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """Sensor noise buffer of twice the frame size, as its positive and negative parts, drawn
    a few rows at a time (the same numbers as in one draw, without the float64 copies of the
    whole buffer that would be 1.5 GB at 2448 × 2048)."""
    rng = np.random.default_rng(seed)
    shape = (2 * height, 2 * width, channels)[: 3 if channels > 1 else 2]
    up, down = np.empty(shape, np.uint8), np.empty(shape, np.uint8)
    step = max(1, NOISE_CHUNK // (2 * width * channels))
    for top in range(0, shape[0], step):
        noise = np.round(rng.normal(0.0, std, (min(step, shape[0] - top), *shape[1:])))
        up[top : top + step] = np.clip(noise, 0, 255)
        down[top : top + step] = np.clip(-noise, 0, 255)
    up.setflags(write=False)
    down.setflags(write=False)
    return up, down


class _Buffers:
    """Per-worker scratch images. Preallocated because fresh large allocations page-fault on
    every frame, which costs more than the arithmetic."""

    def __init__(self, height: int, width: int, grey: bool = False) -> None:
        def image(channels: int = 3) -> np.ndarray:
            shape = (height, width, channels) if channels > 1 else (height, width)
            return np.zeros(shape, np.uint8)

        self.frame, self.product, self.texture3 = (image() for _ in range(3))
        # The sensor's scratch images (the clouds' product is free by then), or three of one
        # channel for a monochrome camera.
        self.sensor = [image(1) for _ in range(3)] if grey else [image(), self.product]
        self.weight3, self.texture4 = image(), image(4)
        self.scratch4 = image(4)
        self.transmittance, self.alpha, self.weight, self.light = (image(1) for _ in range(4))
        half = ((height + 1) // 2, (width + 1) // 2)
        self.half_alpha, self.half4 = np.zeros(half, np.uint8), np.zeros((*half, 4), np.uint8)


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
        ground_gain = tuple(float(g) for g in (sun_light + sky_light) ** GAMMA * gain)

        texture_seed, noise_seed = (int(x) for x in self._rng.integers(2**62, size=2))
        self._ground = _ground_levels(texture_seed, ground_gain, config.ground_texel_m)
        self._cloud_scale = config.cloud_scale_m * 4 / CLOUD_TEXELS * 2**CLOUD_LEVEL
        self._cloud = _cloud_level(texture_seed, config.cloud_cover, self._cloud_scale)
        # Cloud brightness falls with density (shaded cores): light c(α)·α per opacity level.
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
        self._rect = [(-1.5, -1.5), (w + 0.5, -1.5), (w + 0.5, h + 0.5), (-1.5, h + 0.5)]

        self._zenith = np.array(config.sky_zenith_rgb, np.float32) * gain
        self._horizon = np.array(config.sky_horizon_rgb, np.float32) * gain
        self._glow = (config.sun_rgb * gain * (0.25 + 0.5 * config.sun_intensity)).astype(
            np.float32
        )

        # Sensor noise: a buffer twice the frame, read at a random offset each frame; one
        # channel for a monochrome camera (its read-out is one value a pixel).
        self._grey = camera.config.colour == "grey"
        channels = 1 if self._grey else 3
        self._noise_up, self._noise_down = _noise(noise_seed, config.noise_std, h, w, channels)
        self._blur = _gaussian_size(config.blur_sigma_px)

        self._workers = min(2, os.cpu_count() or 1)
        self._buffers: list[_Buffers | None] = [None] * self._workers  # made on first use
        self._pool: ThreadPoolExecutor | None = None
        self.cast_budget = CAST_BUDGET_BYTES  # what one intruder cast may hold (module doc)

    # ----------------------------------------------------------------------------- interface

    @property
    def grey(self) -> bool:
        """A monochrome camera: frames hold three equal channels."""
        return self._grey

    def reseed(self, seed: int | np.random.Generator) -> None:
        """Restart the per-frame random stream (the noise offsets) without rebuilding textures:
        after ``reseed(s)`` the N-th frame depends only on the textures, ``s`` and N. This is
        how an environment's seeded reset stays reproducible at no cost."""
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    def render(self, scene: Scene) -> tuple[np.ndarray, GroundTruth]:
        """One frame: RGB image (H, W, 3) uint8 and its ground truth."""
        images, truths = self.render_batch([scene])
        return images[0], truths[0]

    def render_batch(
        self, scenes: list[Scene], out: np.ndarray | None = None
    ) -> tuple[np.ndarray, list[GroundTruth]]:
        """Many frames at once: images (N, H, W, 3) uint8 (written into ``out`` if given, which
        saves the allocation) and one ground truth per scene.

        Frames are dealt to two threads in turn (frame i to thread i mod 2). Nearly all of a
        frame's time is spent in OpenCV calls, which release the GIL, so the threads overlap.
        Each frame depends only on its scene and its noise offset (drawn here, in order), so
        the result does not depend on the split.
        """
        w, h = self._size
        n = len(scenes)
        if out is None:
            out = np.empty((n, h, w, 3), np.uint8)
        elif out.shape != (n, h, w, 3) or out.dtype != np.uint8:
            raise RenderError(f"out must be a ({n}, {h}, {w}, 3) uint8 array, got {out.shape}")
        for scene in scenes:
            _check_scene(scene)
        offsets = self._rng.integers(0, (h, w), size=(n, 2))  # drawn in order: deterministic
        # One zeroed block for the whole batch (fresh pages would fault in, one by one, under
        # every target, which costs more than clearing them in one go).
        coverage, mask = np.zeros((n, h, w), np.float32), np.zeros((n, h, w), bool)
        truths: list[GroundTruth | None] = [None] * n
        workers = self._workers if n >= 8 else 1

        def work(worker: int) -> None:
            frames = range(worker, n, workers)
            positions = np.array([scenes[i].camera_position for i in frames], np.float64)
            rotations = np.array([scenes[i].camera_to_world for i in frames], np.float64)
            sky, transmittance = self._smooth_terms(positions, rotations)
            casting = self._casting([scenes[i] for i in frames])
            buffers = self._worker_buffers(worker)
            for k, i in enumerate(frames):
                truths[i] = self._render_one(
                    scenes[i],
                    casting,
                    k,
                    sky[k],
                    transmittance[k],
                    offsets[i],
                    buffers,
                    out[i],
                    coverage[i],
                    mask[i],
                )

        if workers == 1:
            work(0)
        else:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self._workers, thread_name_prefix="render")
            list(self._pool.map(work, range(workers)))
        return out, truths  # type: ignore[return-value]

    # ------------------------------------------------------------------------------ internals

    def _worker_buffers(self, worker: int) -> _Buffers:
        buffers = self._buffers[worker]
        if buffers is None:  # a worker's own, so no two threads make the same one
            w, h = self._size
            buffers = self._buffers[worker] = _Buffers(h, w, self._grey)
        return buffers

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

    def _render_one(
        self, scene, casting, k, sky, transmittance, offset, buf: _Buffers, out, coverage, mask
    ) -> GroundTruth:
        w, h = self._size
        frame = buf.frame
        cv2.resize(sky, (w, h), dst=frame, interpolation=cv2.INTER_LINEAR)
        cv2.resize(transmittance, (w, h), dst=buf.transmittance, interpolation=cv2.INTER_LINEAR)

        position, rotation = scene.camera_position, scene.camera_to_world
        homography = rotation @ self._pixel_to_ray  # pixel → world ray direction
        horizon = tuple(homography[2].tolist())  # world-down component of the ray: > 0 is ground
        ground_poly = _clip(self._rect, horizon)
        sky_poly = _clip(self._rect, (-horizon[0], -horizon[1], -horizon[2]))

        if sky_poly:
            self._draw_sun(frame, rotation)
        if ground_poly:
            self._draw_ground(buf, position, homography, ground_poly, sky_poly)
        if sky_poly and self._clouds and -position[2] < self.config.cloud_altitude_m:
            self._draw_clouds(buf, position, homography, sky_poly, ground_poly, scene.time)

        if k in casting.banded:
            truth = self._draw_banded(frame, casting, k, coverage, mask)
        else:
            truth = self._draw_intruders(frame, casting.casts[k], coverage, mask, w, h)
        self._sensor(buf, scene, offset, out)
        return truth

    @staticmethod
    def _plane_homography(homography, position, depth, level: _TextureLevel, drift=(0.0, 0.0)):
        """Pixel → texel homography of the horizontal plane ``depth`` metres below the camera
        (negative: above). The camera's own texel is put ``level.pad`` texels into the padded
        tile, so texel coordinates stay within the array (OpenCV's fast path)."""
        scale = level.texel_m
        tile = level.tile_texels * scale
        north, east = float(position[0] - drift[0]), float(position[1] - drift[1])
        east = east % tile + level.pad * scale  # the camera's offset from the array's corner
        north = north % tile + level.pad * scale
        # texel ∝ (east·d_z + depth·d_e, north·d_z + depth·d_n, d_z), homography rows d_n, d_e, d_z
        rows = np.array([[0.0, depth, east], [depth, 0.0, north], [0.0, 0.0, scale]]) / scale
        return rows @ homography

    def _draw_ground(self, buf, position, homography, ground_poly, sky_poly) -> None:
        """Warp each ground mip level over its own band of distance, then haze the result.

        The ground nearer than a distance d is a half-plane of the image: where the ray's
        down component exceeds f·sin(depression of d). Levels are drawn far to near; the
        farthest straight into the texture buffer, each nearer one through a mask of its
        half-plane. Each warp covers only the box of its band (widened by two pixels on the
        far side and one all round, so that no ground pixel is left unwritten).
        """
        w, h = self._size
        x0, y0, x1, y1 = _poly_roi(ground_poly, w, h)
        altitude = float(-position[2])
        a, b, c = homography[2].tolist()
        focal = float(self.camera.focal_px)
        margin = 2.0 * math.hypot(a, b)  # two pixels, in units of the line's value
        # near[i]: the half-plane nearer than level i's far_m (the farthest: all the ground).
        near = [
            (a, b, c - focal * altitude / math.hypot(altitude, level.far_m))
            for level in self._ground[:-1]
        ] + [(a, b, c)]
        for i in reversed(range(len(self._ground))):
            nearer = _clip(ground_poly, near[i]) if i < len(near) - 1 else ground_poly
            band = nearer
            if i > 0 and band:  # not nearer than the next level, give or take the margin
                la, lb, lc = near[i - 1]
                band = _clip(band, (-la, -lb, margin - lc))
            if not band:
                continue
            bx0, by0, bx1, by1 = _poly_roi(band, w, h, grow=1, within=(x0, y0, x1, y1))
            if bx0 >= bx1 or by0 >= by1:
                continue
            farthest = i == len(self._ground) - 1
            level = self._ground[i]
            to_texel = self._plane_homography(homography, position, altitude, level)
            if farthest:  # hazed and coarse: half resolution
                box = (bx0, by0, bx1, by1)
                _warp_half(level, to_texel, box, buf.texture4, buf.half4)
                continue
            crop = (slice(by0, by1), slice(bx0, bx1))
            cv2.warpPerspective(
                level.texture,
                to_texel @ _shift(bx0, by0),
                (bx1 - bx0, by1 - by0),
                dst=buf.scratch4[crop],
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=level.border,
                borderValue=level.mean,
            )
            mask = buf.alpha[crop]
            mask[...] = 0
            _fill(mask, nearer, bx0, by0, 255, cv2.LINE_8)
            cv2.copyTo(buf.scratch4[crop], mask, buf.texture4[crop])
        roi = (slice(y0, y1), slice(x0, x1))
        texture4 = buf.texture4[roi]
        frame, texture, weight = buf.frame[roi], buf.texture3[roi], buf.weight3[roi]
        cv2.cvtColor(texture4, cv2.COLOR_RGBA2RGB, dst=texture)
        cv2.subtract(frame, texture, dst=texture)  # S − G ≥ 0: the haze can only lighten
        if sky_poly:  # the warp's rows above the horizon are not ground
            _fill(texture, sky_poly, x0, y0)
        cv2.cvtColor(buf.transmittance[roi], cv2.COLOR_GRAY2RGB, dst=weight)
        cv2.multiply(texture, weight, dst=texture, scale=1 / 255)
        cv2.subtract(frame, texture, dst=frame)

    def _draw_clouds(self, buf, position, homography, sky_poly, ground_poly, time) -> None:
        """Composite the cloud layer over the sky: ``L = S·(1 − αT) + c(α)·αT``."""
        x0, y0, x1, y1 = _poly_roi(sky_poly, *self._size)
        wind = np.asarray(self.config.cloud_wind_mps) * time
        depth = -position[2] - self.config.cloud_altitude_m
        to_texel = self._plane_homography(homography, position, depth, self._cloud, wind)
        roi = (slice(y0, y1), slice(x0, x1))
        alpha, weight, light = buf.alpha[roi], buf.weight[roi], buf.light[roi]
        # Clouds are soft: half resolution. The horizon is cut sharp below, at full resolution.
        _warp_half(self._cloud, to_texel, (x0, y0, x1, y1), buf.alpha, buf.half_alpha)
        if ground_poly:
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
        x, y, z = (rotation.T @ self._sun).tolist()
        if x <= 0.0:
            return
        w, h = self._size
        f = self.camera.focal_px
        cx, cy = f * y / x + w / 2 - 0.5, f * z / x + h / 2 - 0.5
        radius = max(f * np.tan(np.radians(0.265)), 1.5)
        if -radius - 1 < cx < w + radius and -radius - 1 < cy < h + radius:
            centre = (round(cx * 16), round(cy * 16))
            cv2.circle(frame, centre, round(radius * 16), (255, 255, 250), -1, cv2.LINE_AA, 4)

    def _casting(self, scenes: list[Scene]) -> _Casting:
        """Plan the intruders of a batch of frames and cast every frame that fits the memory
        budget (module doc, *Bounded memory*); the rest are cast band by band as drawn."""
        w, h = self._size
        items = [
            (n, s.camera_position, s.camera_to_world, i.position, i.body_to_world, i.shape)
            for n, s in enumerate(scenes)
            for i in s.intruders
        ]
        casting = _Casting(items, len(scenes))
        if not items:
            return casting
        casting.plan = plan = rays.plan(items, self.camera.focal_px, self._sun, w, h)
        casting.relative = np.array([item[3] - item[1] for item in items])
        casting.distance = np.linalg.norm(casting.relative, axis=1)
        casting.fade = np.exp(-self._beta * casting.distance)
        costs = _intruder_costs(plan)
        frame_costs = np.bincount(casting.frame, costs, minlength=len(scenes))
        if frame_costs.sum() <= self.cast_budget:  # the usual case: one cast for the batch
            groups = [None]
        else:
            casting.banded = set(np.flatnonzero(frame_costs > self.cast_budget).tolist())
            groups, group, total = [], [], 0.0
            for k, cost in enumerate(frame_costs.tolist()):
                if k in casting.banded:
                    continue
                if group and total + cost > self.cast_budget:
                    groups.append(group)
                    group, total = [], 0.0
                group.append(k)
                total += cost
            groups += [group] if group else []
        for group in groups:
            select = None if group is None else np.isin(casting.frame, group)
            tally = _Tally(len(items))
            casts = self._cast(rays.execute(plan, select), casting, tally)
            which = np.flatnonzero(select) if select is not None else np.arange(len(items))
            for g, truth in zip(which.tolist(), self._truths(tally, casting, which), strict=True):
                cast = casts[g]
                if cast is not None and tally.faint[g]:  # the peak pixel of a faint target
                    cast.mask[tally.peak_row[g] - cast.row0, tally.peak_col[g] - cast.col0] = True
                casting.casts[casting.frame[g]].append((cast, truth))
        return casting

    def _cast(self, hits: rays.Hits, casting: _Casting, tally: _Tally) -> list[_Cast | None]:
        """Shade and haze the hits of one cast (NumPy calls per cast, not per intruder: most
        targets are a few pixels, so the calls are the cost) into each intruder's composite,
        and add its truth sums to ``tally``; None where an intruder has no footprint here."""
        w, h = self._size
        sizes = np.diff(hits.pixel_start)
        count = len(sizes)
        pixels = int(hits.pixel_start[-1])
        samples = np.repeat(hits.samples**2, sizes)  # per footprint pixel
        coverage = np.bincount(hits.pixel, minlength=pixels) / samples

        # Shading (Lambertian sun + hemispheric sky light, lit from above), pixel means, haze.
        sun = np.maximum(hits.cosines[:, 0], 0.0)
        sky = 0.3 + 0.35 * (1.0 - hits.cosines[:, 1])
        light = sun[:, None] * self._sun_light + sky[:, None] * self._sky_light
        radiance = hits.albedo * light
        channel = (hits.pixel[:, None] * 3 + np.arange(3)).ravel()
        total = np.bincount(channel, radiance.ravel(), minlength=3 * pixels).reshape(pixels, 3)
        with np.errstate(invalid="ignore", divide="ignore"):
            colour = (
                total / (coverage[:, None] * samples[:, None]) * self.config.exposure
            ) ** GAMMA
        weight = coverage * np.repeat(casting.fade, sizes)
        keep = (1.0 - weight)[:, None]
        add = np.nan_to_num(np.minimum(colour * 255.0, 255.0)) * weight[:, None]
        coverage32 = coverage.astype(np.float32)

        # Truth per intruder: area, pixels, bounding box and centroid of its coverage, added
        # to the sums of its earlier bands (seeded bincounts: the same additions, in the same
        # order, as one cast of the whole footprint).
        owner = np.repeat(np.arange(count), sizes)
        local = np.arange(pixels) - np.repeat(hits.pixel_start[:-1], sizes)
        width = hits.col1 - hits.col0
        row, col = np.divmod(local, np.repeat(width, sizes))
        row += np.repeat(hits.row0, sizes)
        col += np.repeat(hits.col0, sizes)
        weights = coverage32.astype(np.float64)
        tally.area = _add_up(tally.area, owner, weights)
        tally.u_sum = _add_up(tally.u_sum, owner, (col + 0.5 - w / 2) * weights)
        tally.v_sum = _add_up(tally.v_sum, owner, (row + 0.5 - h / 2) * weights)
        mask = coverage32 >= 0.5
        tally.full += np.bincount(owner, mask, minlength=count).astype(np.int64)
        nonempty = np.flatnonzero(sizes > 0)
        if len(nonempty):
            covered = coverage32 > 0.0
            big = np.iinfo(np.int64).max
            starts = hits.pixel_start[nonempty]
            bbox = tally.bbox[:, nonempty]
            np.minimum(
                bbox[0], np.minimum.reduceat(np.where(covered, col, big), starts), out=bbox[0]
            )
            np.minimum(
                bbox[1], np.minimum.reduceat(np.where(covered, row, big), starts), out=bbox[1]
            )
            np.maximum(
                bbox[2], np.maximum.reduceat(np.where(covered, col, -1), starts), out=bbox[2]
            )
            np.maximum(
                bbox[3], np.maximum.reduceat(np.where(covered, row, -1), starts), out=bbox[3]
            )
            tally.bbox[:, nonempty] = bbox
            # The peak-coverage pixel (the first of them), for a target too faint to fill
            # half a pixel anywhere; an earlier band keeps it on a tie.
            peak = np.maximum.reduceat(coverage32, starts)
            first = np.where(
                coverage32 == np.repeat(peak, sizes[nonempty]), np.arange(pixels), pixels
            )
            first = np.minimum.reduceat(first, starts)
            better = peak > tally.peak[nonempty]
            where = nonempty[better]
            tally.peak[where] = peak[better]
            tally.peak_row[where] = row[first[better]]
            tally.peak_col[where] = col[first[better]]
        tally.shown |= hits.shown

        casts: list[_Cast | None] = [None] * count
        for g in np.flatnonzero(hits.shown).tolist():
            r0, r1, c0, c1 = (int(x[g]) for x in (hits.row0, hits.row1, hits.col0, hits.col1))
            crop = slice(hits.pixel_start[g], hits.pixel_start[g + 1])
            shape = (r1 - r0, c1 - c0)
            casts[g] = _Cast(
                r0,
                r1,
                c0,
                c1,
                coverage32[crop].reshape(shape),
                mask[crop].reshape(shape),
                keep[crop].reshape(*shape, 1),
                add[crop].reshape(*shape, 3),
            )
        return casts

    @staticmethod
    def _truths(tally: _Tally, casting: _Casting, which: np.ndarray) -> list[IntruderTruth]:
        """The truths of intruders ``which`` from their complete sums; marks ``tally.faint``."""
        area = tally.area
        visible = area > 0.0
        tally.faint = visible & (tally.full == 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            u, v = tally.u_sum / area, tally.v_sum / area
        truths = []
        for g in which.tolist():
            shown = bool(visible[g])
            x0, y0, x1, y1 = (int(b) for b in tally.bbox[:, g])
            truths.append(
                IntruderTruth(
                    pixels=max(int(tally.full[g]), 1) if shown else 0,
                    area_px=float(area[g]) if shown else 0.0,
                    bbox=(x0, y0, x1 + 1, y1 + 1) if shown else None,
                    centre_uv=np.array([u[g], v[g]]) if shown else np.full(2, np.nan),
                    range_m=float(casting.distance[g]),
                    above_horizon=bool(casting.relative[g, 2] < 0.0),
                    visible=shown,
                )
            )
        return truths

    def _draw_banded(self, frame, casting: _Casting, k: int, coverage, mask) -> GroundTruth:
        """Cast, composite and measure the intruders of frame ``k`` of ``casting`` band by
        band of image rows, each band within the memory budget: the same frame and truth as
        one cast (the test suite checks it), for a target that fills the image of a large
        camera."""
        w, h = self._size
        plan = casting.plan
        select = casting.frame == k
        own = np.flatnonzero(select)
        tally = _Tally(len(casting.items))
        boxes: dict[int, list[int]] = {}
        for rows in _bands(_row_costs(plan, select, h), self.cast_budget):
            casts = self._cast(rays.execute(plan, select, rows), casting, tally)
            for g in own.tolist():
                cast = casts[g]
                if cast is None:
                    continue
                self._composite(frame, cast, coverage)
                if len(own) == 1:
                    mask[cast.row0 : cast.row1, cast.col0 : cast.col1] = cast.mask
                box = boxes.setdefault(g, [cast.row0, cast.row1, cast.col0, cast.col1])
                box[0], box[1] = min(box[0], cast.row0), max(box[1], cast.row1)
        mine = self._truths(tally, casting, own)
        if len(own) == 1:
            g = int(own[0])
            if tally.faint[g]:
                mask[tally.peak_row[g], tally.peak_col[g]] = True
            return _single_truth(coverage, mask, mine[0])
        areas = [_Footprint(*boxes[g]) if g in boxes else None for g in own.tolist()]
        for area in filter(None, areas):  # coverages of different intruders may overlap
            crop = coverage[area.row0 : area.row1, area.col0 : area.col1]
            np.minimum(crop, 1.0, out=crop)
        return _frame_truth(coverage, mask, mine, areas, w, h)

    @staticmethod
    def _composite(frame, cast: _Cast, coverage) -> None:
        """Composite one cast intruder into the frame and add its coverage, a few rows at a
        time (the float products of a large footprint would otherwise be its biggest arrays)."""
        step = max(1, COMPOSITE_PIXELS // max(cast.col1 - cast.col0, 1))
        for top in range(cast.row0, cast.row1, step):
            bottom = min(top + step, cast.row1)
            part = slice(top - cast.row0, bottom - cast.row0)
            roi = frame[top:bottom, cast.col0 : cast.col1]
            roi[...] = np.round(roi * cast.keep[part] + cast.add[part]).astype(np.uint8)
        coverage[cast.row0 : cast.row1, cast.col0 : cast.col1] += cast.coverage

    def _draw_intruders(self, frame, casts, coverage, mask, w: int, h: int) -> GroundTruth:
        """Composite the frame's cast intruders; return its ground truth, whose ``coverage``
        and ``mask`` are the given zeroed (H, W) arrays, filled in here."""
        areas = [cast for cast, _ in casts]
        for cast in filter(None, areas):
            self._composite(frame, cast, coverage)
        if len(casts) == 1:  # the common case: the frame's truth is the intruder's own
            cast, truth = casts[0]
            if cast is not None:
                mask[cast.row0 : cast.row1, cast.col0 : cast.col1] = cast.mask
            return _single_truth(coverage, mask, truth)
        if len(casts) > 1:  # coverages of different intruders may overlap
            for cast in filter(None, areas):
                crop = coverage[cast.row0 : cast.row1, cast.col0 : cast.col1]
                np.minimum(crop, 1.0, out=crop)
        return _frame_truth(coverage, mask, [truth for _, truth in casts], areas, w, h)

    def _sensor(self, buf: _Buffers, scene: Scene, offset: np.ndarray, out: np.ndarray) -> None:
        """Optics then sensor: blur (optical, motion) acts on light, noise on the read-out. A
        monochrome camera sees the luminance (ITU-R BT.601 weights) and reads out one noisy
        value a pixel, written to all three channels."""
        image = buf.frame
        first, second = buf.sensor[:2]
        if self._grey:
            cv2.cvtColor(image, cv2.COLOR_RGB2GRAY, dst=buf.sensor[2])
            image = buf.sensor[2]
        if self._blur is not None:
            cv2.GaussianBlur(image, self._blur, self.config.blur_sigma_px, dst=first)
            image = first
        if self.config.motion_blur and scene.angular_rate is not None:
            kernel = self._motion_kernel(np.asarray(scene.angular_rate, dtype=float))
            if kernel is not None:
                target = second if image is first else first
                cv2.filter2D(image, -1, kernel, dst=target)
                image = target
        read_out = (second if image is first else first) if self._grey else out
        if self.config.noise_std > 0.0:
            (dy, dx), (w, h) = offset, self._size
            cv2.add(image, self._noise_up[dy : dy + h, dx : dx + w], dst=read_out)
            cv2.subtract(read_out, self._noise_down[dy : dy + h, dx : dx + w], dst=read_out)
            image = read_out
        if self._grey:
            cv2.cvtColor(image, cv2.COLOR_GRAY2RGB, dst=out)
        elif image is not out:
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


HALF = np.array([[2.0, 0.0, 0.5], [0.0, 2.0, 0.5], [0.0, 0.0, 1.0]])  # half-res pixel → pixel


def _warp_half(
    level: _TextureLevel,
    to_texel: np.ndarray,
    box: tuple[int, int, int, int],
    dst: np.ndarray,
    half: np.ndarray,
) -> None:
    """Warp a plane's texture over the pixel box (x0, y0, x1, y1) of ``dst`` at half
    resolution (into the scratch image ``half``) and upsample it bilinearly: a quarter of the
    warp's pixels, for what is soft or hazed anyway (clouds, the far ground), and a quarter of
    its cache misses where the texture is minified. The box grows to even coordinates, so that
    pixel (X, Y) at half resolution is pixel (2X + ½, 2Y + ½) here."""
    height, width = dst.shape[:2]
    x0, y0, x1, y1 = box
    x0, y0, x1, y1 = x0 - x0 % 2, y0 - y0 % 2, min(x1 + x1 % 2, width), min(y1 + y1 % 2, height)
    size = (-(-(x1 - x0) // 2), -(-(y1 - y0) // 2))
    small = half[: size[1], : size[0]]
    cv2.warpPerspective(
        level.texture,
        to_texel @ _shift(x0, y0) @ HALF,
        size,
        dst=small,
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=level.border,
        borderValue=level.mean,
    )
    cv2.resize(small, (x1 - x0, y1 - y0), dst=dst[y0:y1, x0:x1], interpolation=cv2.INTER_LINEAR)


Polygon = list[tuple[float, float]]


def _clip(poly: Polygon, line: tuple[float, float, float]) -> Polygon:
    """The convex polygon clipped to the half-plane ``line·(x, y, 1) ≥ 0`` (Sutherland–Hodgman),
    or an empty list. Plain Python: a handful of points is faster without NumPy."""
    a, b, c = line
    points = []
    x0, y0 = poly[-1]
    v0 = a * x0 + b * y0 + c
    for x1, y1 in poly:  # each edge (x0, y0) → (x1, y1)
        v1 = a * x1 + b * y1 + c
        if (v0 >= 0.0) != (v1 >= 0.0):
            t = v0 / (v0 - v1)
            points.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0)))
        if v1 >= 0.0:
            points.append((x1, y1))
        x0, y0, v0 = x1, y1, v1
    return points if len(points) >= 3 else []


def _poly_roi(
    poly: Polygon, w: int, h: int, grow: int = 0, within: tuple[int, int, int, int] | None = None
) -> tuple[int, int, int, int]:
    """Pixel box (x0, y0, x1, y1) of the pixels a polygon touches, grown by ``grow`` pixels
    and clipped to the image (or to the box ``within``)."""
    xs, ys = [x for x, _ in poly], [y for _, y in poly]
    lx, ly, hx, hy = within or (0, 0, w, h)
    return (
        max(math.floor(min(xs) + 0.5) - grow, lx),
        max(math.floor(min(ys) + 0.5) - grow, ly),
        min(math.ceil(max(xs) + 0.5) + grow, hx),
        min(math.ceil(max(ys) + 0.5) + grow, hy),
    )


def _fill(
    image: np.ndarray, poly: Polygon, x0: int, y0: int, value: int = 0, line=cv2.LINE_AA
) -> None:
    """Fill the polygon (by default: zero it, anti-aliased edge) in an image that starts at
    pixel (x0, y0)."""
    points = np.array([(round((x - x0) * 16), round((y - y0) * 16)) for x, y in poly], np.int32)
    cv2.fillConvexPoly(image, points, (value,) * 3, line, 4)


def _coverage_stats(coverage, origin: tuple[int, int], w: int, h: int) -> dict[str, Any]:
    """pixels, area, bbox, centroid and visibility of a coverage crop whose top-left pixel is
    ``origin = (row, col)``."""
    if coverage is None or not coverage.any():
        return dict(pixels=0, area_px=0.0, bbox=None, centre_uv=np.full(2, np.nan), visible=False)
    row0, col0 = origin
    rows, cols = np.nonzero(coverage)
    total = float(coverage.sum(dtype=np.float64))
    u = (cols + col0 + 0.5 - w / 2) @ coverage[rows, cols] / total
    v = (rows + row0 + 0.5 - h / 2) @ coverage[rows, cols] / total
    pixels = max(int(np.count_nonzero(coverage >= 0.5)), 1)
    bbox = (
        col0 + int(cols.min()),
        row0 + int(rows.min()),
        col0 + int(cols.max()) + 1,
        row0 + int(rows.max()) + 1,
    )
    return dict(pixels=pixels, area_px=total, bbox=bbox, centre_uv=np.array([u, v]), visible=True)


def _frame_truth(coverage, mask, per_intruder, areas, w: int, h: int) -> GroundTruth:
    """Union truth: the coverage of all intruders, and range/horizon of the nearest one.
    Coverage is zero outside the footprints, so the mask is thresholded inside them only."""
    shown = [a for a in areas if a is not None]
    for area in shown:
        crop = (slice(area.row0, area.row1), slice(area.col0, area.col1))
        np.greater_equal(coverage[crop], 0.5, out=mask[crop])
    for truth, area in zip(per_intruder, areas, strict=True):
        if truth.visible and area is not None:  # the peak pixel of a sub-threshold target
            crop = coverage[area.row0 : area.row1, area.col0 : area.col1]
            if not (crop >= 0.5).any():
                r, c = np.unravel_index(np.argmax(crop), crop.shape)
                mask[area.row0 + r, area.col0 + c] = True
    if len(per_intruder) == 1:  # the union is the one intruder
        stats = {k: getattr(per_intruder[0], k) for k in ("pixels", "area_px", "bbox", "visible")}
        stats["centre_uv"] = per_intruder[0].centre_uv
    else:
        row0 = min((a.row0 for a in shown), default=0)
        col0 = min((a.col0 for a in shown), default=0)
        row1 = max((a.row1 for a in shown), default=0)
        col1 = max((a.col1 for a in shown), default=0)
        stats = _coverage_stats(coverage[row0:row1, col0:col1], (row0, col0), w, h)
        stats["pixels"] = int(np.count_nonzero(mask[row0:row1, col0:col1]))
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
