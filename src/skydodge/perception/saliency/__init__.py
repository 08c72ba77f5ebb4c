"""Salient-object detection: the detector interface and the detectors by name.

Every detector, classical or learned, is a :class:`SaliencyMethod` (``method.py``): RGB frames
in, saliency maps of the same size out (float32 in [0, 1], high where the obstacle is). The
evaluation, the ``predict`` command and the vision agent only ever see this interface, so a new
detector plugs in by subclassing it and adding its name to :func:`make_method`.
"""

from __future__ import annotations

from pathlib import Path

from skydodge.perception import PerceptionError
from skydodge.perception.saliency.method import SaliencyMethod

__all__ = ["CLASSICAL", "LEARNED", "METHODS", "SaliencyMethod", "default_weights", "make_method"]

CLASSICAL = ("sr", "fg", "ft", "tophat")
LEARNED = ("cnn", "u2netp")
METHODS = LEARNED + CLASSICAL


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
