"""Perception: camera frames in, the obstacle's image state out.

``saliency/`` holds the salient-object detectors (classical baselines now, the CNN later), the
datasets they learn from and the metrics that judge them.
"""

from skydodge.errors import SkydodgeError


class PerceptionError(SkydodgeError, ValueError):
    """A dataset, image, detector or evaluation request is invalid (the message names it)."""
