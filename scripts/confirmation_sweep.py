"""What the blob confirmation level trades: Pd against false alarms, for one or more detectors.

Run as ``uv run python scripts/confirmation_sweep.py --data data/sal-val2 --weights
models/detector_cnn.onnx --weights OTHER.onnx`` (the figures in ``models/detector_cnn.md``).

A detection is a blob whose peak reaches the confirmation level (``perception/obstacle.py``,
0.95). Two detectors compared at that one level can differ only in where they sit on the same
trade between hits and false alarms, one more willing to fire than the other. Scoring both over
a range of levels tells a detector that separates targets from clutter better (more hits at
every false-alarm rate) from one that only fires more readily. Each frame is scored by
``detector eval``'s rule (``perception/saliency/metrics.py``). The runtime's level was chosen
by such a sweep on the validation sets, never on the test set.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from skydodge.perception.saliency import make_method
from skydodge.perception.saliency.data import SaliencyDataset
from skydodge.perception.saliency.metrics import BANDS_FROM_10PX, score_frame

LEVELS = (0.5, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.998)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--method", default="cnn")
    parser.add_argument("--weights", type=Path, action="append", help="repeat (default: shipped)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N frames")
    args = parser.parse_args()

    dataset = SaliencyDataset(args.data)
    frames = range(min(len(dataset), args.limit or len(dataset)))
    for weights in args.weights or [None]:
        method = make_method(args.method, weights)
        # Per frame and level: (from 10 px, below the horizon at 10-100 px, detected, alarms).
        rows = []
        for index in frames:
            sample = dataset[index]
            saliency = method.predict(sample.image)
            meta = sample.meta or {}
            for level in LEVELS:
                score = score_frame(saliency, sample.mask, confirm_peak=level)
                ground = score.band == "10-100" and meta.get("above_horizon") is False
                big = score.band in BANDS_FROM_10PX
                rows.append((big, ground, score.detected, score.false_alarms))
        table = np.array(rows, float).reshape(len(frames), len(LEVELS), 4)
        big, ground, detected, alarms = np.moveaxis(table, 2, 0)
        print(f"{weights or 'shipped ' + args.method} on {args.data} ({len(frames)} frames)")
        print("  level  Pd (>= 10 px)  Pd (10-100 px below the horizon)  false alarms per frame")
        for j, level in enumerate(LEVELS):
            pd_big = (detected[:, j] * big[:, j]).sum() / max(big[:, j].sum(), 1)
            pd_ground = (detected[:, j] * ground[:, j]).sum() / max(ground[:, j].sum(), 1)
            print(f"  {level:<6} {pd_big:13.3f}  {pd_ground:32.3f}  {alarms[:, j].mean():22.4f}")


if __name__ == "__main__":
    main()
