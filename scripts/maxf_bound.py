"""How far max-F can rise on a dataset's size mix: the detector's maps with some bands made perfect.

Run as ``uv run python scripts/maxf_bound.py --data data/sal-test`` (the figures in
``docs/detector.md``).

max-F is read off one precision-recall curve averaged over every frame with an obstacle
(``perception/saliency/standard.py``), so each frame weighs the same whatever its target's
size, and a test set that holds targets "from the first pixel" (issue 3) is mostly frames
of targets under 10 px. This script scores the detector's own maps, then the same frames with
the maps of one or more size bands replaced by their exact masks: what max-F would be if the
detector were perfect there and as it is elsewhere. That bounds what improving one band can
buy, whatever the detector. A last line scores exact maps everywhere except that those of
targets under 10 px are one pixel too wide all round (the mask dilated by a 3×3 square): a
detector that finds every target and errs by one pixel on the outline of the small ones. And
for comparison, the detector's own max-F over the frames whose target covers 10 px or more.
"""

from __future__ import annotations

import argparse
from itertools import combinations
from pathlib import Path

import cv2
import numpy as np

from skydodge.perception.saliency import make_method
from skydodge.perception.saliency.data import SaliencyDataset
from skydodge.perception.saliency.metrics import BANDS_FROM_10PX, SIZE_BANDS, Truth
from skydodge.perception.saliency.standard import StandardMetrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--method", default="cnn")
    parser.add_argument("--weights", type=Path, default=None, help="default: the shipped ones")
    args = parser.parse_args()

    dataset = SaliencyDataset(args.data)
    detector = make_method(args.method, args.weights)
    perfect_sets = [set()] + [set(c) for k in (1, 2) for c in combinations(SIZE_BANDS, k)]
    scores = [StandardMetrics() for _ in perfect_sets]
    one_pixel_wide, from_10px = StandardMetrics(), StandardMetrics()
    frames = dict.fromkeys(SIZE_BANDS, 0)
    for sample in dataset:
        truth = Truth.of(sample.mask)
        if truth is None:
            continue  # max-F is averaged over the frames with an obstacle only
        frames[truth.band] += 1
        saliency = detector.predict(sample.image)
        exact = (sample.mask > 0).astype(saliency.dtype)
        for perfect, score in zip(perfect_sets, scores, strict=True):
            score.step(exact if truth.band in perfect else saliency, sample.mask)
        grown = cv2.dilate(exact, np.ones((3, 3), np.uint8)) if truth.band == "<10" else exact
        one_pixel_wide.step(grown, sample.mask)
        if truth.band in BANDS_FROM_10PX:
            from_10px.step(saliency, sample.mask)

    print(f"{args.method} on {args.data}: frames with an obstacle by band {frames}")
    for perfect, score in zip(perfect_sets, scores, strict=True):
        made = ", ".join(band for band in SIZE_BANDS if band in perfect) or "none"
        print(f"  exact maps for {made:<14} max-F {score.results()['maxF']:.3f}")
    wide = one_pixel_wide.results()["maxF"]
    print(f"  exact maps, those under 10 px one pixel too wide: max-F {wide:.3f}")
    print(f"  its own maps, frames of >= 10 px only: max-F {from_10px.results()['maxF']:.3f}")


if __name__ == "__main__":
    main()
