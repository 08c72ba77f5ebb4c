"""Training crops and the augmentation that keeps the detector from learning the renderer.

The detector will meet real sky imagery it has never seen, so nothing it learns may depend on
what only the renderer does: its exact colours, its noise model, its lossless PNGs, its blur
kernel. Every training crop therefore passes through a random camera: white balance, exposure,
contrast and gamma, saturation (sometimes none: monochrome sensors), optical blur, sensor
noise, and JPEG compression at a random quality (the compression real video links apply). Each
is drawn per crop from the caller's ``numpy.random.Generator``, so a training run is a pure
function of its seed.

How hard that camera may be is a trade. The ``standard`` ranges (JPEG down to quality 30,
contrast 0.7–1.3, noise σ up to 0.025) cover more real cameras, but they erase part of what
the faintest targets show: a few-pixel aircraft over ground clutter at JPEG quality 30 is often
gone. The ``mild`` ranges (quality 60–95, contrast 0.85–1.15, σ ≤ 0.015) keep those targets
learnable; the model card gives what each costs and gains. Both draw the same random numbers in
the same order, so two runs that differ only in the camera see the same crops.

Crops are where small targets are learnt: a 128×128 crop of a 320×240 frame centred (with
jitter) on the target shows it at its true pixel size, four times more often than a random crop
would, while random crops (and frames without an obstacle) teach what clutter looks like.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class CameraRanges:
    """The ranges of the random camera that differ between presets (module docstring)."""

    contrast: tuple[float, float]
    noise_sigma_max: float
    jpeg_quality_min: int


CAMERAS = {
    "standard": CameraRanges(contrast=(0.7, 1.3), noise_sigma_max=0.025, jpeg_quality_min=30),
    "mild": CameraRanges(contrast=(0.85, 1.15), noise_sigma_max=0.015, jpeg_quality_min=60),
}


def sample_crop(
    image: np.ndarray,
    mask: np.ndarray,
    size: int,
    on_target: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """A ``size``×``size`` crop of ``image`` and ``mask``: around the target with probability
    ``on_target`` (the target's centre uniformly placed in the crop's middle 3/4), otherwise
    anywhere. Images smaller than the crop are padded by reflection."""
    image, mask = _pad_to(image, size), _pad_to(mask, size)
    height, width = mask.shape
    rows, cols = np.nonzero(mask)
    if len(rows) and rng.random() < on_target:
        centre_y, centre_x = rows.mean(), cols.mean()
        jitter = size * 3 / 8
        y0 = round(centre_y - size / 2 + rng.uniform(-jitter, jitter))
        x0 = round(centre_x - size / 2 + rng.uniform(-jitter, jitter))
    else:
        y0 = int(rng.integers(0, height - size + 1))
        x0 = int(rng.integers(0, width - size + 1))
    y0 = min(max(y0, 0), height - size)
    x0 = min(max(x0, 0), width - size)
    return image[y0 : y0 + size, x0 : x0 + size], mask[y0 : y0 + size, x0 : x0 + size]


def _pad_to(array: np.ndarray, size: int) -> np.ndarray:
    pad_y, pad_x = max(size - array.shape[0], 0), max(size - array.shape[1], 0)
    if not pad_y and not pad_x:
        return array
    pad = [(0, pad_y), (0, pad_x)] + [(0, 0)] * (array.ndim - 2)
    return np.pad(array, pad, mode="reflect" if array.dtype != bool else "constant")


def random_camera(
    image: np.ndarray, rng: np.random.Generator, ranges: CameraRanges = CAMERAS["standard"]
) -> np.ndarray:
    """``image`` (H, W, 3) uint8 RGB as a different, random camera would have seen it."""
    x = image.astype(np.float32) / 255.0
    # White balance and exposure, then contrast about mid-grey and gamma.
    x = x * rng.uniform(0.85, 1.15, 3).astype(np.float32) * rng.uniform(0.7, 1.3)
    x = (x - 0.5) * rng.uniform(*ranges.contrast) + 0.5
    x = np.clip(x, 0.0, 1.0) ** rng.uniform(0.7, 1.4)
    grey = x @ np.array([0.299, 0.587, 0.114], np.float32)
    saturation = 0.0 if rng.random() < 0.1 else rng.uniform(0.5, 1.5)
    x = grey[..., None] + (x - grey[..., None]) * saturation
    if rng.random() < 0.3:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.2))
    if rng.random() < 0.5:
        sigma = rng.uniform(0.0, ranges.noise_sigma_max)
        x = x + rng.normal(0.0, sigma, x.shape).astype(np.float32)
    out = np.clip(x * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:
        quality = int(rng.integers(ranges.jpeg_quality_min, 96))
        _, encoded = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        out = cv2.imdecode(encoded, cv2.IMREAD_COLOR)[..., ::-1]
    return np.ascontiguousarray(out)


def augment(
    image: np.ndarray,
    mask: np.ndarray,
    rng: np.random.Generator,
    ranges: CameraRanges = CAMERAS["standard"],
) -> tuple[np.ndarray, np.ndarray]:
    """A random horizontal mirror (the sky has no handedness) and a random camera.

    No vertical flips or large rotations: sky above ground is a prior a forward camera on a
    level-flying aircraft may keep.
    """
    if rng.random() < 0.5:
        image, mask = image[:, ::-1], mask[:, ::-1]
    return random_camera(image, rng, ranges), np.ascontiguousarray(mask)
