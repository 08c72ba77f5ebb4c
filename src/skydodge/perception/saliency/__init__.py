"""Salient-object detection: the detector interface and the detectors by name.

Every detector, classical or learned, is a :class:`SaliencyMethod`: RGB frames in, saliency
maps of the same size out (float32 in [0, 1], high where the obstacle is). The evaluation, the
``predict`` command and later the vision agent only ever see this interface, so a new detector
plugs in by subclassing it and adding its name to :func:`make_method`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from skydodge.perception import PerceptionError

CLASSICAL = ("sr", "fg", "ft", "tophat")
LEARNED = ("cnn", "u2netp")
METHODS = LEARNED + CLASSICAL


class SaliencyMethod(ABC):
    """A salient-object detector.

    ``predict`` takes one RGB image (H, W, 3) uint8 and returns its saliency map (H, W) float32
    in [0, 1]. ``predict_batch`` does the same for several images (of any sizes); it loops by
    default, and a detector that gains from batching (a CNN on a GPU) overrides it.
    """

    name: str

    @abstractmethod
    def predict(self, image: np.ndarray) -> np.ndarray:
        """Saliency map (H, W) float32 in [0, 1] of an RGB image (H, W, 3) uint8."""

    def predict_batch(self, images: Sequence[np.ndarray]) -> list[np.ndarray]:
        return [self.predict(image) for image in images]


def make_method(name: str, weights: Path | None = None) -> SaliencyMethod:
    """The detector called ``name`` (one of :data:`METHODS`); ``weights`` is for learned ones."""
    if name in LEARNED:
        raise PerceptionError(
            f"method {name!r}: the CNN detector lands with a later issue; "
            f"use one of the classical baselines ({', '.join(CLASSICAL)})"
        )
    if name not in CLASSICAL:
        raise PerceptionError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}")
    if weights is not None:
        raise PerceptionError(f"method {name!r} is classical and takes no --weights")
    from skydodge.perception.saliency import classical

    return classical.BY_NAME[name]()
