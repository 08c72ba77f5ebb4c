"""Perception: camera frames in, the obstacle's image state out.

``saliency/`` holds the salient-object detectors (the CNN, U²-NetP and classical baselines), the
datasets they learn from and the metrics that judge them; ``blobs.py`` the blob rule they are
all read by; ``obstacle.py`` and ``tracker.py`` turn their maps into the obstacle's track;
``tracked.py`` that track into the ``Avoid-v0`` observation; ``track_eval.py``,
``recording.py`` and ``track_diagnose.py`` judge the tracking.
"""

from skydodge.errors import SkydodgeError


class PerceptionError(SkydodgeError, ValueError):
    """A dataset, image, detector or evaluation request is invalid (the message names it)."""
