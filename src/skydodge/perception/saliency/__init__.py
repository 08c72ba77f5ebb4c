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
from typing import TYPE_CHECKING

import numpy as np

from skydodge.perception import PerceptionError

if TYPE_CHECKING:
    from skydodge.perception.saliency.size import SizeCalibration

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
    # What its blob sizes mean (``size.py``); None: a blob's pixel count is the target's.
    size_calibration: SizeCalibration | None = None

    @abstractmethod
    def predict(self, image: np.ndarray) -> np.ndarray:
        """Saliency map (H, W) float32 in [0, 1] of an RGB image (H, W, 3) uint8."""

    def predict_batch(self, images: Sequence[np.ndarray]) -> list[np.ndarray]:
        return [self.predict(image) for image in images]


def make_method(
    name: str, weights: Path | None = None, backend: str = "auto", threads: int = 0
) -> SaliencyMethod:
    """The detector called ``name`` (one of :data:`METHODS`).

    Learned detectors load ``weights`` (``.pt`` or ``.onnx``), by default the shipped model of
    their name (``models/detector_NAME.onnx``, else ``.pt``); ``backend`` is ``auto``, ``onnx``
    or ``torch`` (``infer.LearnedSaliency``); ``threads`` > 0 caps ONNX Runtime's threads.
    """
    if name in LEARNED:
        from skydodge.perception.saliency.infer import LearnedSaliency

        weights = Path(weights) if weights else default_weights(name)
        return LearnedSaliency(name, weights, backend, threads)
    if name not in CLASSICAL:
        raise PerceptionError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}")
    if weights is not None:
        raise PerceptionError(f"method {name!r} is classical and takes no --weights")
    from skydodge.perception.saliency import classical

    return classical.BY_NAME[name]()


def default_weights(name: str) -> Path:
    """The shipped weights of a learned detector: its ONNX export if shipped, else its ``.pt``."""
    from skydodge.errors import SkydodgeError
    from skydodge.shipped import shipped

    try:
        return shipped(f"detector_{name}.onnx")
    except SkydodgeError:
        try:
            return shipped(f"detector_{name}.pt")
        except SkydodgeError as error:
            raise PerceptionError(f"no shipped weights for {name!r}: {error}") from None
