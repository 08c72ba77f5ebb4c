"""Frame-level figures of the motion detector and its baselines on the same rendered windows.

Each window (``data.windows``, from a seed and sceneries the training never saw) is run
through the motion detector frame by frame, so that its last frame is seen with the two before
it, as in flight; the baselines (the single-frame CNN, ``saliency/``, and the white + black
top-hat) see the last frame alone. Every detector's candidates of that frame are scored the way
an independent scorer of real footage scores them: a target is found when a candidate's centre
falls inside its box grown by 3 px (``track_eval.on_target``); any other candidate is a false alarm.

Each candidate keeps its score (the motion detector's, or a map's peak), so one run gives the
whole operating curve: at each threshold, the share of targets found (Pd, by size band and by
background: sky above the horizon, ground below it) and the false alarms per frame. The table
reports Pd at the threshold where false alarms fall to ``fa_per_frame`` (the issue's 0.01) and
at the detector's own threshold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rich.progress import Progress

from skydodge.eval.metrics import wilson
from skydodge.perception.motion.data import windows
from skydodge.perception.obstacle import Candidate
from skydodge.perception.track_eval import on_target

SIZE_BANDS = ((1, 4, "1-4 px"), (4, 10, "4-10 px"), (10, 100, "10-100 px"), (100, 10**9, ">100 px"))


@dataclass
class Scored:
    """One detector's scored candidates over a set of windows."""

    target_best: list[float] = field(default_factory=list)  # per target: best found score, −1
    target_band: list[str] = field(default_factory=list)
    target_background: list[str] = field(default_factory=list)
    target_kind: list[str] = field(default_factory=list)
    target_scenery: list[int] = field(default_factory=list)
    false_scores: list[float] = field(default_factory=list)  # every false alarm's score
    frames: int = 0

    def add(self, candidates: list[Candidate], truth, kind: str | None, scenery: int, shape):
        self.frames += 1
        target = truth.bbox if (kind is not None and truth.visible) else None
        best = -1.0
        for candidate in candidates:
            if on_target(np.array([candidate.u, candidate.v]), target, shape):
                best = max(best, candidate.peak)
            else:
                self.false_scores.append(candidate.peak)
        if target is not None and truth.pixels >= 1:
            self.target_best.append(best)
            self.target_band.append(next(n for lo, hi, n in SIZE_BANDS if lo <= truth.pixels < hi))
            self.target_background.append("sky" if truth.above_horizon else "ground")
            self.target_kind.append(kind)
            self.target_scenery.append(scenery)

    def threshold_at(self, fa_per_frame: float) -> float:
        """The lowest score threshold whose false alarms per frame are at most ``fa_per_frame``."""
        allowed = int(np.floor(fa_per_frame * self.frames))
        scores = np.sort(np.asarray(self.false_scores))[::-1]
        if len(scores) <= allowed:
            return 0.0
        return float(np.nextafter(scores[allowed], np.inf))

    def figures(self, threshold: float) -> dict:
        """Pd overall, by size band, background, class and scenery, and false alarms per frame,
        at ``threshold``; each Pd with its count and a 95% Wilson interval."""
        best = np.asarray(self.target_best)
        found = best >= threshold
        out = {
            "threshold": threshold,
            "frames": self.frames,
            "false_alarms_per_frame": float(np.sum(np.asarray(self.false_scores) >= threshold))
            / max(self.frames, 1),
            "pd": _rate(found),
        }
        for name, values in (
            ("by_size", self.target_band),
            ("by_background", self.target_background),
            ("by_class", self.target_kind),
        ):
            keys = np.asarray(values)
            out[name] = {str(k): _rate(found[keys == k]) for k in sorted(set(values))}
        return out


def _rate(hits: np.ndarray) -> dict:
    """Share of ``hits`` with its count and 95% Wilson interval."""
    n = len(hits)
    if n == 0:
        return {"n": 0, "rate": None, "ci95": None}
    return {"n": n, "rate": float(np.mean(hits)), "ci95": wilson(int(np.sum(hits)), n)}


def score_detectors(
    seed: int,
    count: int,
    motion_weights: Path,
    baselines: dict[str, Callable] | None = None,
    cameras: tuple[str, ...] = ("daa-half", "daa"),
    looks: int = 12,
    sceneries: int = 12,
    progress: bool = True,
) -> dict[str, Scored]:
    """Run the motion detector (every score kept) and ``baselines`` (name → a function of one
    frame returning its candidates) over ``count`` windows of ``seed``."""
    from skydodge.perception.motion.detector import MotionConfig, MotionDetector
    from skydodge.sim.camera import CameraConfig, camera_preset

    detectors: dict[str, MotionDetector] = {}
    results = {"motion": Scored()} | {name: Scored() for name in baselines or {}}
    with Progress(disable=not progress) as bar:
        task = bar.add_task("scoring detectors", total=count)
        for window in windows(seed, count, cameras, looks, sceneries):
            if window.camera not in detectors:
                camera = CameraConfig(**camera_preset(window.camera).camera())
                detectors[window.camera] = MotionDetector(
                    camera, motion_weights, MotionConfig(threshold=0.01)
                )
            detector = detectors[window.camera]
            detector.reset(1)
            for frame, rotation in zip(window.frames, window.rotations, strict=True):
                found = detector.detect_rotated([frame], [rotation])[0]
            last, truth = window.frames[-1], window.truths[-1]
            shape = last.shape[:2]
            results["motion"].add(found, truth, window.kind, window.scenery_seed, shape)
            for name, run in (baselines or {}).items():
                results[name].add(run(last), truth, window.kind, window.scenery_seed, shape)
            bar.advance(task)
    return results
