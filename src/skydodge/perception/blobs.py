"""The blob rule: what a saliency map's blobs are, and which blob detects a target.

One rule for every part that reads a map — the runtime obstacle extractor (``obstacle.py``), the
detection metrics (``saliency/metrics.py``) and the size calibration (``saliency/size.py``) — so
that what the evaluation calls a detection is what the tracker is given.

*Threshold, with hysteresis.* A map is thresholded at ``max(0.5, min(2·mean, 1))``. Twice the
mean is the adaptive threshold of the salient-object literature: a map that lights up a large
area (a big target, a bright cloud edge) raises its own bar. The floor of 0.5 keeps a faint
background response from becoming blobs, since a map of empty sky, or of a target a few pixels
big, has a mean near zero. An 8-connected component is kept only if its peak reaches
:data:`CONFIRM_PEAK` (0.95): hysteresis, as in Canny's edge detector — the low threshold draws
the blob's outline, so that its pixel count is the target's, and the high one decides whether
there is a blob at all. The level is the one that maximises detections minus false alarms per
frame on the validation sets (``skydodge detector diagnose sweep``; the figures are in
``models/detector_cnn.md``).

*A detection* of a target is the strongest blob (highest peak, then largest saliency mass)
when its saliency-weighted centroid lies in the target's box grown by :data:`GROW_PX` on every
side (:func:`detecting_blob`). Targets are banded by size (:data:`SIZE_BANDS`: under 10 px,
10 to 100 px, over 100 px).

Coordinates: ``x`` right, ``y`` down, in pixels from the top-left corner of the image, pixel
centres at ``i + ½``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

THRESHOLD_FLOOR = 0.5
CONFIRM_PEAK = 0.95  # a blob's peak saliency must reach this (module docstring)


def detection_threshold(saliency: np.ndarray) -> float:
    """The blob threshold (module docstring)."""
    return max(THRESHOLD_FLOOR, min(2.0 * float(saliency.mean()), 1.0))


@dataclass(frozen=True)
class Blobs:
    """The blobs of a map as arrays, strongest first. ``x, y``: saliency-weighted centroids in
    pixels from the top-left corner (x right, y down, pixel centres at i + ½); ``cut_x``
    (``cut_y``): the blob touches the left or right (top or bottom) margin."""

    x: np.ndarray
    y: np.ndarray
    pixels: np.ndarray
    peak: np.ndarray
    mass: np.ndarray
    cut_x: np.ndarray
    cut_y: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


def label_blobs(saliency: np.ndarray, confirm_peak: float = CONFIRM_PEAK) -> Blobs:
    """The 8-connected blobs of a finite map whose peak reaches ``confirm_peak`` (module
    docstring; another level only to measure what the confirmation does)."""
    binary = (saliency >= detection_threshold(saliency)).astype(np.uint8)
    count, labels = cv2.connectedComponents(binary, connectivity=8)
    inside = labels > 0
    label = labels[inside] - 1
    values = saliency[inside].astype(np.float64)
    rows, cols = np.nonzero(inside)
    n = count - 1
    mass = np.bincount(label, values, n)
    weight = np.maximum(mass, np.finfo(float).tiny)
    x = np.bincount(label, values * (cols + 0.5), n) / weight
    y = np.bincount(label, values * (rows + 0.5), n) / weight
    pixels = np.bincount(label, minlength=n)
    peak = np.zeros(n)
    np.maximum.at(peak, label, values)
    height, width = saliency.shape
    cut_x = np.bincount(label, (cols == 0) | (cols == width - 1), n) > 0
    cut_y = np.bincount(label, (rows == 0) | (rows == height - 1), n) > 0
    order = np.lexsort((-mass, -peak))
    order = order[peak[order] >= confirm_peak]
    return Blobs(
        x[order], y[order], pixels[order], peak[order], mass[order], cut_x[order], cut_y[order]
    )


GROW_PX = 3
SIZE_BANDS = ("<10", "10-100", ">100")  # O < 10, 10 ≤ O ≤ 100, O > 100 (pixels)


def size_band(pixels: int) -> str:
    """The entry of :data:`SIZE_BANDS` of a target of ``pixels``."""
    return "<10" if pixels < 10 else "10-100" if pixels <= 100 else ">100"


@dataclass(frozen=True)
class Blob:
    """A connected region of the thresholded map. ``x, y``: saliency-weighted centroid in
    pixels (x right, y down, from the top-left corner of the image, pixel centres at i + ½)."""

    x: float
    y: float
    pixels: int
    peak: float
    mass: float


@dataclass(frozen=True)
class Truth:
    """The obstacle of a mask: pixel count, box ``(x0, y0, x1, y1)`` as ``mask[y0:y1, x0:x1]``,
    centroid in the same coordinates as :class:`Blob`."""

    pixels: int
    box: tuple[int, int, int, int]
    x: float
    y: float

    @classmethod
    def of(cls, mask: np.ndarray) -> Truth | None:
        rows, cols = np.nonzero(mask)
        if not len(rows):
            return None
        box = (int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1)
        return cls(len(rows), box, float(cols.mean()) + 0.5, float(rows.mean()) + 0.5)

    def contains(self, x: float, y: float, grow: float = GROW_PX) -> bool:
        x0, y0, x1, y1 = self.box
        return x0 - grow <= x <= x1 + grow and y0 - grow <= y <= y1 + grow

    @property
    def band(self) -> str:
        """Its entry of :data:`SIZE_BANDS`."""
        return size_band(self.pixels)


def clear_of_margin(box: tuple[int, int, int, int], shape: tuple[int, int]) -> bool:
    """Does the box ``(x0, y0, x1, y1)`` (as :attr:`Truth.box`) leave a pixel between it and
    every margin of an image of ``shape`` (height, width), so that nothing of it is cut?"""
    x0, y0, x1, y1 = box
    height, width = shape
    return x0 > 0 and y0 > 0 and x1 < width and y1 < height


def find_blobs(saliency: np.ndarray, confirm_peak: float = CONFIRM_PEAK) -> list[Blob]:
    """The blobs of a map (module docstring), strongest first: the runtime extractor's blobs
    (``perception/obstacle.py``), so the evaluation scores what the tracker is given."""
    blobs = label_blobs(saliency, confirm_peak)
    return [
        Blob(float(x), float(y), int(n), float(p), float(m))
        for x, y, n, p, m in zip(
            blobs.x, blobs.y, blobs.pixels, blobs.peak, blobs.mass, strict=True
        )
    ]


def detecting_blob(blobs: list[Blob], truth: Truth) -> Blob | None:
    """The blob that detects the target (module docstring): the strongest, if its centroid lies in
    the target's box grown by :data:`GROW_PX`; None if there is none or it lies elsewhere."""
    return blobs[0] if blobs and truth.contains(blobs[0].x, blobs[0].y) else None
