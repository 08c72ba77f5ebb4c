"""Classical saliency baselines, behind the same interface as the CNN.

* ``sr`` — spectral residual (Hou & Zhang 2007), OpenCV's implementation: the log-amplitude
  spectrum minus its local average marks what is *unexpected* in the image. OpenCV computes it
  on a 64×64 thumbnail, as the paper does, so targets of a few pixels vanish before it starts.
* ``fg`` — fine-grained static saliency (Montabone & Soto 2010), OpenCV's implementation:
  centre–surround differences of the intensity at several scales, at full resolution.
* ``ft`` — frequency-tuned saliency (Achanta et al. 2009): the distance in Lab between each
  pixel of a lightly blurred image and the image's mean colour.
* ``tophat`` — a morphological small-target detector, the classic of infrared search and
  track: the white and black top-hats (the image minus its opening, its closing minus the
  image) keep bright and dark structures smaller than the structuring element and remove the
  sky gradient, the horizon and clouds larger than it.

``sr``, ``fg`` and ``ft`` have no absolute unit, so each map is stretched to [0, 1] per image
(the convention of the salient-object literature); a frame of empty sky then still has its
maximum at 1. ``tophat`` measures contrast in grey levels, so its map keeps an absolute scale
(:data:`TOPHAT_FULL_SCALE` levels map to 1): empty sky stays dark, as it should for a detector
that must also say "nothing here".
"""

from __future__ import annotations

import cv2
import numpy as np

from skydodge.perception.saliency.data import as_rgb
from skydodge.perception.saliency.method import SaliencyMethod

TOPHAT_FULL_SCALE = 24.0  # grey levels of top-hat contrast that count as certain (map = 1)
TOPHAT_ELEMENT_FRACTION = 1 / 16  # structuring element, as a fraction of the shorter image side


def stretch(raw: np.ndarray) -> np.ndarray:
    """Min–max stretch to [0, 1] float32 (a flat map becomes zeros)."""
    raw = raw.astype(np.float32)
    low, high = float(raw.min()), float(raw.max())
    if high <= low:
        return np.zeros_like(raw)
    return (raw - low) / (high - low)


def grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(as_rgb(image), cv2.COLOR_RGB2GRAY)


class SpectralResidual(SaliencyMethod):
    name = "sr"

    def __init__(self) -> None:
        self._saliency = cv2.saliency.StaticSaliencySpectralResidual_create()

    def predict(self, image: np.ndarray) -> np.ndarray:
        _, raw = self._saliency.computeSaliency(grey(image))
        return stretch(raw)


class FineGrained(SaliencyMethod):
    name = "fg"

    def __init__(self) -> None:
        self._saliency = cv2.saliency.StaticSaliencyFineGrained_create()

    def predict(self, image: np.ndarray) -> np.ndarray:
        _, raw = self._saliency.computeSaliency(grey(image))
        return stretch(raw)


class FrequencyTuned(SaliencyMethod):
    name = "ft"

    def predict(self, image: np.ndarray) -> np.ndarray:
        rgb = as_rgb(image).astype(np.float32) / 255.0
        lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2Lab)
        mean = lab.reshape(-1, 3).mean(axis=0)
        blurred = cv2.GaussianBlur(lab, (5, 5), 0)
        return stretch(np.linalg.norm(blurred - mean, axis=2))


class TopHat(SaliencyMethod):
    """White + black top-hat on the lightly smoothed grey image (the smoothing takes the pixel
    noise out of the contrast); the element is an ellipse of :data:`TOPHAT_ELEMENT_FRACTION` of
    the shorter side (15 px at 320×240), so the map marks targets smaller than that."""

    name = "tophat"

    def predict(self, image: np.ndarray) -> np.ndarray:
        smooth = cv2.GaussianBlur(grey(image), (3, 3), 0)
        size = 2 * max(3, round(min(smooth.shape) * TOPHAT_ELEMENT_FRACTION / 2)) + 1
        element = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        bright = cv2.morphologyEx(smooth, cv2.MORPH_TOPHAT, element)
        dark = cv2.morphologyEx(smooth, cv2.MORPH_BLACKHAT, element)
        contrast = np.maximum(bright, dark).astype(np.float32)
        return np.minimum(contrast / TOPHAT_FULL_SCALE, 1.0)


BY_NAME: dict[str, type[SaliencyMethod]] = {
    m.name: m for m in (SpectralResidual, FineGrained, FrequencyTuned, TopHat)
}
