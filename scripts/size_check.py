"""How well a learned detector's blob sizes follow the targets' true sizes, raw and calibrated.

Run as ``uv run python scripts/size_check.py --data data/sal-test`` (the figures in
``models/detector_cnn.md``, section *Size calibration*).

The tracker reads the approach off the growth of the blob (``τ = 2 / (d ln O/dt)``), so what
matters is how ``ln O`` grows with the log of the target's true area: slope 1 is what the
calibration (``perception/saliency/size.py``, fitted on the training frames) is for. Printed
for the targets the detector finds whose box is clear of the margin (``size_pairs``): that
slope for areas under 15 px, the median blob size of targets of 1–2, 2–4, 4–8, 8–16 and 16–32
px of area, and the median per-frame error of ``ln O``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from skydodge.perception.saliency.data import SaliencyDataset
from skydodge.perception.saliency.infer import LearnedSaliency
from skydodge.perception.saliency.size import SizeCalibration, calibration_path, size_pairs
from skydodge.shipped import shipped

BANDS_FROM = (1, 2, 4, 8, 16)  # each band is [lower, 2 × lower) px of area


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--method", default="cnn")
    parser.add_argument("--weights", type=Path, default=None, help="a .pt; default: the shipped")
    args = parser.parse_args()

    weights = args.weights or shipped(f"detector_{args.method}.pt")
    dataset = SaliencyDataset(args.data)
    detector = LearnedSaliency(args.method, weights, calibrated=False)
    blobs, areas = (np.array(v, float) for v in size_pairs(detector, iter(dataset)))
    calibrated = SizeCalibration.load(calibration_path(weights)).target_pixels(blobs)
    print(f"{weights} on {args.data}: {len(blobs)} detected targets clear of the margin")
    small = areas < 15
    for name, size in (("raw", blobs), ("calibrated", calibrated)):
        slope = np.polyfit(np.log(areas[small]), np.log(size[small]), 1)[0]
        medians = [np.median(size[(areas >= low) & (areas < 2 * low)]) for low in BANDS_FROM]
        error = np.median(np.abs(np.log(size) - np.log(areas)))
        print(
            f"  {name:<10} slope {slope:.2f}   median size at 1-2 .. 16-32 px: "
            f"{' / '.join(f'{m:.1f}' for m in medians)}   median |ln O error| {error:.2f}"
        )


if __name__ == "__main__":
    main()
