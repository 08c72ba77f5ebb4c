"""How good a saliency map is: the salient-object metrics, and whether it finds the obstacle.

Standard metrics, computed by ``pysodmetrics`` on maps in [0, 1] as the detector gives them (no
per-image stretching here: a detector that is sure of nothing should be scored as such):
max-F, mean-F (the maximum and mean over the 256 thresholds of the dataset-averaged F curve)
and adaptive F (threshold twice the map's mean), all with β² = 0.3; MAE; S-measure; E-measure
(``Em`` is the mean over thresholds). They need an object, so they are averaged over the
frames that have one; an object touching the right or bottom edge gets a finite S-measure.
``standard.py`` computes them, imported only when an evaluator is made: pysodmetrics brings
scikit-learn, 3 s of imports that the tracker, which needs only this module's size bands and
blob rules, should not pay.

Detection metrics judge what the rest of the pipeline will use — one blob, its centroid and its
pixel count ``O`` — from the map alone:

1. *Blobs*, by the one blob rule of ``perception/blobs.py``: the components of the map above
   ``max(0.5, min(2·mean, 1))`` whose peak reaches ``CONFIRM_PEAK``. Every method is scored by
   this one rule, the rule the runtime extractor uses.
2. *The chosen blob* is the strongest: highest peak, then largest saliency mass. Its centroid
   is saliency-weighted; its ``O`` is its pixel count, read through the detector's size
   calibration where it has one (``size.py``), as the tracker reads it.
3. *Pd*: the chosen blob's centroid lies in the ground-truth box grown by 3 px on every side.
   *False alarms*: every blob whose centroid lies outside that box (in a frame without an
   obstacle: every blob), per image. *Centroid error* (px) and *relative error of O*
   (``|O − O_true| / O_true``) are averaged over the detected frames.

Ground truth comes from the mask alone (its pixel count, bounding box and centroid), so real and
simulated datasets are scored alike. Frames without an obstacle count toward false alarms only.
Results are also split by the target's size ``O_true``: under 10 px, 10 to 100 px, over 100 px,
and ``none`` (no obstacle: frames and false alarms only). Where a frame's metadata says whether
the target is above the horizon (simulated data: ``meta.jsonl``'s ``above_horizon``), the
detection metrics are split by that too (``by_horizon``, with ``Pd`` per size band): a target
against the sky and one against the ground are different problems.

Two detectors scored on the same frames can be compared target by target
(:func:`paired_detections`): what tells close models apart is the targets one finds and the
other misses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from skydodge.perception import PerceptionError
from skydodge.perception.blobs import (
    CONFIRM_PEAK,
    SIZE_BANDS,
    Truth,
    detecting_blob,
    find_blobs,
)

if TYPE_CHECKING:
    from skydodge.perception.saliency.size import SizeCalibration

BANDS_FROM_10PX = SIZE_BANDS[1:]  # the targets of ≥ 10 px, which the Pd bar is set on
PAIRED_GROUPS = {"all": SIZE_BANDS, ">=10": BANDS_FROM_10PX}


@dataclass(frozen=True)
class FrameScore:
    """What the detection metrics record of one frame (``band`` is ``none`` without obstacle)."""

    band: str
    detected: bool
    false_alarms: int
    centroid_err_px: float | None
    o_rel_err: float | None


def score_frame(
    saliency: np.ndarray,
    mask: np.ndarray,
    size_calibration: SizeCalibration | None = None,
    confirm_peak: float = CONFIRM_PEAK,
) -> FrameScore:
    """Detection metrics of one map against its mask (module doc, steps 1–3)."""
    blobs = find_blobs(saliency, confirm_peak)
    truth = Truth.of(mask)
    if truth is None:
        return FrameScore("none", False, len(blobs), None, None)
    false_alarms = sum(not truth.contains(b.x, b.y) for b in blobs)
    best = detecting_blob(blobs, truth)
    if best is None:
        return FrameScore(truth.band, False, false_alarms, None, None)
    error = math.hypot(best.x - truth.x, best.y - truth.y)
    size = best.pixels
    if size_calibration is not None:
        size = float(size_calibration.target_pixels(size))
    return FrameScore(
        truth.band, True, false_alarms, error, abs(size - truth.pixels) / truth.pixels
    )


class SaliencyEvaluator:
    """Accumulates maps and masks, frame by frame; :meth:`results` gives every metric.

    ``size_calibration``: the detector's (its ``size_calibration``), through which ``O`` is
    read; None scores the blob's pixel count."""

    def __init__(self, size_calibration: SizeCalibration | None = None) -> None:
        from skydodge.perception.saliency.standard import StandardMetrics

        self.size_calibration = size_calibration
        self._standard = {name: StandardMetrics() for name in ("all", *SIZE_BANDS)}
        self.scores: list[FrameScore] = []
        self.above_horizon: list[bool | None] = []  # each frame's, None where unknown

    def step(
        self, saliency: np.ndarray, mask: np.ndarray, above_horizon: bool | None = None
    ) -> FrameScore:
        """Score one saliency map (H, W) in [0, 1] against its boolean mask (H, W);
        ``above_horizon``: where the target is, if known (module docstring)."""
        saliency = np.asarray(saliency)
        if saliency.shape != mask.shape:
            raise PerceptionError(
                f"saliency map {saliency.shape} and mask {mask.shape} differ in size"
            )
        if saliency.dtype not in (np.float32, np.float64):
            raise PerceptionError(f"saliency maps must be float32 or float64, got {saliency.dtype}")
        saliency = np.clip(saliency, 0.0, 1.0)
        score = score_frame(saliency, mask, self.size_calibration)
        if score.band != "none":
            for group in ("all", score.band):
                self._standard[group].step(saliency, mask.astype(bool))
        self.scores.append(score)
        self.above_horizon.append(above_horizon)
        return score

    def results(self, method: str) -> dict[str, Any]:
        """The JSON-ready results: every metric overall, then ``by_size``, then the curves."""
        overall = {"method": method, **self._group("all", self.scores)}
        by_size = {"none": self._group("none", [s for s in self.scores if s.band == "none"])}
        for name in SIZE_BANDS:
            by_size[name] = self._group(name, [s for s in self.scores if s.band == name])
        by_horizon = self._by_horizon()
        extra = {"by_horizon": by_horizon} if by_horizon else {}
        return {**overall, "by_size": by_size, **extra, "curves": self._standard["all"].curves()}

    def _by_horizon(self) -> dict[str, Any]:
        """The detection metrics of the targets above and below the horizon, where known."""
        by_horizon = {}
        for side, above in (("above", True), ("below", False)):
            scores = [s for s, h in zip(self.scores, self.above_horizon, strict=True) if h is above]
            if any(s.band != "none" for s in scores):
                pd = {b: _mean([s.detected for s in scores if s.band == b]) for b in SIZE_BANDS}
                by_horizon[side] = self._group(side, scores) | {"Pd_by_size": pd}
        return by_horizon

    def _group(self, name: str, scores: list[FrameScore]) -> dict[str, Any]:
        with_obstacle = [s for s in scores if s.band != "none"]
        detected = [s for s in with_obstacle if s.detected]
        standard = self._standard[name].results() if name in self._standard else {}
        return {
            "frames": len(scores),
            "obstacle_frames": len(with_obstacle),
            **standard,
            "Pd": _mean([s.detected for s in with_obstacle]),
            "FA_per_image": _mean([s.false_alarms for s in scores]),
            "centroid_err_px": _mean([s.centroid_err_px for s in detected]),
            "O_rel_err": _mean([s.o_rel_err for s in detected]),
        }


def paired_detections(first: list[FrameScore], other: list[FrameScore]) -> dict[str, Any]:
    """Two detectors' detections of the same targets, target by target: how many both find,
    only one finds (``only_first``, ``only_other``), neither; overall and for targets of
    ≥ 10 px, with ``p_value``, the exact two-sided sign test of the targets only one finds
    (McNemar's exact test).

    Why paired: two close models differ on a validation set by a few targets, less than the
    sampling error of either's Pd, yet most targets are found, or missed, by both. Only the
    targets one of them finds and the other does not tell them apart, and if the two were
    equally good, each of those would be either's with probability ½. ``first`` and ``other``
    must score the same frames, in order."""
    from scipy.stats import binomtest

    if [s.band for s in first] != [s.band for s in other]:
        raise PerceptionError("a paired comparison needs two detectors' scores of the same frames")
    paired = {}
    for name, bands in PAIRED_GROUPS.items():
        chosen = [
            (a.detected, b.detected) for a, b in zip(first, other, strict=True) if a.band in bands
        ]
        only_first = sum(a and not b for a, b in chosen)
        only_other = sum(b and not a for a, b in chosen)
        discordant = only_first + only_other
        paired[name] = {
            "targets": len(chosen),
            "both": sum(a and b for a, b in chosen),
            "only_first": only_first,
            "only_other": only_other,
            "neither": sum(not (a or b) for a, b in chosen),
            "p_value": float(binomtest(only_other, discordant).pvalue) if discordant else 1.0,
        }
    return paired


def _mean(values: list) -> float | None:
    """The mean, or None (null in JSON) for no values."""
    return float(np.mean(values)) if values else None
