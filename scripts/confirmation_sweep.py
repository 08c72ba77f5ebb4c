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

import numpy as np
from targets import parse_comparison, rates, tally  # scripts/, on the path when run

from skydodge.perception.saliency import make_method
from skydodge.perception.saliency.metrics import score_frame

LEVELS = (0.5, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.998)


def main() -> None:
    args, dataset, frames = parse_comparison(__doc__.splitlines()[0])
    for weights in args.weights or [None]:
        method = make_method(args.method, weights)
        tallies = np.zeros((len(LEVELS), len(frames), 4))  # per level and frame: ``tally``
        for index in frames:
            sample = dataset[index]
            saliency = method.predict(sample.image)
            for j, level in enumerate(LEVELS):
                score = score_frame(saliency, sample.mask, confirm_peak=level)
                tallies[j, index] = tally(score, sample.meta)
        print(f"{weights or 'shipped ' + args.method} on {args.data} ({len(frames)} frames)")
        print("  level  Pd (>= 10 px)  Pd (10-100 px below the horizon)  false alarms per frame")
        for j, level in enumerate(LEVELS):
            pd_big, pd_ground, alarms = rates(tallies[j])
            print(f"  {level:<6} {pd_big:13.3f}  {pd_ground:32.3f}  {alarms:22.4f}")


if __name__ == "__main__":
    main()
